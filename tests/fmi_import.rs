//! The native FMU importer (`tworotor_fmi`) against an FMU built here from a few lines of C
//! ("Gain": y = k*u), its error paths, and our own FMI 3 plant against eq. (4).
//!
//! Each test compiles its own copy of the C model with `cc` into a fresh temp directory and zips
//! it with a modelDescription.xml written here, so that every variant (a missing function, a
//! wrong platform folder, a wrong GUID, ...) is one small, self-describing FMU.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use tworotor_fmi::{FMI2_FUNCTIONS, FmiError, Fmu, Instance, VarType, Version};

/// The model: u (input), k (parameter, 2), y = k*u (output), on (Boolean parameter: y = 0 when
/// false), n (Integer output: doSteps taken). fmi2Instantiate checks the GUID, logs a printf
/// message with %d/%s/%.2f arguments, and the library counts live instances and terminations
/// (read back through gain_counters) so that the tests can see what Drop did.
const GAIN_C: &str = r#"
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#define EXPORT __attribute__((visibility("default")))
#define OK 0
#define ERR 3

typedef void (*logger_t)(void *env, const char *inst, int status, const char *cat,
                         const char *msg, ...);
typedef struct {
    logger_t logger;
    void *(*allocate)(size_t, size_t);
    void (*release)(void *);
    void (*step_finished)(void *, int);
    void *env;
} callbacks_t;

typedef struct {
    double u, k, y;
    int n, on;
    const callbacks_t *cb;
    char name[64];
} gain_t;

static int live = 0, terminated = 0, freed = 0, resets = 0;

/* For the test: fmi2Reset calls. */
EXPORT int gain_resets(void) { return resets; }

/* For the test: live instances, fmi2Terminate calls, fmi2FreeInstance calls. */
EXPORT void gain_counters(int *l, int *t, int *f) { *l = live; *t = terminated; *f = freed; }

EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
EXPORT const char *fmi2GetVersion(void) { return "2.0"; }
EXPORT int fmi2SetDebugLogging(void *c, int on, size_t n, const char *const *cats) { return OK; }

EXPORT void *fmi2Instantiate(const char *name, int type, const char *guid, const char *res,
                             const callbacks_t *cb, int visible, int logging) {
    if (!cb || !cb->logger) return NULL;
    if (!guid || strcmp(guid, "{gain-1}") != 0) {
        cb->logger(cb->env, name, ERR, "logStatusError", "wrong guid %s (want %s)",
                   guid ? guid : "(null)", "{gain-1}");
        return NULL;
    }
    if (type != 1) return NULL; /* co-simulation only */
    gain_t *g = calloc(1, sizeof *g);
    if (!g) return NULL;
    g->k = 2.0;
    g->on = 1;
    g->cb = cb;
    strncpy(g->name, name ? name : "", sizeof g->name - 1);
    cb->logger(cb->env, name, OK, "logAll", "Gain instantiated: type %d, visible %d, %s %.2f",
               type, visible, "k =", g->k);
    live++;
    return g;
}

EXPORT void fmi2FreeInstance(void *c) {
    if (!c) return;
    free(c);
    live--;
    freed++;
}
EXPORT int fmi2SetupExperiment(void *c, int tol_def, double tol, double t0, int stop_def,
                               double stop) { return OK; }
EXPORT int fmi2EnterInitializationMode(void *c) { return OK; }
EXPORT int fmi2ExitInitializationMode(void *c) {
    gain_t *g = c;
    g->y = g->on ? g->k * g->u : 0.0;
    return OK;
}
EXPORT int fmi2Terminate(void *c) { terminated++; return OK; }
/* Back to the values after fmi2Instantiate; the counters see one reset more. */
EXPORT int fmi2Reset(void *c) {
    gain_t *g = c;
    g->u = 0.0;
    g->k = 2.0;
    g->y = 0.0;
    g->n = 0;
    g->on = 1;
    resets++;
    return OK;
}

EXPORT int fmi2GetReal(void *c, const unsigned int *vr, size_t n, double *v) {
    gain_t *g = c;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case 0: v[i] = g->u; break;
        case 1: v[i] = g->k; break;
        case 2: v[i] = g->y; break;
        default: return ERR;
        }
    }
    return OK;
}
EXPORT int fmi2GetInteger(void *c, const unsigned int *vr, size_t n, int *v) {
    gain_t *g = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 3) return ERR;
        v[i] = g->n;
    }
    return OK;
}
EXPORT int fmi2GetBoolean(void *c, const unsigned int *vr, size_t n, int *v) {
    gain_t *g = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 4) return ERR;
        v[i] = g->on;
    }
    return OK;
}
EXPORT int fmi2GetString(void *c, const unsigned int *vr, size_t n, const char **v) { return ERR; }
EXPORT int fmi2SetReal(void *c, const unsigned int *vr, size_t n, const double *v) {
    gain_t *g = c;
    for (size_t i = 0; i < n; i++) {
        switch (vr[i]) {
        case 0: g->u = v[i]; break;
        case 1: g->k = v[i]; break;
        default: return ERR; /* y is an output */
        }
    }
    return OK;
}
EXPORT int fmi2SetInteger(void *c, const unsigned int *vr, size_t n, const int *v) { return ERR; }
EXPORT int fmi2SetBoolean(void *c, const unsigned int *vr, size_t n, const int *v) {
    gain_t *g = c;
    for (size_t i = 0; i < n; i++) {
        if (vr[i] != 4) return ERR;
        g->on = v[i] != 0;
    }
    return OK;
}
EXPORT int fmi2SetString(void *c, const unsigned int *vr, size_t n, const char *const *v) { return ERR; }
EXPORT int fmi2GetFMUstate(void *c, void **s) { return ERR; }
EXPORT int fmi2SetFMUstate(void *c, void *s) { return ERR; }
EXPORT int fmi2FreeFMUstate(void *c, void **s) { return ERR; }
EXPORT int fmi2SerializedFMUstateSize(void *c, void *s, size_t *n) { return ERR; }
EXPORT int fmi2SerializeFMUstate(void *c, void *s, char *b, size_t n) { return ERR; }
EXPORT int fmi2DeSerializeFMUstate(void *c, const char *b, size_t n, void **s) { return ERR; }
EXPORT int fmi2GetDirectionalDerivative(void *c, const unsigned int *a, size_t na,
                                        const unsigned int *b, size_t nb, const double *dv,
                                        double *dz) { return ERR; }
EXPORT int fmi2SetRealInputDerivatives(void *c, const unsigned int *vr, size_t n,
                                       const int *order, const double *v) { return ERR; }
EXPORT int fmi2GetRealOutputDerivatives(void *c, const unsigned int *vr, size_t n,
                                        const int *order, double *v) { return ERR; }
#ifndef OMIT_DOSTEP
EXPORT int fmi2DoStep(void *c, double t, double h, int no_prior) {
    gain_t *g = c;
    if (!(h > 0.0)) return ERR;
    if (g->u != g->u) { /* NaN input: refuse the step */
        g->cb->logger(g->cb->env, g->name, ERR, "logStatusError", "u is NaN at t = %g", t);
        return ERR;
    }
    g->y = g->on ? g->k * g->u : 0.0;
    g->n++;
    return OK;
}
#endif
EXPORT int fmi2CancelStep(void *c) { return ERR; }
EXPORT int fmi2GetStatus(void *c, int kind, int *v) { return ERR; }
EXPORT int fmi2GetRealStatus(void *c, int kind, double *v) { return ERR; }
EXPORT int fmi2GetIntegerStatus(void *c, int kind, int *v) { return ERR; }
EXPORT int fmi2GetBooleanStatus(void *c, int kind, int *v) { return ERR; }
EXPORT int fmi2GetStringStatus(void *c, int kind, const char **v) { return ERR; }
"#;

fn gain_xml(guid: &str) -> String {
    format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="Gain" guid="{guid}" generationTool="tests/fmi_import.rs" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="Gain" canHandleVariableCommunicationStepSize="true" canGetAndSetFMUstate="false"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.1"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="k" valueReference="1" causality="parameter" variability="fixed" initial="exact"><Real start="2"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="2" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
    <ScalarVariable name="n" valueReference="3" causality="output" variability="discrete" initial="calculated"><Integer/></ScalarVariable>
    <ScalarVariable name="on" valueReference="4" causality="parameter" variability="fixed" initial="exact"><Boolean start="true"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="3"/>
      <Unknown index="4"/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
"#
    )
}

/// A temp directory removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        static N: AtomicU64 = AtomicU64::new(0);
        let d = std::env::temp_dir().join(format!(
            "tworotor-fmi-import-{}-{}-{tag}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        ));
        std::fs::create_dir_all(&d).expect("create temp dir");
        TempDir(d)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// How to build one Gain FMU.
struct Spec<'a> {
    /// `-D` flags for cc.
    defines: &'a [&'a str],
    /// binaries/<platform>/Gain.so
    platform: &'a str,
    /// modelDescription.xml; None: none in the archive.
    xml: Option<String>,
}

impl Default for Spec<'_> {
    fn default() -> Self {
        Spec {
            defines: &[],
            platform: "linux64",
            xml: Some(gain_xml("{gain-1}")),
        }
    }
}

/// Compiles the C model and zips it into `<tmp>/Gain.fmu`.
fn build_fmu(tmp: &TempDir, spec: &Spec<'_>) -> PathBuf {
    let src = tmp.0.join("gain.c");
    std::fs::write(&src, GAIN_C).expect("write gain.c");
    let so = tmp.0.join("Gain.so");
    let mut cmd = Command::new("cc");
    cmd.args([
        "-shared",
        "-fPIC",
        "-O1",
        "-Wall",
        "-Wno-unused-parameter",
        "-o",
    ])
    .arg(&so)
    .arg(&src);
    for d in spec.defines {
        cmd.arg(format!("-D{d}"));
    }
    let out = cmd
        .output()
        .expect("run cc (a C compiler is needed to build the test FMU)");
    assert!(
        out.status.success(),
        "cc failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let fmu = tmp.0.join("Gain.fmu");
    let f = std::fs::File::create(&fmu).expect("create Gain.fmu");
    let mut z = zip::ZipWriter::new(f);
    let opts = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    if let Some(xml) = &spec.xml {
        z.start_file("modelDescription.xml", opts).expect("zip");
        z.write_all(xml.as_bytes()).expect("zip");
    }
    z.add_directory(format!("binaries/{}/", spec.platform), opts)
        .expect("zip");
    z.start_file(format!("binaries/{}/Gain.so", spec.platform), opts)
        .expect("zip");
    z.write_all(&std::fs::read(&so).expect("read Gain.so"))
        .expect("zip");
    z.finish().expect("finish zip");
    fmu
}

fn load_err(path: &Path) -> String {
    match Fmu::load(path) {
        Ok(f) => panic!("{} loaded, expected an error: {f:?}", path.display()),
        Err(e) => e.to_string(),
    }
}

/// The C library's counters (live, terminated, freed), read through our own handle on the
/// unpacked binary: the dynamic loader hands back the library the importer already loaded.
fn counters(fmu: &Fmu) -> (i32, i32, i32) {
    let so = fmu.dir().join("binaries/linux64/Gain.so");
    // SAFETY: the same library the importer loaded; gain_counters has this C signature.
    unsafe {
        let lib = libloading::Library::new(&so).expect("dlopen Gain.so");
        let f: libloading::Symbol<'_, unsafe extern "C" fn(*mut i32, *mut i32, *mut i32)> =
            lib.get(b"gain_counters").expect("gain_counters");
        let (mut l, mut t, mut fr) = (0, 0, 0);
        f(&mut l, &mut t, &mut fr);
        (l, t, fr)
    }
}

/// fmi2Reset calls the C library has seen (as `counters`).
fn resets(fmu: &Fmu) -> i32 {
    let so = fmu.dir().join("binaries/linux64/Gain.so");
    // SAFETY: the same library the importer loaded; gain_resets has this C signature.
    unsafe {
        let lib = libloading::Library::new(&so).expect("dlopen Gain.so");
        let f: libloading::Symbol<'_, unsafe extern "C" fn() -> i32> =
            lib.get(b"gain_resets").expect("gain_resets");
        f()
    }
}

/// A tracing writer that appends to a shared buffer.
#[derive(Clone, Default)]
struct Captured(Arc<std::sync::Mutex<Vec<u8>>>);

impl Write for Captured {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().expect("lock").extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl Captured {
    fn text(&self) -> String {
        String::from_utf8_lossy(&self.0.lock().expect("lock")).into_owned()
    }
}

/// Runs `f` with FMU log messages (all levels) captured on this thread.
fn with_log<R>(f: impl FnOnce() -> R) -> (R, String) {
    let cap = Captured::default();
    let w = cap.clone();
    let sub = tracing_subscriber::fmt()
        .with_max_level(tracing::Level::TRACE)
        .with_ansi(false)
        .with_writer(move || w.clone())
        .finish();
    let r = tracing::subscriber::with_default(sub, f);
    (r, cap.text())
}

#[test]
fn the_c_model_exports_exactly_the_fmi2_cs_api() {
    // Guards the test model itself: the compiled library exports every function the importer
    // requires (checked on the .so, not on the source text).
    let tmp = TempDir::new("symbols");
    build_fmu(&tmp, &Spec::default());
    // SAFETY: only looks symbols up; nothing is called.
    let lib = unsafe { libloading::Library::new(tmp.0.join("Gain.so")) }.expect("dlopen");
    for f in FMI2_FUNCTIONS {
        // SAFETY: as above.
        let s = unsafe { lib.get::<*const std::ffi::c_void>(f.as_bytes()) };
        assert!(s.is_ok(), "Gain.so does not export {f}");
    }
}

#[test]
fn gain_fmu_loads_steps_and_computes_y_equals_k_u() {
    let tmp = TempDir::new("gain");
    let path = build_fmu(&tmp, &Spec::default());
    let fmu = Fmu::load(&path).expect("load Gain.fmu");
    assert_eq!(fmu.md.version, Version::V2);
    assert_eq!(fmu.md.model_identifier, "Gain");
    assert_eq!(fmu.md.token, "{gain-1}");
    assert!(fmu.md.can_handle_variable_step);
    assert_eq!(fmu.md.default_experiment, (Some(0.0), Some(1.0), Some(0.1)));
    let names: Vec<&str> = fmu.md.variables.iter().map(|v| v.name.as_str()).collect();
    assert_eq!(names, ["u", "k", "y", "n", "on"]);
    let y = fmu.md.variable("y").expect("y");
    assert_eq!(
        (y.vr, y.ty, y.causality.as_str()),
        (2, VarType::Real, "output")
    );
    assert_eq!(fmu.md.variable("n").map(|v| v.ty), Some(VarType::Integer));
    assert_eq!(fmu.md.variable("on").map(|v| v.ty), Some(VarType::Boolean));
    assert_eq!(
        fmu.md.variable("k").and_then(|v| v.start.as_deref()),
        Some("2")
    );
    assert_eq!(fmu.md.with_causality("output").count(), 2);

    let dir = fmu.dir().to_path_buf();
    assert!(dir.join("binaries/linux64/Gain.so").is_file());
    {
        let mut inst = Instance::new(&fmu, "gain").expect("instantiate");
        assert_eq!(inst.name(), "gain");
        assert_eq!(counters(&fmu).0, 1, "one live instance");
        assert_eq!(inst.get_real("k").expect("k"), 2.0, "start value of k");
        let (k, u) = (2.5, 3.1);
        inst.set_real("k", k).expect("set k");
        inst.set_real("u", u).expect("set u");
        inst.enter_initialization(0.0, Some(1.0))
            .expect("enter init");
        inst.exit_initialization().expect("exit init");
        assert_eq!(
            inst.get_real("y").expect("y"),
            k * u,
            "y after initialization"
        );
        inst.do_step(0.0, 0.1).expect("doStep");
        assert_eq!(inst.get_real("y").expect("y"), k * u);
        // A new input, a second step: still exact.
        inst.set_real("u", -7.25).expect("set u");
        inst.do_step(0.1, 0.1).expect("doStep");
        assert_eq!(inst.get_real("y").expect("y"), k * -7.25);
        assert_eq!(inst.get_integer("n").expect("n"), 2);
        // Booleans both ways; set_from_str for each type.
        assert!(inst.get_boolean("on").expect("on"));
        inst.set_boolean("on", false).expect("set on");
        assert!(!inst.get_boolean("on").expect("on"));
        inst.set_from_str("on", "true").expect("on=true");
        inst.set_from_str("u", "4").expect("u=4");
        inst.do_step(0.2, 0.1).expect("doStep");
        assert_eq!(inst.get_real("y").expect("y"), k * 4.0);
        // by reference, several at once
        let mut out = [0.0; 3];
        inst.get_reals(&[0, 1, 2], &mut out).expect("get_reals");
        assert_eq!(out, [4.0, k, k * 4.0]);
    }
    // Drop terminated (the instance was stepping) and freed it.
    assert_eq!(
        counters(&fmu),
        (0, 1, 1),
        "(live, terminated, freed) after drop"
    );
    drop(fmu);
    assert!(
        !dir.exists(),
        "the unpacked directory is removed with the Fmu"
    );
}

#[test]
fn a_reset_instance_runs_again_from_its_start_values() {
    let tmp = TempDir::new("reset");
    let path = build_fmu(&tmp, &Spec::default());
    let fmu = Fmu::load(&path).expect("load Gain.fmu");
    {
        let mut inst = Instance::new(&fmu, "gain").expect("instantiate");
        inst.set_real("k", 4.0).expect("set k");
        inst.set_real("u", 1.5).expect("set u");
        inst.enter_initialization(0.0, None).expect("enter init");
        inst.exit_initialization().expect("exit init");
        inst.do_step(0.0, 0.1).expect("doStep");
        inst.do_step(0.1, 0.1).expect("doStep");
        assert_eq!(inst.get_real("y").expect("y"), 6.0);
        assert_eq!(inst.get_integer("n").expect("n"), 2);
        inst.reset().expect("reset");
        assert_eq!(resets(&fmu), 1);
        // The parameter is back at its start value and the step count at zero.
        assert_eq!(inst.get_real("k").expect("k"), 2.0);
        assert_eq!(inst.get_integer("n").expect("n"), 0);
        // A reset instance initializes and steps again, as a new one would.
        inst.set_real("u", 3.0).expect("set u");
        inst.enter_initialization(0.0, None)
            .expect("enter init again");
        inst.exit_initialization().expect("exit init again");
        inst.do_step(0.0, 0.1).expect("doStep");
        assert_eq!(inst.get_real("y").expect("y"), 6.0);
        assert_eq!(inst.get_integer("n").expect("n"), 1);
        assert_eq!(counters(&fmu), (1, 0, 0), "one instance throughout");
        // Reset out of step mode and dropped: nothing to terminate.
        inst.reset().expect("second reset");
    }
    assert_eq!(
        counters(&fmu),
        (0, 0, 1),
        "(live, terminated, freed): a reset instance is freed without fmi2Terminate"
    );
    assert_eq!(resets(&fmu), 2);
}

#[test]
fn the_variadic_logger_is_formatted_by_the_shim() {
    let tmp = TempDir::new("log");
    let path = build_fmu(&tmp, &Spec::default());
    let fmu = Fmu::load(&path).expect("load");
    let (res, log) = with_log(|| {
        let a = Instance::new(&fmu, "logged").expect("instantiate");
        let b = Instance::new(&fmu, "second").expect("instantiate again");
        (a, b)
    });
    assert!(
        log.contains("Gain instantiated: type 1, visible 0, k = 2.00"),
        "the printf arguments were not formatted into the message; log:\n{log}"
    );
    assert!(log.contains("logged") && log.contains("second"), "{log}");
    assert_eq!(counters(&fmu).0, 2);
    // Never initialized: dropped without fmi2Terminate, but freed.
    drop(res);
    assert_eq!(counters(&fmu), (0, 0, 2));
}

#[test]
fn a_refused_step_names_the_function_the_instance_and_the_status() {
    let tmp = TempDir::new("status");
    let path = build_fmu(&tmp, &Spec::default());
    let fmu = Fmu::load(&path).expect("load");
    let mut inst = Instance::new(&fmu, "nan_gain").expect("instantiate");
    inst.enter_initialization(0.0, None).expect("enter");
    inst.exit_initialization().expect("exit");
    inst.set_real("u", f64::NAN).expect("set u");
    let (r, log) = with_log(|| inst.do_step(0.5, 0.1));
    let e = r.expect_err("a NaN input is refused").to_string();
    assert!(
        e.contains("fmi2DoStep") && e.contains("nan_gain") && e.contains("Error"),
        "{e}"
    );
    assert!(log.contains("u is NaN at t = 0.5"), "{log}");
    // Setting an output is refused by the FMU: the status is checked.
    let e = inst
        .set_real("y", 1.0)
        .expect_err("y is an output")
        .to_string();
    assert!(e.contains("fmi2SetReal") && e.contains("nan_gain"), "{e}");
}

#[test]
fn unknown_and_mistyped_variables_are_named() {
    let tmp = TempDir::new("names");
    let path = build_fmu(&tmp, &Spec::default());
    let fmu = Fmu::load(&path).expect("load");
    let mut inst = Instance::new(&fmu, "g").expect("instantiate");
    for e in [
        inst.get_real("no_such_var")
            .expect_err("unknown")
            .to_string(),
        inst.set_real("no_such_var", 1.0)
            .expect_err("unknown")
            .to_string(),
        inst.set_from_str("no_such_var", "1")
            .expect_err("unknown")
            .to_string(),
    ] {
        assert!(e.contains("'no_such_var'") && e.contains("'g'"), "{e}");
    }
    let e = inst.get_real("no_such_var").expect_err("unknown");
    assert!(matches!(e, FmiError::UnknownVariable { .. }), "{e:?}");
    assert!(
        e.to_string().contains("u, k, y, n, on"),
        "the hint lists the variables: {e}"
    );
    let e = inst.get_integer("u").expect_err("u is Real").to_string();
    assert!(e.contains("'u'") && e.contains("Real"), "{e}");
    let e = inst
        .set_from_str("k", "two")
        .expect_err("not a number")
        .to_string();
    assert!(e.contains("g.k") && e.contains("two"), "{e}");
}

#[test]
fn a_missing_function_is_named() {
    let tmp = TempDir::new("nodostep");
    let path = build_fmu(
        &tmp,
        &Spec {
            defines: &["OMIT_DOSTEP"],
            ..Spec::default()
        },
    );
    let e = load_err(&path);
    assert!(e.contains("fmi2DoStep"), "{e}");
    assert!(
        e.contains("Gain.so") && e.contains(&path.display().to_string()),
        "{e}"
    );
}

#[test]
fn a_wrong_platform_folder_names_the_expected_one() {
    let tmp = TempDir::new("win64");
    let path = build_fmu(
        &tmp,
        &Spec {
            platform: "win64",
            ..Spec::default()
        },
    );
    let e = load_err(&path);
    assert!(e.contains("linux64"), "{e}");
    assert!(e.contains("win64"), "and lists what the FMU has: {e}");
}

#[test]
fn an_fmi3_description_wants_the_fmi3_platform_folder() {
    let tmp = TempDir::new("fmi3plat");
    let xml = r#"<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="Gain" instantiationToken="{gain-1}">
  <CoSimulation modelIdentifier="Gain"/>
  <ModelVariables>
    <Float64 name="u" valueReference="0" causality="input" start="0"/>
  </ModelVariables>
</fmiModelDescription>"#;
    let path = build_fmu(
        &tmp,
        &Spec {
            xml: Some(xml.into()),
            ..Spec::default()
        },
    );
    let e = load_err(&path);
    assert!(e.contains("x86_64-linux") && e.contains("linux64"), "{e}");
}

#[test]
fn a_guid_mismatch_is_a_null_from_fmi2instantiate() {
    let tmp = TempDir::new("guid");
    let path = build_fmu(
        &tmp,
        &Spec {
            xml: Some(gain_xml("{gain-2}")),
            ..Spec::default()
        },
    );
    let fmu = Fmu::load(&path).expect("the FMU itself loads");
    let (r, log) = with_log(|| Instance::new(&fmu, "wrong_guid"));
    let e = r.expect_err("fmi2Instantiate returns NULL").to_string();
    assert!(e.contains("fmi2Instantiate") && e.contains("NULL"), "{e}");
    assert!(e.contains("wrong_guid") && e.contains("{gain-2}"), "{e}");
    assert!(log.contains("wrong guid {gain-2} (want {gain-1})"), "{log}");
    assert_eq!(counters(&fmu), (0, 0, 0));
}

#[test]
fn a_corrupt_zip_is_not_a_valid_zip() {
    let tmp = TempDir::new("corrupt");
    let path = tmp.0.join("Corrupt.fmu");
    // Deterministic noise (xorshift), no zip signature anywhere.
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let bytes: Vec<u8> = (0..4096)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 24) as u8
        })
        .collect();
    std::fs::write(&path, bytes).expect("write");
    let e = load_err(&path);
    assert!(e.contains("not a valid zip"), "{e}");
    assert!(e.contains("Corrupt.fmu"), "{e}");
    // and a file that is not there at all
    let e = load_err(&tmp.0.join("Absent.fmu"));
    assert!(e.contains("Absent.fmu"), "{e}");
}

#[test]
fn malformed_or_missing_xml_names_modeldescription() {
    let tmp = TempDir::new("xml");
    let broken = gain_xml("{gain-1}").replace("</ModelVariables>", "</ModelVariablez>");
    let path = build_fmu(
        &tmp,
        &Spec {
            xml: Some(broken),
            ..Spec::default()
        },
    );
    let e = load_err(&path);
    assert!(e.contains("modelDescription.xml"), "{e}");

    for (tag, xml) in [
        (
            "noversion",
            gain_xml("{gain-1}").replace("fmiVersion=\"2.0\"", ""),
        ),
        (
            "fmi1",
            gain_xml("{gain-1}").replace("fmiVersion=\"2.0\"", "fmiVersion=\"1.0\""),
        ),
        (
            "noguid",
            gain_xml("{gain-1}").replace("guid=\"{gain-1}\"", ""),
        ),
        (
            "nocs",
            gain_xml("{gain-1}").replace("<CoSimulation", "<ModelExchange"),
        ),
        (
            "novr",
            gain_xml("{gain-1}").replace("valueReference=\"2\"", "valueReference=\"two\""),
        ),
    ] {
        let t = TempDir::new(tag);
        let e = load_err(&build_fmu(
            &t,
            &Spec {
                xml: Some(xml),
                ..Spec::default()
            },
        ));
        assert!(e.contains("modelDescription.xml"), "{tag}: {e}");
    }

    let t = TempDir::new("noxml");
    let e = load_err(&build_fmu(
        &t,
        &Spec {
            xml: None,
            ..Spec::default()
        },
    ));
    assert!(e.contains("modelDescription.xml"), "{e}");
}

#[test]
fn instances_outlive_the_callers_fmu_handle() {
    // Instances hold the Fmu: dropping the caller's Arc first must not unload the library.
    let tmp = TempDir::new("arc");
    let path = build_fmu(&tmp, &Spec::default());
    let fmu = Fmu::load(&path).expect("load");
    let dir = fmu.dir().to_path_buf();
    let mut inst = Instance::new(&fmu, "orphan").expect("instantiate");
    drop(fmu);
    assert!(dir.exists());
    inst.set_real("u", 1.5).expect("set");
    inst.enter_initialization(0.0, None).expect("enter");
    inst.exit_initialization().expect("exit");
    inst.do_step(0.0, 1.0).expect("step");
    assert_eq!(inst.get_real("y").expect("y"), 3.0);
    // Instances move between threads (Send).
    let h = std::thread::spawn(move || {
        inst.do_step(1.0, 1.0).expect("step on another thread");
        inst.get_integer("n").expect("n")
    });
    assert_eq!(h.join().expect("join"), 2);
    assert!(
        !dir.exists(),
        "the last instance took the unpacked directory with it"
    );
}

/// theta of eq. (4) from rest for a constant PWM difference of 2 (u_R = 51, u_L = 49).
fn eq4_theta(t: f64) -> f64 {
    let k = 2.0 * 0.25 * 10.0 / 0.0219;
    let p = 0.3129 / 0.0219;
    k * (t * t / (2.0 * p) - t / (p * p) + (-(-p * t).exp_m1()) / (p * p * p))
}

#[test]
fn our_fmi3_plant_follows_eq4() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/fmu/fmi3/TwoRotorPlant.fmu");
    if !path.is_file() {
        // Not a silent pass: say so on the real stderr (not the captured test output).
        let _ = writeln!(
            std::io::stderr(),
            "SKIPPED our_fmi3_plant_follows_eq4: {} is absent (run `cargo fmu`)",
            path.display()
        );
        return;
    }
    let fmu = Fmu::load(&path).expect("load TwoRotorPlant.fmu");
    assert_eq!(fmu.md.version, Version::V3);
    let mut p = Instance::new(&fmu, "plant").expect("instantiate");
    p.enter_initialization(0.0, None).expect("enter");
    p.exit_initialization().expect("exit");
    assert_eq!(p.get_real("theta").expect("theta"), 0.0);
    p.set_real("u_R", 51.0).expect("u_R");
    p.set_real("u_L", 49.0).expect("u_L");
    p.do_step(0.0, 2.0).expect("doStep");
    let (got, want) = (p.get_real("theta").expect("theta"), eq4_theta(2.0));
    assert!(
        (got - want).abs() <= 1e-9,
        "theta(2 s) = {got:.15}, eq. (4) gives {want:.15}, diff {:.3e}",
        got - want
    );
    assert!(got > 20.0, "it moved: {got}");
    // Typed access on FMI 3: Int32 and Boolean parameters read back their start values.
    assert_eq!(p.get_integer("seed").expect("seed"), 1);
    assert!(!p.get_boolean("noise").expect("noise"));
}
