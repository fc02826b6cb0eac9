//! `cargo fmu`: builds the FMU binary once per FMI version and platform and packs
//! target/fmu/fmi2/{TwoRotorController,TwoRotorPlant}.fmu, the same under target/fmu/fmi3/, and
//! target/fmu/TwoRotorLoop.ssp (the two FMI 2 FMUs in a closed loop, in the form fmpy, libcosim
//! and Ecos all load) and target/fmu/TwoRotorLoopIO.ssp (the same with the system-level input
//! and outputs, which libcosim and Ecos refuse). `--platforms LIST` picks the platforms; by
//! default every platform whose toolchain is present, naming each one left out and what it needs.

use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use tworotor_fmu::vars::{Causality, Fmi, Kind, Var, documentation, model_description};

const USAGE: &str = "usage: cargo fmu [--platforms LIST]
  LIST: comma-separated platforms out of x86_64-linux (FMI 2: linux64), x86_64-windows
  (FMI 2: win64) and aarch64-linux (FMI 3 only); default: every platform whose toolchain is
  present. macOS (darwin64, x86_64-darwin, aarch64-darwin) needs Apple's SDK and cannot be
  built here.";

/// A platform the FMUs can carry a binary for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Platform {
    /// The FMI 3 platform tuple, which `--platforms` takes.
    fmi3: &'static str,
    /// The FMI 2 platform name; FMI 2 names none for aarch64.
    fmi2: Option<&'static str>,
    /// The Rust target.
    triple: &'static str,
    /// The linker of a cross build (the host's own build uses cargo's default) and the Debian
    /// package that has it.
    linker: &'static str,
    linker_package: &'static str,
    /// The file cargo writes, and the extension the FMU's binary has.
    lib: &'static str,
    ext: &'static str,
}

const PLATFORMS: [Platform; 3] = [
    Platform {
        fmi3: "x86_64-linux",
        fmi2: Some("linux64"),
        triple: "x86_64-unknown-linux-gnu",
        linker: "x86_64-linux-gnu-gcc",
        linker_package: "gcc-x86-64-linux-gnu",
        lib: "libtworotor_fmu.so",
        ext: "so",
    },
    // Statically linked runtime (crt-static, libgcc, winpthread): see .cargo/config.toml.
    Platform {
        fmi3: "x86_64-windows",
        fmi2: Some("win64"),
        triple: "x86_64-pc-windows-gnu",
        linker: "x86_64-w64-mingw32-gcc",
        linker_package: "mingw-w64",
        lib: "tworotor_fmu.dll",
        ext: "dll",
    },
    Platform {
        fmi3: "aarch64-linux",
        fmi2: None,
        triple: "aarch64-unknown-linux-gnu",
        linker: "aarch64-linux-gnu-gcc",
        linker_package: "gcc-aarch64-linux-gnu",
        lib: "libtworotor_fmu.so",
        ext: "so",
    },
];

impl Platform {
    /// The platform directory under binaries/ for `fmi`, if that standard names one.
    fn dir(&self, fmi: Fmi) -> Option<&'static str> {
        match fmi {
            Fmi::V2 => self.fmi2,
            Fmi::V3 => Some(self.fmi3),
        }
    }

    fn label(&self) -> String {
        match self.fmi2 {
            Some(n) => format!("{} (FMI 2: {n})", self.fmi3),
            None => format!("{} (FMI 3 only)", self.fmi3),
        }
    }

    /// The environment variable through which cargo takes this target's linker.
    fn linker_var(&self) -> String {
        format!(
            "CARGO_TARGET_{}_LINKER",
            self.triple.to_uppercase().replace('-', "_")
        )
    }

    /// The linker a cross build uses: the user's choice, else ours.
    fn cross_linker(&self) -> String {
        std::env::var(self.linker_var()).unwrap_or_else(|_| self.linker.to_string())
    }

    /// What `tools` lacks to build the platform (empty: it can).
    fn missing(&self, tools: &Toolchains) -> Vec<String> {
        if self.triple == tools.host {
            return Vec::new();
        }
        let mut needs = Vec::new();
        if !(tools.has_target)(self.triple) {
            needs.push(format!(
                "the Rust target {t} (`rustup target add {t}`)",
                t = self.triple
            ));
        }
        let linker = (tools.linker)(self);
        if !(tools.runs)(&linker) {
            needs.push(format!(
                "the linker {linker} (Debian: `apt-get install {}`)",
                self.linker_package
            ));
        }
        needs
    }
}

/// What the machine has: the host's target, and probes for the others' toolchains (the real
/// ones in `main`, stand-ins in the tests).
struct Toolchains<'a> {
    host: String,
    /// Whether the Rust standard library of a target is installed.
    has_target: &'a dyn Fn(&str) -> bool,
    /// The linker a cross build of a platform uses.
    linker: &'a dyn Fn(&Platform) -> String,
    /// Whether a command runs.
    runs: &'a dyn Fn(&str) -> bool,
}

impl std::fmt::Debug for Toolchains<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Toolchains")
            .field("host", &self.host)
            .finish_non_exhaustive()
    }
}

fn command_runs(cmd: &str) -> bool {
    Command::new(cmd)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

fn rustc() -> String {
    std::env::var("RUSTC").unwrap_or_else(|_| "rustc".into())
}

/// The host's Rust target, from `rustc -vV`.
fn host_triple() -> Result<String, String> {
    let o = Command::new(rustc())
        .arg("-vV")
        .output()
        .map_err(|e| format!("cannot run rustc: {e}"))?;
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .find_map(|l| l.strip_prefix("host: "))
        .map(|h| h.trim().to_string())
        .ok_or_else(|| "`rustc -vV` names no host".to_string())
}

/// Whether the standard library of `triple` is installed (rustup or not).
fn rust_target_installed(triple: &str) -> bool {
    let Ok(o) = Command::new(rustc())
        .args(["--print", "target-libdir", "--target", triple])
        .output()
    else {
        return false;
    };
    let dir = PathBuf::from(String::from_utf8_lossy(&o.stdout).trim());
    o.status.success()
        && std::fs::read_dir(dir).is_ok_and(|mut d| {
            d.any(|e| e.is_ok_and(|e| e.file_name().to_string_lossy().starts_with("libstd-")))
        })
}

/// The platform named `name` (its FMI 3 tuple or its FMI 2 name).
fn platform_named(name: &str) -> Result<Platform, String> {
    if let Some(p) = PLATFORMS
        .iter()
        .find(|p| p.fmi3 == name || p.fmi2 == Some(name))
    {
        return Ok(*p);
    }
    if name.contains("darwin") || name.contains("macos") {
        return Err(format!(
            "{name}: macOS is not supported: its binaries need Apple's SDK, which a Linux machine does not have"
        ));
    }
    let known: Vec<String> = PLATFORMS.iter().map(Platform::label).collect();
    Err(format!(
        "unknown platform {name:?}; known: {}",
        known.join(", ")
    ))
}

/// The platforms to build: those of `--platforms` (each must be buildable), else every one
/// whose toolchain is present; and a note for each one left out, naming what it needs.
fn select(
    requested: Option<&str>,
    tools: &Toolchains,
) -> Result<(Vec<Platform>, Vec<String>), String> {
    let mut chosen: Vec<Platform> = Vec::new();
    let mut notes = Vec::new();
    match requested {
        Some(list) => {
            for name in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
                let p = platform_named(name)?;
                let needs = p.missing(tools);
                if !needs.is_empty() {
                    return Err(format!(
                        "cannot build {}: needs {}",
                        p.label(),
                        needs.join(" and ")
                    ));
                }
                if !chosen.contains(&p) {
                    chosen.push(p);
                }
            }
        }
        None => {
            for p in PLATFORMS {
                let needs = p.missing(tools);
                if needs.is_empty() {
                    chosen.push(p);
                } else {
                    notes.push(format!(
                        "leaving out {}: needs {}",
                        p.label(),
                        needs.join(" and ")
                    ));
                }
            }
        }
    }
    if !chosen.iter().any(|p| p.fmi2.is_some()) {
        return Err(
            "no FMI 2 platform (x86_64-linux or x86_64-windows) to build: the FMI 2 FMUs would carry no binary"
                .into(),
        );
    }
    Ok((chosen, notes))
}

fn target_dir() -> PathBuf {
    if let Ok(d) = std::env::var("CARGO_TARGET_DIR") {
        return PathBuf::from(d);
    }
    // target/release/fmu-pack -> target
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().and_then(Path::parent).map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("target"))
}

/// Builds the FMU library for `fmi` on `p` in release and returns its bytes. The host's own
/// build goes without `--target`, to target/release.
fn build(fmi: Fmi, p: &Platform, host: &str, target: &Path) -> Result<Vec<u8>, String> {
    let feature = match fmi {
        Fmi::V2 => "fmi2",
        Fmi::V3 => "fmi3",
    };
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args([
        "build",
        "-q",
        "--release",
        "--locked",
        "-p",
        "tworotor-fmu",
        "--lib",
        "--features",
        feature,
    ]);
    let dir = if p.triple == host {
        target.join("release")
    } else {
        cmd.args(["--target", p.triple])
            .env(p.linker_var(), p.cross_linker());
        target.join(p.triple).join("release")
    };
    let st = cmd.status().map_err(|e| format!("cannot run cargo: {e}"))?;
    if !st.success() {
        return Err(format!(
            "cargo build --features {feature} --target {} failed",
            p.triple
        ));
    }
    let lib = dir.join(p.lib);
    std::fs::read(&lib).map_err(|e| format!("{}: {e}", lib.display()))
}

fn zip(path: &Path, files: &[(String, Vec<u8>)]) -> Result<(), String> {
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let f = std::fs::File::create(path).map_err(|e| err(&e))?;
    let mut z = zip::ZipWriter::new(f);
    let opt = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .unix_permissions(0o644);
    // The binary is stored, not deflated: unpacking it is then a copy, which is most of a
    // master's start-up (the FMU grows from about 320 KB to 800 KB).
    let stored = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Stored)
        .unix_permissions(0o755);
    for (name, data) in files {
        let o = if name.starts_with("binaries/") {
            stored
        } else {
            opt
        };
        z.start_file(name.as_str(), o).map_err(|e| err(&e))?;
        z.write_all(data).map_err(|e| err(&e))?;
    }
    z.finish().map_err(|e| err(&e))?;
    Ok(())
}

/// The SSP's component name of a model.
fn instance(kind: Kind) -> &'static str {
    match kind {
        Kind::Controller => "controller",
        Kind::Plant => "plant",
    }
}

/// The loop's connections, from the variable tables: every output of one model feeds the input
/// of the same name of the other (u_R, u_L: controller to plant; y_a, y_g: plant to controller).
fn loop_connections() -> Vec<(Kind, &'static Var, Kind, &'static Var)> {
    let mut out = Vec::new();
    for from in Kind::ALL {
        for o in from
            .vars()
            .iter()
            .filter(|v| v.causality == Causality::Output)
        {
            for to in Kind::ALL.into_iter().filter(|&k| k != from) {
                if let Some(i) = to
                    .vars()
                    .iter()
                    .find(|v| v.causality == Causality::Input && v.name == o.name)
                {
                    out.push((from, o, to, i));
                }
            }
        }
    }
    out
}

/// The controller's sample period: the start value of its `Ts` parameter.
fn controller_ts() -> f64 {
    Kind::Controller
        .vars()
        .iter()
        .find(|v| v.name == "Ts")
        .and_then(|v| v.start)
        .expect("the controller's table has Ts with a start value")
}

/// Stop time of the SSP's default experiment (s): the step response of `tworotor simulate
/// --scenario step:X` settles within it.
const SSP_STOP: f64 = 10.0;

/// The loop's outputs that the system-level form exposes as system outputs.
const SYSTEM_OUTPUTS: [(Kind, &str); 3] = [
    (Kind::Plant, "theta"),
    (Kind::Controller, "theta_hat"),
    (Kind::Controller, "u"),
];

/// The variable `name` of `kind`'s table.
fn var(kind: Kind, name: &str) -> &'static Var {
    kind.vars()
        .iter()
        .find(|v| v.name == name)
        .unwrap_or_else(|| panic!("{} has no variable {name}", kind.id()))
}

/// The two forms of the SSD, one SSP each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Ssd {
    /// TwoRotorLoop.ssp, the form fmpy (`fmpy.ssp.simulate_ssp`, which validates against the
    /// SSP 1.0 schema), libcosim (libcosimpy) and Ecos (ecospy) all load:
    /// - every Connection names both its startElement and its endElement: libcosim's and
    ///   Ecos's SSP parsers look both up among the components and refuse a connection to or
    ///   from a system-level connector (libcosim: `No such node (<xmlattr>.startElement)`;
    ///   Ecos: `No element named:`). So there is no system-level connector: the outputs are
    ///   read per component (plant.theta, controller.theta_hat, controller.u);
    /// - a component declares as connectors its outputs and only its connected inputs: fmpy's
    ///   simulate_ssp fails on a declared input (or system output) without a connection, so the
    ///   controller's theta_ref is set through each master's API (its FMU start value is 0).
    Components,
    /// TwoRotorLoopIO.ssp, the SSP standard's system-level form: the unconnected inputs
    /// (theta_ref) are system inputs and SYSTEM_OUTPUTS system outputs, connected to and from the
    /// components by Connections without endElement or startElement. fmpy runs it (and drives
    /// theta_ref through `input=`), an fmutool container built from it has that input and those
    /// outputs, `tworotor cosim` drives theta_ref from a scenario; libcosim and Ecos refuse it.
    SystemIo,
}

/// SystemStructure.ssd: the controller and plant FMUs and the four connections that close the
/// loop (and, in the system-level form, the system's inputs and outputs). The default
/// experiment carries the OSP annotation with the fixed step Ts: libcosim takes its algorithm
/// from it (without one, `cosim_ssp_execution_create` crashes).
fn ssd(form: Ssd) -> String {
    let conns = loop_connections();
    let connected = |kind: Kind, v: &Var| {
        conns
            .iter()
            .any(|&(_, _, to, i)| to == kind && i.name == v.name)
    };
    // (kind, input) of every input no other component feeds
    let loose: Vec<(Kind, &Var)> = Kind::ALL
        .into_iter()
        .flat_map(|k| k.vars().iter().map(move |v| (k, v)))
        .filter(|&(k, v)| v.causality == Causality::Input && !connected(k, v))
        .collect();
    let connector = |name: &str, kind: &str, v: &Var, indent: &str| {
        format!(
            r#"{indent}<ssd:Connector name="{name}" kind="{kind}"><ssc:{}/></ssd:Connector>"#,
            v.ty.name(Fmi::V2)
        )
    };
    let mut s = String::from(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations" version="1.0" name="TwoRotorLoop">
  <ssd:System name="TwoRotorLoop" description="TwoRotorController and TwoRotorPlant in a closed loop (the paper's Fig. 4)">
"#,
    );
    if form == Ssd::SystemIo {
        s.push_str("    <ssd:Connectors>\n");
        for (_, v) in &loose {
            let _ = writeln!(s, "{}", connector(v.name, "input", v, "      "));
        }
        for (k, name) in SYSTEM_OUTPUTS {
            let _ = writeln!(s, "{}", connector(name, "output", var(k, name), "      "));
        }
        s.push_str("    </ssd:Connectors>\n");
    }
    s.push_str("    <ssd:Elements>\n");
    for kind in Kind::ALL {
        let _ = writeln!(
            s,
            r#"      <ssd:Component name="{}" type="application/x-fmu-sharedlibrary" source="resources/{}.fmu">
        <ssd:Connectors>"#,
            instance(kind),
            kind.id()
        );
        for v in kind.vars() {
            let declared = match v.causality {
                Causality::Output => Some("output"),
                Causality::Input if connected(kind, v) || form == Ssd::SystemIo => Some("input"),
                _ => None,
            };
            if let Some(k) = declared {
                let _ = writeln!(s, "{}", connector(v.name, k, v, "          "));
            }
        }
        s.push_str("        </ssd:Connectors>\n      </ssd:Component>\n");
    }
    s.push_str("    </ssd:Elements>\n    <ssd:Connections>\n");
    for (from, o, to, i) in &conns {
        let _ = writeln!(
            s,
            r#"      <ssd:Connection startElement="{}" startConnector="{}" endElement="{}" endConnector="{}"/>"#,
            instance(*from),
            o.name,
            instance(*to),
            i.name
        );
    }
    if form == Ssd::SystemIo {
        for (k, v) in &loose {
            let _ = writeln!(
                s,
                r#"      <ssd:Connection startConnector="{n}" endElement="{}" endConnector="{n}"/>"#,
                instance(*k),
                n = v.name
            );
        }
        for (k, name) in SYSTEM_OUTPUTS {
            let _ = writeln!(
                s,
                r#"      <ssd:Connection startElement="{}" startConnector="{name}" endConnector="{name}"/>"#,
                instance(k)
            );
        }
    }
    let _ = write!(
        s,
        r#"    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="{SSP_STOP:?}">
    <ssd:Annotations>
      <ssc:Annotation type="com.opensimulationplatform">
        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{:?}"/></osp:Algorithm>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"#,
        controller_ts()
    );
    s
}

fn run(requested: Option<&str>) -> Result<(), String> {
    let host = host_triple()?;
    let tools = Toolchains {
        host: host.clone(),
        has_target: &rust_target_installed,
        linker: &Platform::cross_linker,
        runs: &command_runs,
    };
    let (platforms, notes) = select(requested, &tools)?;
    for n in notes {
        eprintln!("cargo fmu: {n}");
    }
    let target = target_dir();
    let out = target.join("fmu");
    let mut fmi2_fmus = Vec::new();
    for fmi in [Fmi::V2, Fmi::V3] {
        let mut binaries = Vec::new();
        for p in &platforms {
            if let Some(dir) = p.dir(fmi) {
                binaries.push((dir, p.ext, build(fmi, p, &host, &target)?));
            }
        }
        let d = out.join(match fmi {
            Fmi::V2 => "fmi2",
            Fmi::V3 => "fmi3",
        });
        std::fs::create_dir_all(&d).map_err(|e| format!("{}: {e}", d.display()))?;
        let names: Vec<&str> = binaries.iter().map(|(dir, _, _)| *dir).collect();
        for kind in Kind::ALL {
            let mut files = vec![(
                "modelDescription.xml".to_string(),
                model_description(kind, fmi).into_bytes(),
            )];
            for (dir, ext, lib) in &binaries {
                files.push((format!("binaries/{dir}/{}.{ext}", kind.id()), lib.clone()));
            }
            files.push((
                "documentation/index.html".to_string(),
                documentation(kind, fmi).into_bytes(),
            ));
            let path = d.join(format!("{}.fmu", kind.id()));
            zip(&path, &files)?;
            println!("{} ({})", path.display(), names.join(", "));
            if fmi == Fmi::V2 {
                let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
                fmi2_fmus.push((format!("resources/{}.fmu", kind.id()), bytes));
            }
        }
    }
    for (form, name) in [
        (Ssd::Components, "TwoRotorLoop.ssp"),
        (Ssd::SystemIo, "TwoRotorLoopIO.ssp"),
    ] {
        let mut files = vec![("SystemStructure.ssd".to_string(), ssd(form).into_bytes())];
        files.extend(fmi2_fmus.iter().cloned());
        let ssp = out.join(name);
        zip(&ssp, &files)?;
        println!("{}", ssp.display());
    }
    Ok(())
}

/// `--platforms LIST` (or `--platforms=LIST`), if given.
fn parse_args(args: &[String]) -> Result<Option<String>, String> {
    let mut platforms = None;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        if let Some(v) = a.strip_prefix("--platforms=") {
            platforms = Some(v.to_string());
        } else if a == "--platforms" {
            let v = it.next().ok_or("--platforms needs a LIST")?;
            platforms = Some(v.clone());
        } else {
            return Err(format!("unexpected argument {a:?}"));
        }
    }
    Ok(platforms)
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "-h" || a == "--help") {
        println!("{USAGE}");
        return ExitCode::SUCCESS;
    }
    let result = parse_args(&args).and_then(|requested| run(requested.as_deref()));
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("cargo fmu: error: {e}");
            if e.starts_with("unexpected argument") || e.starts_with("--platforms") {
                eprintln!("{USAGE}");
            }
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `select` on an x86_64 Linux host that has the Rust targets and linkers listed.
    fn check_select(
        requested: Option<&str>,
        targets: &[&str],
        linkers: &[&str],
    ) -> Result<(Vec<&'static str>, Vec<String>), String> {
        let has_target = |t: &str| targets.contains(&t);
        let runs = |l: &str| linkers.contains(&l);
        let linker = |p: &Platform| p.linker.to_string();
        let tools = Toolchains {
            host: "x86_64-unknown-linux-gnu".into(),
            has_target: &has_target,
            linker: &linker,
            runs: &runs,
        };
        select(requested, &tools).map(|(ps, notes)| (ps.iter().map(|p| p.fmi3).collect(), notes))
    }

    const ALL_TARGETS: [&str; 2] = ["x86_64-pc-windows-gnu", "aarch64-unknown-linux-gnu"];
    const ALL_LINKERS: [&str; 2] = ["x86_64-w64-mingw32-gcc", "aarch64-linux-gnu-gcc"];

    #[test]
    fn by_default_every_platform_with_a_toolchain() {
        let (ps, notes) = check_select(None, &ALL_TARGETS, &ALL_LINKERS).expect("select");
        assert_eq!(ps, ["x86_64-linux", "x86_64-windows", "aarch64-linux"]);
        assert!(notes.is_empty(), "{notes:?}");
    }

    #[test]
    fn a_platform_left_out_is_named_with_what_it_needs() {
        // mingw missing, and the aarch64 Rust target too
        let (ps, notes) = check_select(None, &ALL_TARGETS[..1], &ALL_LINKERS[1..]).expect("select");
        assert_eq!(ps, ["x86_64-linux"]);
        assert_eq!(
            notes,
            [
                "leaving out x86_64-windows (FMI 2: win64): needs the linker x86_64-w64-mingw32-gcc (Debian: `apt-get install mingw-w64`)",
                "leaving out aarch64-linux (FMI 3 only): needs the Rust target aarch64-unknown-linux-gnu (`rustup target add aarch64-unknown-linux-gnu`)",
            ]
        );
        // nothing at all beyond the host
        let (ps, notes) = check_select(None, &[], &[]).expect("select");
        assert_eq!(ps, ["x86_64-linux"]);
        assert_eq!(notes.len(), 2);
        assert!(notes[0].contains("rustup target add x86_64-pc-windows-gnu"));
        assert!(notes[0].contains(" and the linker x86_64-w64-mingw32-gcc"));
    }

    #[test]
    fn platforms_by_fmi3_or_fmi2_name_once_each_in_order() {
        let (ps, notes) = check_select(
            Some("win64, x86_64-linux,x86_64-windows"),
            &ALL_TARGETS,
            &ALL_LINKERS,
        )
        .expect("select");
        assert_eq!(ps, ["x86_64-windows", "x86_64-linux"]);
        assert!(notes.is_empty());
        let (ps, _) = check_select(Some("linux64"), &[], &[]).expect("select");
        assert_eq!(ps, ["x86_64-linux"]);
    }

    #[test]
    fn a_requested_platform_without_its_toolchain_is_an_error() {
        let e = check_select(
            Some("linux64,aarch64-linux"),
            &ALL_TARGETS,
            &ALL_LINKERS[..1],
        )
        .expect_err("no aarch64 linker");
        assert_eq!(
            e,
            "cannot build aarch64-linux (FMI 3 only): needs the linker aarch64-linux-gnu-gcc (Debian: `apt-get install gcc-aarch64-linux-gnu`)"
        );
    }

    #[test]
    fn unknown_macos_and_fmi2less_lists_are_errors() {
        let e = check_select(Some("win32"), &[], &[]).expect_err("unknown");
        assert!(e.starts_with("unknown platform \"win32\"; known: x86_64-linux (FMI 2: linux64), x86_64-windows (FMI 2: win64), aarch64-linux"), "{e}");
        for mac in ["darwin64", "aarch64-darwin", "x86_64-darwin"] {
            let e = check_select(Some(mac), &[], &[]).expect_err("macOS");
            assert!(e.contains("Apple's SDK"), "{e}");
        }
        let e = check_select(Some("aarch64-linux"), &ALL_TARGETS, &ALL_LINKERS)
            .expect_err("no FMI 2 binary");
        assert!(e.contains("the FMI 2 FMUs would carry no binary"), "{e}");
        let e = check_select(Some(""), &[], &[]).expect_err("empty list");
        assert!(e.contains("no FMI 2 platform"), "{e}");
    }

    #[test]
    fn the_host_needs_no_cross_toolchain() {
        let has_target = |_: &str| false;
        let runs = |_: &str| false;
        let linker = |p: &Platform| p.linker.to_string();
        let tools = Toolchains {
            host: "aarch64-unknown-linux-gnu".into(),
            has_target: &has_target,
            linker: &linker,
            runs: &runs,
        };
        // on an aarch64 host, x86_64 Linux is the cross build
        let e = select(Some("aarch64-linux,linux64"), &tools).expect_err("no x86_64 toolchain");
        assert!(e.starts_with("cannot build x86_64-linux (FMI 2: linux64): needs the Rust target x86_64-unknown-linux-gnu"), "{e}");
        let aarch64 = platform_named("aarch64-linux").expect("known");
        assert!(aarch64.missing(&tools).is_empty());
        let x86 = platform_named("x86_64-linux").expect("known");
        assert_eq!(x86.missing(&tools).len(), 2);
    }

    #[test]
    fn the_ssd_closes_the_loop_by_name_with_component_connections_only() {
        let names: Vec<(&str, &str, &str)> = loop_connections()
            .iter()
            .map(|&(from, o, to, i)| {
                assert_eq!(o.name, i.name);
                (instance(from), o.name, instance(to))
            })
            .collect();
        assert_eq!(
            names,
            [
                ("controller", "u_R", "plant"),
                ("controller", "u_L", "plant"),
                ("plant", "y_a", "controller"),
                ("plant", "y_g", "controller"),
            ]
        );
        let s = ssd(Ssd::Components);
        // every connection names both elements; no system-level connector or connection
        assert_eq!(s.matches("<ssd:Connection ").count(), 4);
        assert_eq!(s.matches(" startElement=").count(), 4);
        assert_eq!(s.matches(" endElement=").count(), 4);
        assert_eq!(
            s.matches("<ssd:Connectors>").count(),
            2,
            "only the components'"
        );
        // theta_ref is unconnected, so not a connector (fmpy needs every input connected)
        assert!(!s.contains("\"theta_ref\""), "{s}");
        assert!(s.contains(r#"<osp:FixedStepAlgorithm baseStepSize="0.0243"/>"#));
    }

    #[test]
    fn the_system_level_form_adds_theta_ref_in_and_the_system_outputs() {
        let s = ssd(Ssd::SystemIo);
        assert_eq!(s.matches("<ssd:Connection ").count(), 4 + 1 + 3);
        assert!(s.contains(r#"<ssd:Connection startConnector="theta_ref" endElement="controller" endConnector="theta_ref"/>"#), "{s}");
        for (k, name) in SYSTEM_OUTPUTS {
            assert_eq!(var(k, name).causality, Causality::Output, "{name}");
            assert!(s.contains(&format!(
                r#"<ssd:Connection startElement="{}" startConnector="{name}" endConnector="{name}"/>"#,
                instance(k)
            )));
            assert!(s.contains(&format!(
                r#"      <ssd:Connector name="{name}" kind="output">"#
            )));
        }
        assert!(s.contains(r#"      <ssd:Connector name="theta_ref" kind="input">"#));
    }

    #[test]
    fn arguments() {
        let a = |v: &[&str]| parse_args(&v.iter().map(|s| s.to_string()).collect::<Vec<_>>());
        assert_eq!(a(&[]), Ok(None));
        assert_eq!(a(&["--platforms", "win64"]), Ok(Some("win64".into())));
        assert_eq!(
            a(&["--platforms=linux64,win64"]),
            Ok(Some("linux64,win64".into()))
        );
        assert!(a(&["--platforms"]).is_err());
        assert!(a(&["--release"]).is_err());
    }
}
