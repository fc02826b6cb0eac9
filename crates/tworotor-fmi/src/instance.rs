//! An FMU instance: every FMI call the master makes, each status checked, and the standard's
//! state machine as far as teardown needs it (terminate and free as each state allows).

use super::bindings::{Bindings, Fmi2, Fmi3};
use super::library::Fmu;
use super::logging::{log3, sink2, tworotor_fmi2_logger, tworotor_fmi2_set_sink};
use super::{FmiError, Status, Value, VarType, Version};
use fmi_sys::fmi2::{
    fmi2Boolean, fmi2CallbackFunctions, fmi2CoSimulation, fmi2Discard, fmi2False,
    fmi2LastSuccessfulTime, fmi2OK, fmi2Terminated, fmi2True,
};
use fmi_sys::fmi3::fmi3OK;
use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::path::Path;
use std::sync::Arc;

/// How a communication step ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepEnd {
    /// The FMU is at t + h.
    Completed,
    /// The FMU ended the simulation (FMI 2: fmi2Discard with fmi2Terminated; FMI 3:
    /// terminateSimulation) at `time` (its last successful time).
    Terminated { time: f64 },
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
    file_uri(abs.as_os_str().as_encoded_bytes(), cfg!(windows))
}

/// The `file:` URI of an absolute path's bytes. A Windows path is written as RFC 8089 does:
/// separators as `/`, a drive after a `/` (`C:\a b` is `file:///C:/a%20b`), a UNC path's host as
/// the authority (`\\host\share` is `file://host/share`).
fn file_uri(path: &[u8], windows: bool) -> String {
    let mut uri = String::from("file://");
    let mut path = path.to_vec();
    if windows {
        for b in path.iter_mut().filter(|b| **b == b'\\') {
            *b = b'/';
        }
        match path.strip_prefix(b"//") {
            Some(unc) => path = unc.to_vec(),
            None => uri.push('/'),
        }
    }
    for (i, &b) in path.iter().enumerate() {
        let drive_colon = windows && i == 1 && b == b':';
        if b.is_ascii_alphanumeric() || b"-._~/".contains(&b) || drive_colon {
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
    /// FMI 2's callback struct, which the FMU may keep a pointer to: it lives as long as the
    /// instance and drops after fmi2FreeInstance (leaked only when the instance cannot be
    /// freed).
    callbacks: Option<Box<fmi2CallbackFunctions>>,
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
        // loggingOn when the FMU's debug messages would be shown (RUST_LOG=debug): the FMU then
        // sends them; otherwise it sends warnings and errors only.
        let logging_on = tracing::enabled!(target: "fmu", tracing::Level::DEBUG);
        let mut callbacks = None;
        let comp = match fmu.api {
            Bindings::V2(f) => {
                // SAFETY: the shim is a valid logger; set_sink only stores a function pointer.
                unsafe { tworotor_fmi2_set_sink(sink2) };
                let cb = fmi2CallbackFunctions {
                    logger: Some(tworotor_fmi2_logger),
                    allocateMemory: Some(libc::calloc),
                    freeMemory: Some(libc::free),
                    stepFinished: None,
                    componentEnvironment: envp,
                };
                // FMI 2 lets the FMU store the pointer: boxed, kept in the Instance.
                let cb: &fmi2CallbackFunctions = callbacks.insert(Box::new(cb));
                // SAFETY: valid NUL-terminated strings and a callback struct that outlives the
                // FMU's instance (it drops after fmi2FreeInstance, see Drop).
                unsafe {
                    (f.instantiate)(
                        cname.as_ptr(),
                        fmi2CoSimulation,
                        token.as_ptr(),
                        cres.as_ptr(),
                        cb,
                        fmi2False,
                        if logging_on { fmi2True } else { fmi2False },
                    )
                }
            }
            Bindings::V3(f) => {
                // SAFETY: valid strings; env is the boxed name that lives as long as the instance.
                unsafe {
                    (f.instantiate)(
                        cname.as_ptr(),
                        token.as_ptr(),
                        cres.as_ptr(),
                        false,
                        logging_on,
                        false,
                        false,
                        std::ptr::null(),
                        0,
                        envp,
                        Some(log3),
                        None,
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
            callbacks,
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
    ///
    /// OK is the case of every call of every step, so it is decided inline with one compare
    /// (both standards give OK the value 0); the rest is out of line.
    #[inline]
    fn check(&mut self, func: &str, s: c_int) -> Result<(), FmiError> {
        const _: () = assert!(fmi2OK == fmi3OK);
        if s == fmi2OK {
            Ok(())
        } else {
            self.check_not_ok(func, s)
        }
    }

    #[cold]
    #[inline(never)]
    fn check_not_ok(&mut self, func: &str, s: c_int) -> Result<(), FmiError> {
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
            Bindings::V2(f) => Some(f),
            Bindings::V3(_) => None,
        }
    }

    fn v3(&self) -> Option<Fmi3> {
        match self.fmu.api {
            Bindings::V3(f) => Some(f),
            Bindings::V2(_) => None,
        }
    }

    /// Setup and enter initialization mode (FMI 2: setupExperiment + enter; FMI 3: enter).
    pub fn enter_initialization(&mut self, start: f64, stop: Option<f64>) -> Result<(), FmiError> {
        if let Some(f) = self.v2() {
            // SAFETY: comp is a live instance of this library.
            let s = unsafe {
                (f.setup)(
                    self.comp,
                    fmi2False,
                    0.0,
                    start,
                    if stop.is_some() { fmi2True } else { fmi2False },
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
            Bindings::V2(f) => ("fmi2ExitInitializationMode", unsafe {
                (f.exit_init)(self.comp)
            }),
            Bindings::V3(f) => ("fmi3ExitInitializationMode", unsafe {
                (f.exit_init)(self.comp)
            }),
        };
        self.check(func, s)?;
        self.phase = Phase::Step;
        Ok(())
    }

    /// Back to the state after instantiation (fmi2Reset / fmi3Reset): every variable at its
    /// start value, ready for new parameters and a new initialization. A sweep reuses its
    /// instances this way between points instead of freeing and instantiating new ones. After a
    /// Fatal status nothing may be called, so that is an error here.
    pub fn reset(&mut self) -> Result<(), FmiError> {
        let func = match self.fmu.md.version {
            Version::V2 => "fmi2Reset",
            Version::V3 => "fmi3Reset",
        };
        if self.phase == Phase::Fatal {
            return Err(FmiError::Call {
                func: func.into(),
                instance: self.name.clone(),
                msg: "an earlier call returned Fatal: the instance may not be called again".into(),
            });
        }
        // SAFETY: comp is a live instance of this library, not in the Fatal state.
        let s = match self.fmu.api {
            Bindings::V2(f) => unsafe { (f.reset)(self.comp) },
            Bindings::V3(f) => unsafe { (f.reset)(self.comp) },
        };
        self.check(func, s)?;
        self.phase = Phase::Instantiated;
        self.time = 0.0;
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
            Bindings::V2(f) => {
                // SAFETY: comp is a live instance of this library.
                let s = unsafe { (f.do_step)(self.comp, t, h, fmi2True) };
                if s == fmi2Discard {
                    let mut term: fmi2Boolean = fmi2False;
                    // SAFETY: comp is live; term is a valid out-pointer.
                    let sb =
                        unsafe { (f.get_boolean_status)(self.comp, fmi2Terminated, &mut term) };
                    if sb != fmi2OK || term == fmi2False {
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
                        (f.get_real_status)(self.comp, fmi2LastSuccessfulTime, &mut last)
                    };
                    if sr != fmi2OK || !last.is_finite() {
                        last = t;
                    }
                    StepEnd::Terminated { time: last }
                } else {
                    self.check("fmi2DoStep", s)?;
                    StepEnd::Completed
                }
            }
            Bindings::V3(f) => {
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
            Bindings::V2(f) => ("fmi2GetReal", unsafe {
                (f.get_real)(self.comp, vrs.as_ptr(), n, out.as_mut_ptr())
            }),
            Bindings::V3(f) => ("fmi3GetFloat64", unsafe {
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
            Bindings::V2(f) => ("fmi2SetReal", unsafe {
                (f.set_real)(self.comp, vrs.as_ptr(), n, vals.as_ptr())
            }),
            Bindings::V3(f) => ("fmi3SetFloat64", unsafe {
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
            Bindings::V2(f) => ("fmi2GetInteger", unsafe {
                (f.get_integer)(self.comp, &vr, 1, v.as_mut_ptr())
            }),
            Bindings::V3(f) => ("fmi3GetInt32", unsafe {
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
            Bindings::V2(f) => ("fmi2SetInteger", unsafe {
                (f.set_integer)(self.comp, &vr, 1, &v)
            }),
            Bindings::V3(f) => ("fmi3SetInt32", unsafe {
                (f.set_i32)(self.comp, &vr, 1, &v, 1)
            }),
        };
        self.check(func, s)
    }

    /// A Boolean by name.
    pub fn get_boolean(&mut self, name: &str) -> Result<bool, FmiError> {
        let vr = self.var(name, VarType::Boolean)?;
        match self.fmu.api {
            Bindings::V2(f) => {
                let mut v: fmi2Boolean = fmi2False;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.get_boolean)(self.comp, &vr, 1, &mut v) };
                self.check("fmi2GetBoolean", s)?;
                Ok(v != fmi2False)
            }
            Bindings::V3(f) => {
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
            Bindings::V2(f) => ("fmi2SetBoolean", unsafe {
                (f.set_boolean)(self.comp, &vr, 1, &if v { fmi2True } else { fmi2False })
            }),
            Bindings::V3(f) => ("fmi3SetBoolean", unsafe {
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
        match (self.fmu.api, ty) {
            (_, VarType::Real) => {
                let mut v = [0.0];
                self.get_reals(&[vr], &mut v)?;
                Ok(Value::F64(v[0]))
            }
            (Bindings::V2(f), _) => self.get_value2(f, vr, ty),
            (Bindings::V3(f), _) => self.get_value3(f, vr, ty),
        }
    }

    /// `get_value` of an FMI 2 instance's non-Real variable.
    fn get_value2(&mut self, f: Fmi2, vr: u32, ty: VarType) -> Result<Value, FmiError> {
        match ty {
            VarType::Integer | VarType::Enumeration => {
                let mut v: c_int = 0;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.get_integer)(self.comp, &vr, 1, &mut v) };
                self.check("fmi2GetInteger", s)?;
                Ok(Value::I64(v.into()))
            }
            VarType::Boolean => {
                let mut v: fmi2Boolean = fmi2False;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.get_boolean)(self.comp, &vr, 1, &mut v) };
                self.check("fmi2GetBoolean", s)?;
                Ok(Value::Bool(v != fmi2False))
            }
            VarType::String => {
                let mut p: *const c_char = std::ptr::null();
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.get_string)(self.comp, &vr, 1, &mut p) };
                self.check("fmi2GetString", s)?;
                Ok(Value::Str(c_text(p)))
            }
            _ => Err(self.unsupported(vr, ty)),
        }
    }

    /// `get_value` of an FMI 3 instance's non-Real variable.
    fn get_value3(&mut self, f: Fmi3, vr: u32, ty: VarType) -> Result<Value, FmiError> {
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
        match ty {
            VarType::Integer => {
                let mut v = 0i32;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.get_i32)(self.comp, &vr, 1, &mut v, 1) };
                self.check("fmi3GetInt32", s)?;
                Ok(Value::I64(v.into()))
            }
            VarType::Boolean => {
                let mut v = false;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.get_bool)(self.comp, &vr, 1, &mut v, 1) };
                self.check("fmi3GetBoolean", s)?;
                Ok(Value::Bool(v))
            }
            VarType::Float32 => {
                get3!(f.more.get_f32, "fmi3GetFloat32", 0f32, |v: f32| Value::F64(
                    v.into()
                ))
            }
            VarType::Int8 => {
                get3!(f.more.get_i8, "fmi3GetInt8", 0i8, |v: i8| Value::I64(
                    v.into()
                ))
            }
            VarType::UInt8 => {
                get3!(f.more.get_u8, "fmi3GetUInt8", 0u8, |v: u8| Value::I64(
                    v.into()
                ))
            }
            VarType::Int16 => {
                get3!(f.more.get_i16, "fmi3GetInt16", 0i16, |v: i16| Value::I64(
                    v.into()
                ))
            }
            VarType::UInt16 => {
                get3!(f.more.get_u16, "fmi3GetUInt16", 0u16, |v: u16| Value::I64(
                    v.into()
                ))
            }
            VarType::UInt32 => {
                get3!(f.more.get_u32, "fmi3GetUInt32", 0u32, |v: u32| Value::I64(
                    v.into()
                ))
            }
            VarType::Int64 | VarType::Enumeration => {
                get3!(f.more.get_i64, "fmi3GetInt64", 0i64, Value::I64)
            }
            VarType::UInt64 => {
                get3!(f.more.get_u64, "fmi3GetUInt64", 0u64, Value::U64)
            }
            VarType::String => get3!(
                f.more.get_string,
                "fmi3GetString",
                std::ptr::null::<c_char>(),
                |p: *const c_char| Value::Str(c_text(p))
            ),
            VarType::Binary => {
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
        let version = self.fmu.md.version;
        let v = v
            .to_type(ty)
            .and_then(|v| v.fits(ty, version).map(|()| v))
            .map_err(|msg| {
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
                    ty.fmi_name(version)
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
            (Bindings::V2(f), Value::I64(i)) => {
                let x = *i as c_int;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.set_integer)(self.comp, &vr, 1, &x) };
                self.check("fmi2SetInteger", s)
            }
            (Bindings::V2(f), Value::Bool(b)) => {
                let x = if *b { fmi2True } else { fmi2False };
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.set_boolean)(self.comp, &vr, 1, &x) };
                self.check("fmi2SetBoolean", s)
            }
            (Bindings::V2(f), Value::Str(t)) => {
                let c = cstr(t)?;
                let p = c.as_ptr();
                // SAFETY: comp is live; one NUL-terminated string alive for the call.
                let s = unsafe { (f.set_string)(self.comp, &vr, 1, &p) };
                self.check("fmi2SetString", s)
            }
            (Bindings::V3(f), Value::I64(i)) if ty == VarType::Integer => {
                let x = *i as i32;
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.set_i32)(self.comp, &vr, 1, &x, 1) };
                self.check("fmi3SetInt32", s)
            }
            (Bindings::V3(f), Value::Bool(b)) => {
                // SAFETY: comp is live; one-element arrays.
                let s = unsafe { (f.set_bool)(self.comp, &vr, 1, b, 1) };
                self.check("fmi3SetBoolean", s)
            }
            (Bindings::V3(f), Value::Str(t)) => {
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
            (Bindings::V3(f), Value::Bin(b)) => {
                let g = f
                    .more
                    .set_binary
                    .ok_or_else(|| self.missing3("fmi3SetBinary"))?;
                let (n, p) = (b.len(), b.as_ptr());
                // SAFETY: comp is live; one size and one pointer to n bytes alive for the call.
                let s = unsafe { g(self.comp, &vr, 1, &n, &p, 1) };
                self.check("fmi3SetBinary", s)
            }
            (Bindings::V3(f), _) => match ty {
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
                // Not freed: the FMU may still hold the callbacks' address.
                (_, Phase::Fatal) => std::mem::forget(self.callbacks.take()),
                (Bindings::V2(f), p) => {
                    if p == Phase::Step {
                        (f.terminate)(self.comp);
                    }
                    (f.free)(self.comp);
                }
                (Bindings::V3(f), p) => {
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

/// A string the FMU handed out (empty for NULL).
fn c_text(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        // SAFETY: non-null: the FMU's NUL-terminated string, valid until its next call.
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    }
}

#[cfg(test)]
mod tests {
    use super::file_uri;

    #[test]
    fn resource_uris_follow_rfc_8089_on_each_platform() {
        assert_eq!(
            file_uri(b"/tmp/a b/100%/resources", false),
            "file:///tmp/a%20b/100%25/resources"
        );
        assert_eq!(
            file_uri(br"C:\Users\me\AppData\Local\Temp\fmu 1\resources", true),
            "file:///C:/Users/me/AppData/Local/Temp/fmu%201/resources"
        );
        assert_eq!(
            file_uri(br"\\host\share\fmu\resources", true),
            "file://host/share/fmu/resources"
        );
        // A colon elsewhere is data, encoded as on Unix.
        assert_eq!(file_uri(br"C:\a:b", true), "file:///C:/a%3Ab");
    }
}
