//! A native FMI 2.0 / 3.0 co-simulation importer (I/O layer, not the pure core): unzip an FMU,
//! parse its modelDescription.xml, load its binary with libloading, and drive instances through
//! a safe RAII wrapper with typed get/set by variable name.
//!
//! Architecture Invariant: a loaded `Library` outlives every instance whose code lives in it
//! (instances hold an `Arc<Fmu>`); every FMI status is checked, and an error names the function
//! and the instance. FMU log messages go to `tracing` (FMI 2 through the C shim `shim.c`, since
//! its logger is C-variadic).

pub mod master;
mod value;

pub use value::Value;

use std::collections::HashMap;
use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// An import or co-simulation failure, naming the file, function or instance.
#[derive(Debug, thiserror::Error)]
pub enum FmiError {
    #[error("{path}: {msg}")]
    File { path: PathBuf, msg: String },
    #[error("{path}: modelDescription.xml: {msg}")]
    Xml { path: PathBuf, msg: String },
    #[error("{path}: the binary {lib} does not export {func}")]
    MissingFunction {
        path: PathBuf,
        lib: String,
        func: String,
    },
    #[error("{path}: no binary for this platform: expected {want}, the FMU has [{have}]")]
    Platform {
        path: PathBuf,
        want: String,
        have: String,
    },
    #[error("{func} of instance '{instance}' returned {status}")]
    Status {
        func: String,
        instance: String,
        status: String,
    },
    #[error("{func} of instance '{instance}' failed: {msg}")]
    Call {
        func: String,
        instance: String,
        msg: String,
    },
    #[error("instance '{instance}' has no variable '{name}'{hint}")]
    UnknownVariable {
        instance: String,
        name: String,
        hint: String,
    },
    #[error("{0}")]
    Other(String),
}

/// FMI version of an FMU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Version {
    /// FMI 2.0.
    V2,
    /// FMI 3.0.
    V3,
}

/// An FMI status code (`fmi2Status` / `fmi3Status`; Pending exists in FMI 2 only).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    Ok,
    Warning,
    Discard,
    Error,
    Fatal,
    Pending,
}

impl Status {
    /// The status a function of standard `v` returned, or None for a code outside the enum.
    pub fn from_raw(v: Version, s: c_int) -> Option<Status> {
        Some(match (v, s) {
            (_, 0) => Status::Ok,
            (_, 1) => Status::Warning,
            (_, 2) => Status::Discard,
            (_, 3) => Status::Error,
            (_, 4) => Status::Fatal,
            (Version::V2, 5) => Status::Pending,
            _ => return None,
        })
    }

    fn name(s: Option<Status>) -> &'static str {
        match s {
            Some(Status::Ok) => "OK",
            Some(Status::Warning) => "Warning",
            Some(Status::Discard) => "Discard",
            Some(Status::Error) => "Error",
            Some(Status::Fatal) => "Fatal",
            Some(Status::Pending) => "Pending",
            None => "an unknown status",
        }
    }
}

/// How a communication step ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepEnd {
    /// The FMU is at t + h.
    Completed,
    /// The FMU ended the simulation (FMI 2: fmi2Discard with fmi2Terminated; FMI 3:
    /// terminateSimulation) at `time` (its last successful time).
    Terminated { time: f64 },
}

/// A variable's type. FMI 2 has Real, Integer, Boolean, String and Enumeration; FMI 3 every
/// one (Real is Float64, Integer is Int32).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    /// Real / Float64.
    Real,
    /// Integer / Int32.
    Integer,
    Boolean,
    String,
    Enumeration,
    Float32,
    Int8,
    UInt8,
    Int16,
    UInt16,
    UInt32,
    Int64,
    UInt64,
    Binary,
    /// Listed, never set or recorded (Clocks are out of scope for this master).
    Clock,
    /// Anything else: listed, not settable here.
    Other,
}

/// One model variable.
#[derive(Debug, Clone, PartialEq)]
pub struct Variable {
    pub name: String,
    pub vr: u32,
    pub ty: VarType,
    pub causality: String,
    pub variability: String,
    pub start: Option<String>,
    pub unit: Option<String>,
}

/// The parts of modelDescription.xml a co-simulation master needs.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelDescription {
    pub version: Version,
    pub model_name: String,
    /// GUID (FMI 2) or instantiationToken (FMI 3).
    pub token: String,
    /// CoSimulation modelIdentifier.
    pub model_identifier: String,
    pub can_handle_variable_step: bool,
    pub can_get_and_set_state: bool,
    pub variables: Vec<Variable>,
    /// (startTime, stopTime, stepSize) where given.
    pub default_experiment: (Option<f64>, Option<f64>, Option<f64>),
}

impl ModelDescription {
    /// A variable by name.
    pub fn variable(&self, name: &str) -> Option<&Variable> {
        self.variables.iter().find(|v| v.name == name)
    }

    /// Variables of one causality.
    pub fn with_causality<'a>(&'a self, c: &'a str) -> impl Iterator<Item = &'a Variable> + 'a {
        self.variables.iter().filter(move |v| v.causality == c)
    }
}

fn attrs(e: &quick_xml::events::BytesStart<'_>) -> HashMap<String, String> {
    e.attributes()
        .filter_map(|a| a.ok())
        .map(|a| {
            let k = a.key.as_ref().to_string();
            let v = a
                .normalized_value(quick_xml::XmlVersion::Implicit1_0)
                .map(|v| v.into_owned())
                .unwrap_or_default();
            (k, v)
        })
        .collect()
}

/// Parses modelDescription.xml (FMI 2.0 or 3.0). `path` is only used in messages.
pub fn parse_model_description(xml: &str, path: &Path) -> Result<ModelDescription, FmiError> {
    use quick_xml::events::Event;
    let bad = |msg: String| FmiError::Xml {
        path: path.to_path_buf(),
        msg,
    };
    let mut r = quick_xml::Reader::from_str(xml);
    let mut md: Option<ModelDescription> = None;
    let mut in_vars = false;
    let mut pending: Option<Variable> = None;
    let mut saw_cs = false;
    loop {
        let ev = r.read_event().map_err(|e| {
            bad(format!(
                "malformed XML at byte {}: {e}",
                r.buffer_position()
            ))
        })?;
        let (e, empty) = match &ev {
            Event::Start(e) => (e, false),
            Event::Empty(e) => (e, true),
            Event::End(e) => {
                match e.name().as_ref() {
                    "ModelVariables" => in_vars = false,
                    "ScalarVariable" => {
                        if let (Some(v), Some(m)) = (pending.take(), md.as_mut()) {
                            m.variables.push(v);
                        }
                    }
                    _ => {}
                }
                continue;
            }
            Event::Eof => break,
            _ => continue,
        };
        let name = e.name();
        let a = attrs(e);
        match name.as_ref() {
            "fmiModelDescription" => {
                let version = match a.get("fmiVersion").map(String::as_str) {
                    Some(v) if v.starts_with("2.") => Version::V2,
                    Some(v) if v.starts_with("3.") => Version::V3,
                    other => return Err(bad(format!("fmiVersion {other:?} is not 2.0 or 3.0"))),
                };
                let token = a
                    .get(if version == Version::V2 {
                        "guid"
                    } else {
                        "instantiationToken"
                    })
                    .cloned()
                    .ok_or_else(|| bad("no guid / instantiationToken".into()))?;
                md = Some(ModelDescription {
                    version,
                    model_name: a.get("modelName").cloned().unwrap_or_default(),
                    token,
                    model_identifier: String::new(),
                    can_handle_variable_step: false,
                    can_get_and_set_state: false,
                    variables: Vec::new(),
                    default_experiment: (None, None, None),
                });
            }
            "CoSimulation" => {
                let m = md
                    .as_mut()
                    .ok_or_else(|| bad("CoSimulation before fmiModelDescription".into()))?;
                saw_cs = true;
                m.model_identifier = a
                    .get("modelIdentifier")
                    .cloned()
                    .ok_or_else(|| bad("CoSimulation has no modelIdentifier".into()))?;
                m.can_handle_variable_step = a
                    .get("canHandleVariableCommunicationStepSize")
                    .is_some_and(|v| v == "true");
                m.can_get_and_set_state = a
                    .get(if m.version == Version::V2 {
                        "canGetAndSetFMUstate"
                    } else {
                        "canGetAndSetFMUState"
                    })
                    .is_some_and(|v| v == "true");
            }
            "DefaultExperiment" => {
                if let Some(m) = md.as_mut() {
                    let f = |k: &str| a.get(k).and_then(|v| v.parse().ok());
                    m.default_experiment = (f("startTime"), f("stopTime"), f("stepSize"));
                }
            }
            "ModelVariables" => in_vars = !empty,
            "ScalarVariable" if in_vars => {
                let vr = a
                    .get("valueReference")
                    .and_then(|v| v.parse().ok())
                    .ok_or_else(|| {
                        bad(format!(
                            "variable {:?} has no valid valueReference",
                            a.get("name")
                        ))
                    })?;
                let v = Variable {
                    name: a.get("name").cloned().unwrap_or_default(),
                    vr,
                    ty: VarType::Other,
                    causality: a
                        .get("causality")
                        .cloned()
                        .unwrap_or_else(|| "local".into()),
                    variability: a
                        .get("variability")
                        .cloned()
                        .unwrap_or_else(|| "continuous".into()),
                    start: None,
                    unit: None,
                };
                if empty {
                    if let Some(m) = md.as_mut() {
                        m.variables.push(v);
                    }
                } else {
                    pending = Some(v);
                }
            }
            t @ ("Real" | "Integer" | "Boolean" | "String" | "Enumeration")
                if pending.is_some() =>
            {
                if let Some(p) = pending.as_mut() {
                    p.ty = match t {
                        "Real" => VarType::Real,
                        "Integer" => VarType::Integer,
                        "Boolean" => VarType::Boolean,
                        "String" => VarType::String,
                        _ => VarType::Enumeration,
                    };
                    p.start = a.get("start").cloned();
                    p.unit = a.get("unit").cloned();
                }
            }
            t if in_vars && md.as_ref().is_some_and(|m| m.version == Version::V3) => {
                let ty = match t {
                    "Float64" => VarType::Real,
                    "Int32" => VarType::Integer,
                    "Boolean" => VarType::Boolean,
                    "Float32" => VarType::Float32,
                    "Int8" => VarType::Int8,
                    "UInt8" => VarType::UInt8,
                    "Int16" => VarType::Int16,
                    "UInt16" => VarType::UInt16,
                    "UInt32" => VarType::UInt32,
                    "Int64" => VarType::Int64,
                    "UInt64" => VarType::UInt64,
                    "String" => VarType::String,
                    "Binary" => VarType::Binary,
                    "Enumeration" => VarType::Enumeration,
                    "Clock" => VarType::Clock,
                    _ => continue,
                };
                let vr = a
                    .get("valueReference")
                    .and_then(|v| v.parse().ok())
                    .ok_or_else(|| {
                        bad(format!(
                            "variable {:?} has no valid valueReference",
                            a.get("name")
                        ))
                    })?;
                if let Some(m) = md.as_mut() {
                    m.variables.push(Variable {
                        name: a.get("name").cloned().unwrap_or_default(),
                        vr,
                        ty,
                        causality: a
                            .get("causality")
                            .cloned()
                            .unwrap_or_else(|| "local".into()),
                        variability: a
                            .get("variability")
                            .cloned()
                            .unwrap_or_else(|| "continuous".into()),
                        start: a.get("start").cloned(),
                        unit: a.get("unit").cloned(),
                    });
                }
            }
            _ => {}
        }
    }
    let m = md.ok_or_else(|| bad("no fmiModelDescription element".into()))?;
    if !saw_cs {
        return Err(bad("the FMU has no CoSimulation interface".into()));
    }
    Ok(m)
}

/// The FMI 2 functions the importer calls.
#[derive(Clone, Copy)]
struct Fmi2 {
    instantiate: unsafe extern "C" fn(
        *const c_char,
        c_int,
        *const c_char,
        *const c_char,
        *const Fmi2Callbacks,
        c_int,
        c_int,
    ) -> *mut c_void,
    free: unsafe extern "C" fn(*mut c_void),
    setup: unsafe extern "C" fn(*mut c_void, c_int, f64, f64, c_int, f64) -> c_int,
    enter_init: unsafe extern "C" fn(*mut c_void) -> c_int,
    exit_init: unsafe extern "C" fn(*mut c_void) -> c_int,
    terminate: unsafe extern "C" fn(*mut c_void) -> c_int,
    get_real: unsafe extern "C" fn(*mut c_void, *const u32, usize, *mut f64) -> c_int,
    get_integer: unsafe extern "C" fn(*mut c_void, *const u32, usize, *mut c_int) -> c_int,
    get_boolean: unsafe extern "C" fn(*mut c_void, *const u32, usize, *mut c_int) -> c_int,
    set_real: unsafe extern "C" fn(*mut c_void, *const u32, usize, *const f64) -> c_int,
    set_integer: unsafe extern "C" fn(*mut c_void, *const u32, usize, *const c_int) -> c_int,
    set_boolean: unsafe extern "C" fn(*mut c_void, *const u32, usize, *const c_int) -> c_int,
    do_step: unsafe extern "C" fn(*mut c_void, f64, f64, c_int) -> c_int,
    get_string: unsafe extern "C" fn(*mut c_void, *const u32, usize, *mut *const c_char) -> c_int,
    set_string: unsafe extern "C" fn(*mut c_void, *const u32, usize, *const *const c_char) -> c_int,
    get_real_status: unsafe extern "C" fn(*mut c_void, c_int, *mut f64) -> c_int,
    get_boolean_status: unsafe extern "C" fn(*mut c_void, c_int, *mut c_int) -> c_int,
}

/// `fmi2StatusKind` values the importer asks about.
const FMI2_LAST_SUCCESSFUL_TIME: c_int = 2;
const FMI2_TERMINATED: c_int = 3;

#[repr(C)]
struct Fmi2Callbacks {
    logger: Option<
        unsafe extern "C" fn(*mut c_void, *const c_char, c_int, *const c_char, *const c_char, ...),
    >,
    allocate: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    free: Option<unsafe extern "C" fn(*mut c_void)>,
    step_finished: Option<unsafe extern "C" fn(*mut c_void, c_int)>,
    env: *mut c_void,
}

/// The FMI 3 functions the importer calls.
#[derive(Clone, Copy)]
struct Fmi3 {
    #[allow(clippy::type_complexity)]
    instantiate: unsafe extern "C" fn(
        *const c_char,
        *const c_char,
        *const c_char,
        bool,
        bool,
        bool,
        bool,
        *const u32,
        usize,
        *mut c_void,
        Option<unsafe extern "C" fn(*mut c_void, c_int, *const c_char, *const c_char)>,
        *const c_void,
    ) -> *mut c_void,
    free: unsafe extern "C" fn(*mut c_void),
    enter_init: unsafe extern "C" fn(*mut c_void, bool, f64, f64, bool, f64) -> c_int,
    exit_init: unsafe extern "C" fn(*mut c_void) -> c_int,
    terminate: unsafe extern "C" fn(*mut c_void) -> c_int,
    get_f64: unsafe extern "C" fn(*mut c_void, *const u32, usize, *mut f64, usize) -> c_int,
    get_i32: unsafe extern "C" fn(*mut c_void, *const u32, usize, *mut i32, usize) -> c_int,
    get_bool: unsafe extern "C" fn(*mut c_void, *const u32, usize, *mut bool, usize) -> c_int,
    set_f64: unsafe extern "C" fn(*mut c_void, *const u32, usize, *const f64, usize) -> c_int,
    set_i32: unsafe extern "C" fn(*mut c_void, *const u32, usize, *const i32, usize) -> c_int,
    set_bool: unsafe extern "C" fn(*mut c_void, *const u32, usize, *const bool, usize) -> c_int,
    #[allow(clippy::type_complexity)]
    do_step: unsafe extern "C" fn(
        *mut c_void,
        f64,
        f64,
        bool,
        *mut bool,
        *mut bool,
        *mut bool,
        *mut f64,
    ) -> c_int,
    /// The other types' getters and setters: resolved if exported, and a missing one is named
    /// when a variable of its type is used.
    more: Fmi3More,
}

type Get3<T> = unsafe extern "C" fn(*mut c_void, *const u32, usize, *mut T, usize) -> c_int;
type Set3<T> = unsafe extern "C" fn(*mut c_void, *const u32, usize, *const T, usize) -> c_int;
type GetBin3 = unsafe extern "C" fn(
    *mut c_void,
    *const u32,
    usize,
    *mut usize,
    *mut *const u8,
    usize,
) -> c_int;
type SetBin3 = unsafe extern "C" fn(
    *mut c_void,
    *const u32,
    usize,
    *const usize,
    *const *const u8,
    usize,
) -> c_int;

#[derive(Clone, Copy)]
struct Fmi3More {
    get_f32: Option<Get3<f32>>,
    set_f32: Option<Set3<f32>>,
    get_i8: Option<Get3<i8>>,
    set_i8: Option<Set3<i8>>,
    get_u8: Option<Get3<u8>>,
    set_u8: Option<Set3<u8>>,
    get_i16: Option<Get3<i16>>,
    set_i16: Option<Set3<i16>>,
    get_u16: Option<Get3<u16>>,
    set_u16: Option<Set3<u16>>,
    get_u32: Option<Get3<u32>>,
    set_u32: Option<Set3<u32>>,
    get_i64: Option<Get3<i64>>,
    set_i64: Option<Set3<i64>>,
    get_u64: Option<Get3<u64>>,
    set_u64: Option<Set3<u64>>,
    get_string: Option<Get3<*const c_char>>,
    set_string: Option<Set3<*const c_char>>,
    get_binary: Option<GetBin3>,
    set_binary: Option<SetBin3>,
}

#[derive(Clone, Copy)]
enum Api {
    V2(Fmi2),
    V3(Fmi3),
}

/// Every function of the FMI 2.0 co-simulation API (the common functions and the CS ones).
pub const FMI2_FUNCTIONS: [&str; 34] = [
    "fmi2GetTypesPlatform",
    "fmi2GetVersion",
    "fmi2SetDebugLogging",
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2GetReal",
    "fmi2GetInteger",
    "fmi2GetBoolean",
    "fmi2GetString",
    "fmi2SetReal",
    "fmi2SetInteger",
    "fmi2SetBoolean",
    "fmi2SetString",
    "fmi2GetFMUstate",
    "fmi2SetFMUstate",
    "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives",
    "fmi2DoStep",
    "fmi2CancelStep",
    "fmi2GetStatus",
    "fmi2GetRealStatus",
    "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
];

/// The FMI 3.0 functions a co-simulation FMU must export for this importer.
pub const FMI3_FUNCTIONS: [&str; 24] = [
    "fmi3GetVersion",
    "fmi3SetDebugLogging",
    "fmi3InstantiateCoSimulation",
    "fmi3FreeInstance",
    "fmi3EnterInitializationMode",
    "fmi3ExitInitializationMode",
    "fmi3Terminate",
    "fmi3Reset",
    "fmi3GetFloat64",
    "fmi3GetInt32",
    "fmi3GetBoolean",
    "fmi3SetFloat64",
    "fmi3SetInt32",
    "fmi3SetBoolean",
    "fmi3GetFMUState",
    "fmi3SetFMUState",
    "fmi3FreeFMUState",
    "fmi3SerializedFMUStateSize",
    "fmi3SerializeFMUState",
    "fmi3DeserializeFMUState",
    "fmi3DoStep",
    "fmi3EnterEventMode",
    "fmi3EnterStepMode",
    "fmi3GetOutputDerivatives",
];

/// A loaded FMU: its description, its unpacked directory (removed on drop) and its library.
pub struct Fmu {
    /// The parsed model description.
    pub md: ModelDescription,
    /// Where the .fmu came from.
    pub path: PathBuf,
    api: Api,
    _lib: libloading::Library,
    dir: PathBuf,
}

impl std::fmt::Debug for Fmu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fmu")
            .field("path", &self.path)
            .field("model", &self.md.model_name)
            .finish()
    }
}

impl Drop for Fmu {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

static UNIQUE: AtomicU64 = AtomicU64::new(0);

/// Extracts a zip archive into a fresh directory under the system temp dir.
pub fn unzip(path: &Path) -> Result<PathBuf, FmiError> {
    let file_err = |msg: String| FmiError::File {
        path: path.to_path_buf(),
        msg,
    };
    let f = std::fs::File::open(path).map_err(|e| file_err(e.to_string()))?;
    let mut z =
        zip::ZipArchive::new(f).map_err(|e| file_err(format!("not a valid zip archive: {e}")))?;
    let dir = std::env::temp_dir().join(format!(
        "tworotor-fmu-{}-{}",
        std::process::id(),
        UNIQUE.fetch_add(1, Ordering::Relaxed)
    ));
    if let Err(e) = z.extract(&dir) {
        let _ = std::fs::remove_dir_all(&dir);
        return Err(file_err(format!("cannot extract: {e}")));
    }
    Ok(dir)
}

fn platform(v: Version) -> &'static str {
    match v {
        Version::V2 => "linux64",
        Version::V3 => "x86_64-linux",
    }
}

unsafe extern "C" {
    fn tworotor_fmi2_logger(
        env: *mut c_void,
        instance: *const c_char,
        status: c_int,
        category: *const c_char,
        message: *const c_char,
        ...
    );
    fn tworotor_fmi2_set_sink(
        sink: extern "C" fn(*mut c_void, *const c_char, c_int, *const c_char, *const c_char),
    );
}

fn log_to_tracing(instance: &str, status: c_int, category: &str, message: &str) {
    match status {
        0 => tracing::debug!(target: "fmu", instance, category, "{message}"),
        1 => tracing::warn!(target: "fmu", instance, category, "{message}"),
        _ => tracing::error!(target: "fmu", instance, category, "{message}"),
    }
}

extern "C" fn sink2(
    _env: *mut c_void,
    instance: *const c_char,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
) {
    // SAFETY: the shim passes NUL-terminated strings (never NULL) valid for this call.
    let (i, c, m) = unsafe {
        (
            CStr::from_ptr(instance),
            CStr::from_ptr(category),
            CStr::from_ptr(message),
        )
    };
    log_to_tracing(
        &i.to_string_lossy(),
        status,
        &c.to_string_lossy(),
        &m.to_string_lossy(),
    );
}

unsafe extern "C" fn log3(
    env: *mut c_void,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
) {
    // SAFETY: env is the instance's boxed name (see Instance::new), alive while the instance is.
    let name = unsafe { (env as *const String).as_ref() }.map_or("", |s| s.as_str());
    let text = |p: *const c_char| {
        // SAFETY: the FMU passes NUL-terminated strings or NULL.
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: non-null and NUL-terminated (the FMU's strings for this call).
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    log_to_tracing(name, status, &text(category), &text(message));
}

impl Fmu {
    /// Unzips and loads an FMU (FMI 2.0 or 3.0 co-simulation).
    pub fn load(path: &Path) -> Result<Arc<Fmu>, FmiError> {
        let dir = unzip(path)?;
        let r = Self::load_from(path, &dir);
        if r.is_err() {
            let _ = std::fs::remove_dir_all(&dir);
        }
        r
    }

    fn load_from(path: &Path, dir: &Path) -> Result<Arc<Fmu>, FmiError> {
        let md_path = dir.join("modelDescription.xml");
        let xml = std::fs::read_to_string(&md_path).map_err(|e| FmiError::File {
            path: path.to_path_buf(),
            msg: format!("no readable modelDescription.xml: {e}"),
        })?;
        let md = parse_model_description(&xml, path)?;
        let plat = platform(md.version);
        let lib_path = dir
            .join("binaries")
            .join(plat)
            .join(format!("{}.so", md.model_identifier));
        if !lib_path.is_file() {
            let have: Vec<String> = std::fs::read_dir(dir.join("binaries"))
                .map(|rd| {
                    rd.filter_map(|e| e.ok().map(|e| e.file_name().to_string_lossy().into_owned()))
                        .collect()
                })
                .unwrap_or_default();
            return Err(FmiError::Platform {
                path: path.to_path_buf(),
                want: format!("binaries/{plat}/{}.so", md.model_identifier),
                have: have.join(", "),
            });
        }
        // SAFETY: loading a shared library runs its initializers; an FMU's binary is code the
        // user chose to run, as with any FMI tool.
        let lib = unsafe { libloading::Library::new(&lib_path) }.map_err(|e| FmiError::File {
            path: path.to_path_buf(),
            msg: format!("cannot load {}: {e}", lib_path.display()),
        })?;
        let libname = format!("binaries/{plat}/{}.so", md.model_identifier);
        let missing = |func: &str| FmiError::MissingFunction {
            path: path.to_path_buf(),
            lib: libname.clone(),
            func: func.to_string(),
        };
        let names: &[&str] = match md.version {
            Version::V2 => &FMI2_FUNCTIONS,
            Version::V3 => &FMI3_FUNCTIONS,
        };
        for n in names {
            // SAFETY: only checks that the symbol exists; it is not called through this type.
            unsafe { lib.get::<*const c_void>(n.as_bytes()) }.map_err(|_| missing(n))?;
        }
        macro_rules! sym {
            ($name:literal) => {
                // SAFETY: the symbol is the standard's function of that name, whose C type is the
                // field's type (FMI 2.0 / 3.0 headers); the Library outlives every use (held
                // by this Fmu, which every Instance keeps alive).
                *unsafe { lib.get($name.as_bytes()) }.map_err(|_| missing($name))?
            };
        }
        macro_rules! opt {
            ($name:literal) => {
                // SAFETY: as for sym!: the standard's function of that name and C type.
                unsafe { lib.get($name.as_bytes()) }.ok().map(|f| *f)
            };
        }
        let api = match md.version {
            Version::V2 => Api::V2(Fmi2 {
                instantiate: sym!("fmi2Instantiate"),
                free: sym!("fmi2FreeInstance"),
                setup: sym!("fmi2SetupExperiment"),
                enter_init: sym!("fmi2EnterInitializationMode"),
                exit_init: sym!("fmi2ExitInitializationMode"),
                terminate: sym!("fmi2Terminate"),
                get_real: sym!("fmi2GetReal"),
                get_integer: sym!("fmi2GetInteger"),
                get_boolean: sym!("fmi2GetBoolean"),
                set_real: sym!("fmi2SetReal"),
                set_integer: sym!("fmi2SetInteger"),
                set_boolean: sym!("fmi2SetBoolean"),
                do_step: sym!("fmi2DoStep"),
                get_string: sym!("fmi2GetString"),
                set_string: sym!("fmi2SetString"),
                get_real_status: sym!("fmi2GetRealStatus"),
                get_boolean_status: sym!("fmi2GetBooleanStatus"),
            }),
            Version::V3 => Api::V3(Fmi3 {
                instantiate: sym!("fmi3InstantiateCoSimulation"),
                free: sym!("fmi3FreeInstance"),
                enter_init: sym!("fmi3EnterInitializationMode"),
                exit_init: sym!("fmi3ExitInitializationMode"),
                terminate: sym!("fmi3Terminate"),
                get_f64: sym!("fmi3GetFloat64"),
                get_i32: sym!("fmi3GetInt32"),
                get_bool: sym!("fmi3GetBoolean"),
                set_f64: sym!("fmi3SetFloat64"),
                set_i32: sym!("fmi3SetInt32"),
                set_bool: sym!("fmi3SetBoolean"),
                do_step: sym!("fmi3DoStep"),
                more: Fmi3More {
                    get_f32: opt!("fmi3GetFloat32"),
                    set_f32: opt!("fmi3SetFloat32"),
                    get_i8: opt!("fmi3GetInt8"),
                    set_i8: opt!("fmi3SetInt8"),
                    get_u8: opt!("fmi3GetUInt8"),
                    set_u8: opt!("fmi3SetUInt8"),
                    get_i16: opt!("fmi3GetInt16"),
                    set_i16: opt!("fmi3SetInt16"),
                    get_u16: opt!("fmi3GetUInt16"),
                    set_u16: opt!("fmi3SetUInt16"),
                    get_u32: opt!("fmi3GetUInt32"),
                    set_u32: opt!("fmi3SetUInt32"),
                    get_i64: opt!("fmi3GetInt64"),
                    set_i64: opt!("fmi3SetInt64"),
                    get_u64: opt!("fmi3GetUInt64"),
                    set_u64: opt!("fmi3SetUInt64"),
                    get_string: opt!("fmi3GetString"),
                    set_string: opt!("fmi3SetString"),
                    get_binary: opt!("fmi3GetBinary"),
                    set_binary: opt!("fmi3SetBinary"),
                },
            }),
        };
        Ok(Arc::new(Fmu {
            md,
            path: path.to_path_buf(),
            api,
            _lib: lib,
            dir: dir.to_path_buf(),
        }))
    }

    /// The unpacked directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// Where an instance is in the standard's state machine, as far as teardown needs to know.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    Instantiated,
    Initialization,
    Step,
    Terminated,
    /// A call returned Error: only FreeInstance (or Reset) is allowed now.
    Failed,
    /// A call returned Fatal: no further call is allowed, not even FreeInstance.
    Fatal,
}

/// `fmuResourceLocation` of FMI 2.0: a `file:` URI of the absolute resources directory, every
/// byte other than RFC 3986 unreserved characters and `/` percent-encoded (so that `%`, spaces
/// and non-ASCII names survive).
pub fn fmi2_resource_uri(dir: &Path) -> String {
    let abs = std::path::absolute(dir.join("resources")).unwrap_or_else(|_| dir.join("resources"));
    let mut uri = String::from("file://");
    for &b in abs.as_os_str().as_encoded_bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/".contains(&b) {
            uri.push(b as char);
        } else {
            uri.push_str(&format!("%{b:02X}"));
        }
    }
    uri
}

/// `resourcePath` of FMI 3.0: the absolute native path of the resources directory, ending in
/// a separator (FMI 3.0 section 2.3.1), so that `resourcePath + "file.txt"` names a file.
pub fn fmi3_resource_path(dir: &Path) -> String {
    let abs = std::path::absolute(dir.join("resources")).unwrap_or_else(|_| dir.join("resources"));
    let mut p = abs.to_string_lossy().into_owned();
    if !p.ends_with(std::path::MAIN_SEPARATOR) {
        p.push(std::path::MAIN_SEPARATOR);
    }
    p
}

/// An FMU instance; freed on drop (terminated first if it was stepping).
pub struct Instance {
    fmu: Arc<Fmu>,
    comp: *mut c_void,
    name: String,
    // Boxed so that its address, given to the FMU as the logger environment, stays fixed while
    // the Instance moves.
    #[allow(clippy::box_collection)]
    env: Box<String>,
    phase: Phase,
    time: f64,
}

impl std::fmt::Debug for Instance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Instance")
            .field("name", &self.name)
            .field("fmu", &self.fmu.path)
            .finish()
    }
}

// SAFETY: an FMI instance may be used from any thread as long as calls are not concurrent
// (FMI 2.0 section 2.1.4, FMI 3.0 section 2.2.3); `Instance` is not `Sync`, and `&mut self`
// serializes every call.
unsafe impl Send for Instance {}

impl Instance {
    /// Instantiates `fmu` as co-simulation with the instance name `name`.
    pub fn new(fmu: &Arc<Fmu>, name: &str) -> Result<Instance, FmiError> {
        let cname = CString::new(name)
            .map_err(|_| FmiError::Other(format!("instance name {name:?} contains NUL")))?;
        let token = CString::new(fmu.md.token.as_str())
            .map_err(|_| FmiError::Other("token contains NUL".into()))?;
        let res = match fmu.md.version {
            Version::V2 => fmi2_resource_uri(&fmu.dir),
            Version::V3 => fmi3_resource_path(&fmu.dir),
        };
        let cres = CString::new(res).map_err(|_| FmiError::Other("path contains NUL".into()))?;
        let env = Box::new(name.to_string());
        let envp = &*env as *const String as *mut c_void;
        let comp = match fmu.api {
            Api::V2(f) => {
                // SAFETY: the shim is a valid logger; set_sink only stores a function pointer.
                unsafe { tworotor_fmi2_set_sink(sink2) };
                let cb = Fmi2Callbacks {
                    logger: Some(tworotor_fmi2_logger),
                    allocate: Some(libc::calloc),
                    free: Some(libc::free),
                    step_finished: None,
                    env: envp,
                };
                // SAFETY: valid NUL-terminated strings and a callback struct that the FMU may
                // keep: FMI 2 lets it store the pointer, so it is leaked below for the
                // instance's life.
                let cb = Box::leak(Box::new(cb));
                unsafe {
                    (f.instantiate)(cname.as_ptr(), 1, token.as_ptr(), cres.as_ptr(), cb, 0, 0)
                }
            }
            Api::V3(f) => {
                // SAFETY: valid strings; env is the boxed name that lives as long as the instance.
                unsafe {
                    (f.instantiate)(
                        cname.as_ptr(),
                        token.as_ptr(),
                        cres.as_ptr(),
                        false,
                        false,
                        false,
                        false,
                        std::ptr::null(),
                        0,
                        envp,
                        Some(log3),
                        std::ptr::null(),
                    )
                }
            }
        };
        if comp.is_null() {
            let func = if fmu.md.version == Version::V2 {
                "fmi2Instantiate"
            } else {
                "fmi3InstantiateCoSimulation"
            };
            return Err(FmiError::Call {
                func: func.into(),
                instance: name.into(),
                msg: format!(
                    "returned NULL (token {} from {}; the FMU's log says why)",
                    fmu.md.token,
                    fmu.path.display()
                ),
            });
        }
        Ok(Instance {
            fmu: fmu.clone(),
            comp,
            name: name.to_string(),
            env,
            phase: Phase::Instantiated,
            time: 0.0,
        })
    }

    /// The instance name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The FMU it was made from.
    pub fn fmu(&self) -> &Arc<Fmu> {
        &self.fmu
    }

    /// Checks a returned status: OK and Warning (logged) pass, anything else is an error naming
    /// the function, the instance and the status, and moves the instance to the state from
    /// which teardown may only free it (Error, Discard outside doStep) or not touch it (Fatal).
    fn check(&mut self, func: &str, s: c_int) -> Result<(), FmiError> {
        let st = Status::from_raw(self.fmu.md.version, s);
        match st {
            Some(Status::Ok) => Ok(()),
            Some(Status::Warning) => {
                tracing::warn!(target: "fmu", instance = self.name.as_str(), "{func} returned Warning");
                Ok(())
            }
            _ => {
                match st {
                    Some(Status::Fatal) | None => self.phase = Phase::Fatal,
                    Some(Status::Error) => self.phase = Phase::Failed,
                    _ => {}
                }
                Err(FmiError::Status {
                    func: func.into(),
                    instance: self.name.clone(),
                    status: Status::name(st).into(),
                })
            }
        }
    }

    fn v2(&self) -> Option<Fmi2> {
        match self.fmu.api {
            Api::V2(f) => Some(f),
            Api::V3(_) => None,
        }
    }

    fn v3(&self) -> Option<Fmi3> {
        match self.fmu.api {
            Api::V3(f) => Some(f),
            Api::V2(_) => None,
        }
    }

    /// Setup and enter initialization mode (FMI 2: setupExperiment + enter; FMI 3: enter).
    pub fn enter_initialization(&mut self, start: f64, stop: Option<f64>) -> Result<(), FmiError> {
        if let Some(f) = self.v2() {
            // SAFETY: comp is a live instance of this library.
            let s = unsafe {
                (f.setup)(
                    self.comp,
                    0,
                    0.0,
                    start,
                    stop.is_some() as c_int,
                    stop.unwrap_or(0.0),
                )
            };
            self.check("fmi2SetupExperiment", s)?;
            // SAFETY: as above.
            let s = unsafe { (f.enter_init)(self.comp) };
            self.check("fmi2EnterInitializationMode", s)?;
        } else if let Some(f) = self.v3() {
            // SAFETY: comp is a live instance of this library.
            let s = unsafe {
                (f.enter_init)(
                    self.comp,
                    false,
                    0.0,
                    start,
                    stop.is_some(),
                    stop.unwrap_or(0.0),
                )
            };
            self.check("fmi3EnterInitializationMode", s)?;
        }
        self.time = start;
        self.phase = Phase::Initialization;
        Ok(())
    }

    /// Exit initialization mode.
    pub fn exit_initialization(&mut self) -> Result<(), FmiError> {
        // SAFETY: comp is a live instance of this library.
        let (func, s) = match self.fmu.api {
            Api::V2(f) => ("fmi2ExitInitializationMode", unsafe {
                (f.exit_init)(self.comp)
            }),
            Api::V3(f) => ("fmi3ExitInitializationMode", unsafe {
                (f.exit_init)(self.comp)
            }),
        };
        self.check(func, s)?;
        self.phase = Phase::Step;
        Ok(())
    }

    /// One communication step from `t` by `h`; an FMU that ends the simulation is an error
    /// here (see [`Instance::step`] for a master that stops normally).
    pub fn do_step(&mut self, t: f64, h: f64) -> Result<(), FmiError> {
        match self.step(t, h)? {
            StepEnd::Completed => Ok(()),
            StepEnd::Terminated { time } => Err(FmiError::Call {
                func: self.do_step_name().into(),
                instance: self.name.clone(),
                msg: format!("the FMU ended the simulation at t = {time}"),
            }),
        }
    }

    fn do_step_name(&self) -> &'static str {
        match self.fmu.md.version {
            Version::V2 => "fmi2DoStep",
            Version::V3 => "fmi3DoStep",
        }
    }

    /// One communication step from `t` by `h`: completed, or the FMU ended the simulation
    /// (FMI 2: fmi2Discard and fmi2GetBooleanStatus(fmi2Terminated) true; FMI 3:
    /// terminateSimulation), at its last successful time.
    pub fn step(&mut self, t: f64, h: f64) -> Result<StepEnd, FmiError> {
        let end = match self.fmu.api {
            Api::V2(f) => {
                // SAFETY: comp is a live instance of this library.
                let s = unsafe { (f.do_step)(self.comp, t, h, 1) };
                if Status::from_raw(Version::V2, s) == Some(Status::Discard) {
                    let mut term: c_int = 0;
                    // SAFETY: comp is live; term is a valid out-pointer.
                    let sb =
                        unsafe { (f.get_boolean_status)(self.comp, FMI2_TERMINATED, &mut term) };
                    if Status::from_raw(Version::V2, sb) != Some(Status::Ok) || term == 0 {
                        self.phase = Phase::Failed;
                        return Err(FmiError::Call {
                            func: "fmi2DoStep".into(),
                            instance: self.name.clone(),
                            msg: format!(
                                "returned Discard at t = {t} and fmi2GetBooleanStatus(fmi2Terminated) does not say the simulation ended"
                            ),
                        });
                    }
                    let mut last = t;
                    // SAFETY: as above.
                    let sr = unsafe {
                        (f.get_real_status)(self.comp, FMI2_LAST_SUCCESSFUL_TIME, &mut last)
                    };
                    if Status::from_raw(Version::V2, sr) != Some(Status::Ok) || !last.is_finite() {
                        last = t;
                    }
                    StepEnd::Terminated { time: last }
                } else {
                    self.check("fmi2DoStep", s)?;
                    StepEnd::Completed
                }
            }
            Api::V3(f) => {
                let (mut ev, mut term, mut early, mut last) = (false, false, false, t + h);
                // SAFETY: comp is live; the four out-pointers are valid locals.
                let s = unsafe {
                    (f.do_step)(
                        self.comp, t, h, true, &mut ev, &mut term, &mut early, &mut last,
                    )
                };
                self.check("fmi3DoStep", s)?;
                if term {
                    let time = if early && last.is_finite() {
                        last
                    } else {
                        t + h
                    };
                    StepEnd::Terminated { time }
                } else if early {
                    return Err(FmiError::Call {
                        func: "fmi3DoStep".into(),
                        instance: self.name.clone(),
                        msg: format!(
                            "returned early at t = {last} without ending the simulation, though early return was not allowed"
                        ),
                    });
                } else {
                    StepEnd::Completed
                }
            }
        };
        self.time = match end {
            StepEnd::Completed => t + h,
            StepEnd::Terminated { time } => time,
        };
        Ok(end)
    }

    /// The variable called `name` of type `ty`.
    pub fn var(&self, name: &str, ty: VarType) -> Result<u32, FmiError> {
        let v = self.fmu.md.variable(name).ok_or_else(|| {
            let near: Vec<&str> = self
                .fmu
                .md
                .variables
                .iter()
                .map(|v| v.name.as_str())
                .take(30)
                .collect();
            FmiError::UnknownVariable {
                instance: self.name.clone(),
                name: name.into(),
                hint: format!(" (it has: {})", near.join(", ")),
            }
        })?;
        if v.ty != ty {
            let ver = self.fmu.md.version;
            return Err(FmiError::Other(format!(
                "variable '{name}' of instance '{}' is {}, not {}",
                self.name,
                v.ty.fmi_name(ver),
                ty.fmi_name(ver)
            )));
        }
        Ok(v.vr)
    }

    /// Reads Real/Float64 values by reference.
    pub fn get_reals(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<(), FmiError> {
        let n = vrs.len().min(out.len());
        // SAFETY: comp is live; the arrays hold n elements.
        let (func, s) = match self.fmu.api {
            Api::V2(f) => ("fmi2GetReal", unsafe {
                (f.get_real)(self.comp, vrs.as_ptr(), n, out.as_mut_ptr())
            }),
            Api::V3(f) => ("fmi3GetFloat64", unsafe {
                (f.get_f64)(self.comp, vrs.as_ptr(), n, out.as_mut_ptr(), n)
            }),
        };
        self.check(func, s)
    }

    /// Writes Real/Float64 values by reference.
    pub fn set_reals(&mut self, vrs: &[u32], vals: &[f64]) -> Result<(), FmiError> {
        let n = vrs.len().min(vals.len());
        // SAFETY: comp is live; the arrays hold n elements.
        let (func, s) = match self.fmu.api {
            Api::V2(f) => ("fmi2SetReal", unsafe {
                (f.set_real)(self.comp, vrs.as_ptr(), n, vals.as_ptr())
            }),
            Api::V3(f) => ("fmi3SetFloat64", unsafe {
                (f.set_f64)(self.comp, vrs.as_ptr(), n, vals.as_ptr(), n)
            }),
        };
        self.check(func, s)
    }

    /// A Real by name.
    pub fn get_real(&mut self, name: &str) -> Result<f64, FmiError> {
        let vr = self.var(name, VarType::Real)?;
        let mut v = [0.0];
        self.get_reals(&[vr], &mut v)?;
        Ok(v[0])
    }

    /// Sets a Real by name.
    pub fn set_real(&mut self, name: &str, v: f64) -> Result<(), FmiError> {
        let vr = self.var(name, VarType::Real)?;
        self.set_reals(&[vr], &[v])
    }

    /// An Integer/Int32 by name.
    pub fn get_integer(&mut self, name: &str) -> Result<i32, FmiError> {
        let vr = self.var(name, VarType::Integer)?;
        let mut v = [0i32];
        // SAFETY: comp is live; one-element arrays.
        let (func, s) = match self.fmu.api {
            Api::V2(f) => ("fmi2GetInteger", unsafe {
                (f.get_integer)(self.comp, &vr, 1, v.as_mut_ptr())
            }),
            Api::V3(f) => ("fmi3GetInt32", unsafe {
                (f.get_i32)(self.comp, &vr, 1, v.as_mut_ptr(), 1)
            }),
        };
        self.check(func, s)?;
        Ok(v[0])
    }

    /// Sets an Integer/Int32 by name.
    pub fn set_integer(&mut self, name: &str, v: i32) -> Result<(), FmiError> {
        let vr = self.var(name, VarType::Integer)?;
        // SAFETY: comp is live; one-element arrays.
        let (func, s) = match self.fmu.api {
            Api::V2(f) => ("fmi2SetInteger", unsafe {
                (f.set_integer)(self.comp, &vr, 1, &v)
            }),
            Api::V3(f) => ("fmi3SetInt32", unsafe {
                (f.set_i32)(self.comp, &vr, 1, &v, 1)
            }),
        };
        self.check(func, s)
    }

    /// A Boolean by name.
    pub fn get_boolean(&mut self, name: &str) -> Result<bool, FmiError> {
        let vr = self.var(name, VarType::Boolean)?;
        match self.fmu.api {
            Api::V2(f) => {
                let mut v: c_int = 0;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.get_boolean)(self.comp, &vr, 1, &mut v) };
                self.check("fmi2GetBoolean", s)?;
                Ok(v != 0)
            }
            Api::V3(f) => {
                let mut v = false;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.get_bool)(self.comp, &vr, 1, &mut v, 1) };
                self.check("fmi3GetBoolean", s)?;
                Ok(v)
            }
        }
    }

    /// Sets a Boolean by name.
    pub fn set_boolean(&mut self, name: &str, v: bool) -> Result<(), FmiError> {
        let vr = self.var(name, VarType::Boolean)?;
        // SAFETY: comp is live; one-element arrays.
        let (func, s) = match self.fmu.api {
            Api::V2(f) => ("fmi2SetBoolean", unsafe {
                (f.set_boolean)(self.comp, &vr, 1, &(v as c_int))
            }),
            Api::V3(f) => ("fmi3SetBoolean", unsafe {
                (f.set_bool)(self.comp, &vr, 1, &v, 1)
            }),
        };
        self.check(func, s)
    }

    /// Sets a parameter or input from text, parsed by the variable's type (a number,
    /// true/false/1/0, the String itself, hex bytes for Binary).
    pub fn set_from_str(&mut self, name: &str, text: &str) -> Result<(), FmiError> {
        let (vr, ty) = self
            .fmu
            .md
            .variable(name)
            .map(|v| (v.vr, v.ty))
            .ok_or_else(|| FmiError::UnknownVariable {
                instance: self.name.clone(),
                name: name.into(),
                hint: String::new(),
            })?;
        let v = Value::parse(ty, text).map_err(|msg| {
            FmiError::Other(format!(
                "{}.{name} = '{text}': not a valid {}: {msg}",
                self.name,
                ty.fmi_name(self.fmu.md.version)
            ))
        })?;
        self.set_value(vr, ty, &v)
    }

    fn missing3(&self, func: &str) -> FmiError {
        FmiError::MissingFunction {
            path: self.fmu.path.clone(),
            lib: self.fmu.md.model_identifier.clone(),
            func: func.into(),
        }
    }

    /// Reads one variable of any type but Clock.
    pub fn get_value(&mut self, vr: u32, ty: VarType) -> Result<Value, FmiError> {
        macro_rules! get3 {
            ($f:expr, $name:literal, $zero:expr, $wrap:expr) => {{
                let f = $f.ok_or_else(|| self.missing3($name))?;
                let mut v = $zero;
                // SAFETY: comp is live; one value reference and one value.
                let s = unsafe { f(self.comp, &vr, 1, &mut v, 1) };
                self.check($name, s)?;
                #[allow(clippy::redundant_closure_call)]
                Ok($wrap(v))
            }};
        }
        let text = |p: *const c_char| {
            if p.is_null() {
                String::new()
            } else {
                // SAFETY: non-null: the FMU's NUL-terminated string, valid until its next call.
                unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
            }
        };
        match (self.fmu.api, ty) {
            (_, VarType::Real) => {
                let mut v = [0.0];
                self.get_reals(&[vr], &mut v)?;
                Ok(Value::F64(v[0]))
            }
            (Api::V2(f), VarType::Integer | VarType::Enumeration) => {
                let mut v: c_int = 0;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.get_integer)(self.comp, &vr, 1, &mut v) };
                self.check("fmi2GetInteger", s)?;
                Ok(Value::I64(v.into()))
            }
            (Api::V2(f), VarType::Boolean) => {
                let mut v: c_int = 0;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.get_boolean)(self.comp, &vr, 1, &mut v) };
                self.check("fmi2GetBoolean", s)?;
                Ok(Value::Bool(v != 0))
            }
            (Api::V2(f), VarType::String) => {
                let mut p: *const c_char = std::ptr::null();
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.get_string)(self.comp, &vr, 1, &mut p) };
                self.check("fmi2GetString", s)?;
                Ok(Value::Str(text(p)))
            }
            (Api::V3(f), VarType::Integer) => {
                let mut v = 0i32;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.get_i32)(self.comp, &vr, 1, &mut v, 1) };
                self.check("fmi3GetInt32", s)?;
                Ok(Value::I64(v.into()))
            }
            (Api::V3(f), VarType::Boolean) => {
                let mut v = false;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.get_bool)(self.comp, &vr, 1, &mut v, 1) };
                self.check("fmi3GetBoolean", s)?;
                Ok(Value::Bool(v))
            }
            (Api::V3(f), VarType::Float32) => {
                get3!(f.more.get_f32, "fmi3GetFloat32", 0f32, |v: f32| Value::F64(
                    v.into()
                ))
            }
            (Api::V3(f), VarType::Int8) => {
                get3!(f.more.get_i8, "fmi3GetInt8", 0i8, |v: i8| Value::I64(
                    v.into()
                ))
            }
            (Api::V3(f), VarType::UInt8) => {
                get3!(f.more.get_u8, "fmi3GetUInt8", 0u8, |v: u8| Value::I64(
                    v.into()
                ))
            }
            (Api::V3(f), VarType::Int16) => {
                get3!(f.more.get_i16, "fmi3GetInt16", 0i16, |v: i16| Value::I64(
                    v.into()
                ))
            }
            (Api::V3(f), VarType::UInt16) => {
                get3!(f.more.get_u16, "fmi3GetUInt16", 0u16, |v: u16| Value::I64(
                    v.into()
                ))
            }
            (Api::V3(f), VarType::UInt32) => {
                get3!(f.more.get_u32, "fmi3GetUInt32", 0u32, |v: u32| Value::I64(
                    v.into()
                ))
            }
            (Api::V3(f), VarType::Int64 | VarType::Enumeration) => {
                get3!(f.more.get_i64, "fmi3GetInt64", 0i64, Value::I64)
            }
            (Api::V3(f), VarType::UInt64) => {
                get3!(f.more.get_u64, "fmi3GetUInt64", 0u64, Value::U64)
            }
            (Api::V3(f), VarType::String) => get3!(
                f.more.get_string,
                "fmi3GetString",
                std::ptr::null::<c_char>(),
                |p: *const c_char| Value::Str(text(p))
            ),
            (Api::V3(f), VarType::Binary) => {
                let g = f
                    .more
                    .get_binary
                    .ok_or_else(|| self.missing3("fmi3GetBinary"))?;
                let (mut n, mut p) = (0usize, std::ptr::null::<u8>());
                // SAFETY: comp is live; one value reference, one size and one pointer.
                let s = unsafe { g(self.comp, &vr, 1, &mut n, &mut p, 1) };
                self.check("fmi3GetBinary", s)?;
                Ok(Value::Bin(if p.is_null() || n == 0 {
                    Vec::new()
                } else {
                    // SAFETY: the FMU hands out n bytes at p, valid until its next call.
                    unsafe { std::slice::from_raw_parts(p, n) }.to_vec()
                }))
            }
            _ => Err(self.unsupported(vr, ty)),
        }
    }

    fn unsupported(&self, vr: u32, ty: VarType) -> FmiError {
        let name = self
            .fmu
            .md
            .variables
            .iter()
            .find(|v| v.vr == vr && v.ty == ty)
            .map_or_else(|| format!("valueReference {vr}"), |v| v.name.clone());
        FmiError::Other(format!(
            "{}.{name}: {} variables are out of scope for this master",
            self.name,
            ty.fmi_name(self.fmu.md.version)
        ))
    }

    /// Writes one variable of any type but Clock; the value is converted to the variable's type
    /// (an error names the variable when it does not fit).
    pub fn set_value(&mut self, vr: u32, ty: VarType, v: &Value) -> Result<(), FmiError> {
        let v = v.to_type(ty).map_err(|msg| {
            let name = self
                .fmu
                .md
                .variables
                .iter()
                .find(|x| x.vr == vr && x.ty == ty)
                .map_or_else(|| format!("valueReference {vr}"), |x| x.name.clone());
            FmiError::Other(format!(
                "{}.{name} ({}): {msg}",
                self.name,
                ty.fmi_name(self.fmu.md.version)
            ))
        })?;
        macro_rules! set3 {
            ($f:expr, $name:literal, $t:ty) => {{
                let f = $f.ok_or_else(|| self.missing3($name))?;
                let x: $t = match &v {
                    Value::I64(i) => *i as $t,
                    Value::U64(u) => *u as $t,
                    Value::F64(x) => *x as $t,
                    _ => return Err(self.unsupported(vr, ty)),
                };
                // SAFETY: comp is live; one value reference and one value.
                let s = unsafe { f(self.comp, &vr, 1, &x, 1) };
                self.check($name, s)
            }};
        }
        let cstr = |s: &str| {
            CString::new(s)
                .map_err(|_| FmiError::Other(format!("{}: a String value contains NUL", self.name)))
        };
        match (self.fmu.api, &v) {
            (_, Value::F64(x)) if ty == VarType::Real => self.set_reals(&[vr], &[*x]),
            (Api::V2(f), Value::I64(i)) => {
                let x = *i as c_int;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.set_integer)(self.comp, &vr, 1, &x) };
                self.check("fmi2SetInteger", s)
            }
            (Api::V2(f), Value::Bool(b)) => {
                let x = *b as c_int;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.set_boolean)(self.comp, &vr, 1, &x) };
                self.check("fmi2SetBoolean", s)
            }
            (Api::V2(f), Value::Str(t)) => {
                let c = cstr(t)?;
                let p = c.as_ptr();
                // SAFETY: comp is live; one NUL-terminated string alive for the call.
                let s = unsafe { (f.set_string)(self.comp, &vr, 1, &p) };
                self.check("fmi2SetString", s)
            }
            (Api::V3(f), Value::I64(i)) if ty == VarType::Integer => {
                let x = *i as i32;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.set_i32)(self.comp, &vr, 1, &x, 1) };
                self.check("fmi3SetInt32", s)
            }
            (Api::V3(f), Value::Bool(b)) => {
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.set_bool)(self.comp, &vr, 1, b, 1) };
                self.check("fmi3SetBoolean", s)
            }
            (Api::V3(f), Value::Str(t)) => {
                let c = cstr(t)?;
                let p = c.as_ptr();
                let g = f
                    .more
                    .set_string
                    .ok_or_else(|| self.missing3("fmi3SetString"))?;
                // SAFETY: comp is live; one NUL-terminated string alive for the call.
                let s = unsafe { g(self.comp, &vr, 1, &p, 1) };
                self.check("fmi3SetString", s)
            }
            (Api::V3(f), Value::Bin(b)) => {
                let g = f
                    .more
                    .set_binary
                    .ok_or_else(|| self.missing3("fmi3SetBinary"))?;
                let (n, p) = (b.len(), b.as_ptr());
                // SAFETY: comp is live; one size and one pointer to n bytes alive for the call.
                let s = unsafe { g(self.comp, &vr, 1, &n, &p, 1) };
                self.check("fmi3SetBinary", s)
            }
            (Api::V3(f), _) => match ty {
                VarType::Float32 => set3!(f.more.set_f32, "fmi3SetFloat32", f32),
                VarType::Int8 => set3!(f.more.set_i8, "fmi3SetInt8", i8),
                VarType::UInt8 => set3!(f.more.set_u8, "fmi3SetUInt8", u8),
                VarType::Int16 => set3!(f.more.set_i16, "fmi3SetInt16", i16),
                VarType::UInt16 => set3!(f.more.set_u16, "fmi3SetUInt16", u16),
                VarType::UInt32 => set3!(f.more.set_u32, "fmi3SetUInt32", u32),
                VarType::Int64 | VarType::Enumeration => {
                    set3!(f.more.set_i64, "fmi3SetInt64", i64)
                }
                VarType::UInt64 => set3!(f.more.set_u64, "fmi3SetUInt64", u64),
                _ => Err(self.unsupported(vr, ty)),
            },
            _ => Err(self.unsupported(vr, ty)),
        }
    }
}

impl Drop for Instance {
    /// Tears down as the state allows: fmi2Terminate / fmi3Terminate only from step mode (FMI 2
    /// allows it only there; our own FMI 3 FMU, like the standard's state machine, refuses it
    /// in initialization), FreeInstance unless a call returned Fatal.
    fn drop(&mut self) {
        // SAFETY: comp is live and is freed at most once, here; the library is still loaded
        // because self.fmu keeps it.
        unsafe {
            match (self.fmu.api, self.phase) {
                (_, Phase::Fatal) => {}
                (Api::V2(f), p) => {
                    if p == Phase::Step {
                        (f.terminate)(self.comp);
                    }
                    (f.free)(self.comp);
                }
                (Api::V3(f), p) => {
                    if p == Phase::Step {
                        (f.terminate)(self.comp);
                    }
                    (f.free)(self.comp);
                }
            }
        }
        self.phase = Phase::Terminated;
        let _ = &self.env;
    }
}
