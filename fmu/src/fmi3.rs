//! The FMI 3.0 C boundary: every function of `fmi3Functions.h`, and nothing else. Co-simulation
//! without event mode is implemented; Model Exchange, Scheduled Execution, clocks, configuration
//! mode and the other optional parts answer fmi3Error with a log message that says so.
//!
//! As in `fmi2`: every function checks its pointers, runs inside `catch_unwind`, delegates to
//! [`ModelInstance`], and is checked against its header type (from `fmi-sys`) at compile time.
#![allow(
    non_camel_case_types,
    non_snake_case,
    non_upper_case_globals,
    clippy::missing_safety_doc,
    clippy::too_many_arguments
)]

use crate::cabi::{self, arr, arr_mut, string};
use crate::instance::{LogFn, ModelInstance, Refused, Severity};
use crate::vars::{Fmi, Kind, Ty, token};
use std::ffi::{CString, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};

// The standard's types, enums and function types (checked against the official headers in
// crates/fmi-sys/tests/headers.rs).
pub use fmi_sys::fmi3::*;

fn run(
    c: fmi3Instance,
    func: &str,
    f: impl FnOnce(&mut ModelInstance) -> Result<fmi3Status, Refused>,
) -> fmi3Status {
    // SAFETY: a non-null fmi3Instance is the pointer fmi3InstantiateCoSimulation returned and
    // fmi3FreeInstance has not been called on it (the host hands back what it got).
    let Some(inst) = (unsafe { (c as *mut ModelInstance).as_mut() }) else {
        return fmi3Error;
    };
    match catch_unwind(AssertUnwindSafe(|| f(&mut *inst))) {
        Ok(Ok(s)) => s,
        Ok(Err(msg)) => {
            inst.log_error(func, &msg);
            fmi3Error
        }
        Err(_) => {
            inst.log_error(
                func,
                "internal error: a panic was caught at the FMI boundary",
            );
            fmi3Fatal
        }
    }
}

fn unsupported(c: fmi3Instance, func: &str, what: &str) -> fmi3Status {
    run(c, func, |_| {
        Err(format!("{what} is not supported by this FMU"))
    })
}

fn logger(log: fmi3LogMessageCallback, env: fmi3InstanceEnvironment) -> LogFn {
    let env = env as usize;
    Box::new(move |sev, cat, msg| {
        let Some(f) = log else { return };
        let status = match sev {
            Severity::Ok => fmi3OK,
            Severity::Warning => fmi3Warning,
            Severity::Error => fmi3Error,
        };
        let ccat = CString::new(cat).unwrap_or_default();
        let cmsg = CString::new(msg.replace('\0', "")).unwrap_or_default();
        // SAFETY: the host's callback with its own environment and strings valid for the call.
        unsafe {
            f(
                env as fmi3InstanceEnvironment,
                status,
                ccat.as_ptr(),
                cmsg.as_ptr(),
            )
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetVersion() -> *const c_char {
    c"3.0".as_ptr()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetDebugLogging(
    c: fmi3Instance,
    loggingOn: fmi3Boolean,
    n: usize,
    categories: *const fmi3String,
) -> fmi3Status {
    run(c, "fmi3SetDebugLogging", |i| {
        // SAFETY: the host passes n category strings, each NUL-terminated or NULL.
        let names = unsafe { cabi::strings(categories, n) }?;
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        i.set_debug_logging(loggingOn, &refs).map(|_| fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateModelExchange(
    _n: fmi3String,
    _t: fmi3String,
    _r: fmi3String,
    _v: fmi3Boolean,
    _l: fmi3Boolean,
    env: fmi3InstanceEnvironment,
    log: fmi3LogMessageCallback,
) -> fmi3Instance {
    let _ = catch_unwind(|| {
        logger(log, env)(
            Severity::Error,
            "logStatusError",
            "fmi3InstantiateModelExchange: this FMU supports co-simulation only",
        )
    });
    std::ptr::null_mut()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateCoSimulation(
    instanceName: fmi3String,
    instantiationToken: fmi3String,
    _resourcePath: fmi3String,
    _visible: fmi3Boolean,
    loggingOn: fmi3Boolean,
    eventModeUsed: fmi3Boolean,
    _earlyReturnAllowed: fmi3Boolean,
    _requiredIntermediateVariables: *const fmi3ValueReference,
    _nRequiredIntermediateVariables: usize,
    instanceEnvironment: fmi3InstanceEnvironment,
    logMessage: fmi3LogMessageCallback,
    _intermediateUpdate: fmi3IntermediateUpdateCallback,
) -> fmi3Instance {
    let r = catch_unwind(|| {
        let log = logger(logMessage, instanceEnvironment);
        let fail = |msg: String| {
            log(
                Severity::Error,
                "logStatusError",
                &format!("fmi3InstantiateCoSimulation: {msg}"),
            );
            None
        };
        // SAFETY: NUL-terminated or null.
        let name = unsafe { string(instanceName) }.unwrap_or_default();
        if name.is_empty() {
            return fail("instanceName is NULL or empty".into());
        }
        if eventModeUsed {
            return fail(
                "eventModeUsed = true, but this FMU has no event mode (hasEventMode = false)"
                    .into(),
            );
        }
        // SAFETY: NUL-terminated or null.
        let tok = unsafe { string(instantiationToken) }.unwrap_or_default();
        let Some(kind) = Kind::ALL.into_iter().find(|k| token(*k, Fmi::V3) == tok) else {
            return fail(format!(
                "instantiationToken {tok} does not match this binary's models ({} or {})",
                token(Kind::Controller, Fmi::V3),
                token(Kind::Plant, Fmi::V3)
            ));
        };
        Some(
            Box::into_raw(Box::new(ModelInstance::new(&name, kind, log, loggingOn)))
                as fmi3Instance,
        )
    });
    r.ok().flatten().unwrap_or(std::ptr::null_mut())
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3InstantiateScheduledExecution(
    _n: fmi3String,
    _t: fmi3String,
    _r: fmi3String,
    _v: fmi3Boolean,
    _l: fmi3Boolean,
    env: fmi3InstanceEnvironment,
    log: fmi3LogMessageCallback,
    _cu: fmi3ClockUpdateCallback,
    _lp: fmi3LockPreemptionCallback,
    _up: fmi3UnlockPreemptionCallback,
) -> fmi3Instance {
    let _ = catch_unwind(|| {
        logger(log, env)(
            Severity::Error,
            "logStatusError",
            "fmi3InstantiateScheduledExecution: this FMU supports co-simulation only",
        )
    });
    std::ptr::null_mut()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3FreeInstance(c: fmi3Instance) {
    if c.is_null() {
        return;
    }
    let _ = catch_unwind(|| {
        // SAFETY: c came from Box::into_raw in fmi3InstantiateCoSimulation; freed once, here.
        drop(unsafe { Box::from_raw(c as *mut ModelInstance) });
    });
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EnterInitializationMode(
    c: fmi3Instance,
    _toleranceDefined: fmi3Boolean,
    _tolerance: fmi3Float64,
    startTime: fmi3Float64,
    stopTimeDefined: fmi3Boolean,
    stopTime: fmi3Float64,
) -> fmi3Status {
    run(c, "fmi3EnterInitializationMode", |i| {
        i.setup_experiment(startTime, stopTimeDefined.then_some(stopTime))?;
        i.enter_initialization().map(|_| fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3ExitInitializationMode(c: fmi3Instance) -> fmi3Status {
    run(c, "fmi3ExitInitializationMode", |i| {
        i.exit_initialization().map(|_| fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EnterEventMode(c: fmi3Instance) -> fmi3Status {
    unsupported(c, "fmi3EnterEventMode", "event mode (hasEventMode = false)")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3Terminate(c: fmi3Instance) -> fmi3Status {
    run(c, "fmi3Terminate", |i| i.terminate().map(|_| fmi3OK))
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3Reset(c: fmi3Instance) -> fmi3Status {
    run(c, "fmi3Reset", |i| {
        i.reset();
        Ok(fmi3OK)
    })
}

fn get_into<T>(
    c: fmi3Instance,
    func: &str,
    vr: *const fmi3ValueReference,
    n: usize,
    value: *mut T,
    nv: usize,
    ty: Ty,
    conv: impl Fn(f64) -> T,
) -> fmi3Status {
    run(c, func, |i| {
        if nv != n {
            return Err(format!(
                "nValues = {nv} differs from nValueReferences = {n} (all variables are scalars)"
            ));
        }
        // SAFETY: the host passes n references and room for nv values.
        let vrs = unsafe { arr(vr, n, "valueReferences") }?;
        // SAFETY: as above.
        let out = unsafe { arr_mut(value, nv, "values") }?;
        let mut buf = vec![0.0; n];
        i.get(vrs, ty, &mut buf)?;
        for (o, b) in out.iter_mut().zip(buf) {
            *o = conv(b);
        }
        Ok(fmi3OK)
    })
}

fn set_from<T: Copy>(
    c: fmi3Instance,
    func: &str,
    vr: *const fmi3ValueReference,
    n: usize,
    value: *const T,
    nv: usize,
    ty: Ty,
    conv: impl Fn(T) -> f64,
) -> fmi3Status {
    run(c, func, |i| {
        if nv != n {
            return Err(format!(
                "nValues = {nv} differs from nValueReferences = {n} (all variables are scalars)"
            ));
        }
        // SAFETY: the host passes n references and nv values.
        let vrs = unsafe { arr(vr, n, "valueReferences") }?;
        // SAFETY: as above.
        let vals = unsafe { arr(value, nv, "values") }?;
        let v: Vec<f64> = vals.iter().map(|&x| conv(x)).collect();
        i.set(vrs, ty, &v).map(|_| fmi3OK)
    })
}

/// A variable type this model does not have: any value reference is unknown.
fn no_such_type(
    c: fmi3Instance,
    func: &str,
    vr: *const fmi3ValueReference,
    n: usize,
    ty: &str,
) -> fmi3Status {
    run(c, func, |_| {
        if n == 0 {
            return Ok(fmi3OK);
        }
        // SAFETY: the host passes n value references.
        let vrs = unsafe { arr(vr, n, "valueReferences") }?;
        Err(format!(
            "unknown value reference {} (this model has no {ty} variables)",
            vrs[0]
        ))
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetFloat64(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: usize,
    v: *mut fmi3Float64,
    nv: usize,
) -> fmi3Status {
    get_into(c, "fmi3GetFloat64", vr, n, v, nv, Ty::Real, |x| x)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetInt32(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: usize,
    v: *mut fmi3Int32,
    nv: usize,
) -> fmi3Status {
    get_into(c, "fmi3GetInt32", vr, n, v, nv, Ty::Integer, |x| x as i32)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetBoolean(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: usize,
    v: *mut fmi3Boolean,
    nv: usize,
) -> fmi3Status {
    get_into(c, "fmi3GetBoolean", vr, n, v, nv, Ty::Boolean, |x| x != 0.0)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetFloat64(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: usize,
    v: *const fmi3Float64,
    nv: usize,
) -> fmi3Status {
    set_from(c, "fmi3SetFloat64", vr, n, v, nv, Ty::Real, |x| x)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetInt32(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: usize,
    v: *const fmi3Int32,
    nv: usize,
) -> fmi3Status {
    set_from(c, "fmi3SetInt32", vr, n, v, nv, Ty::Integer, f64::from)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetBoolean(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: usize,
    v: *const fmi3Boolean,
    nv: usize,
) -> fmi3Status {
    set_from(c, "fmi3SetBoolean", vr, n, v, nv, Ty::Boolean, |x| {
        if x { 1.0 } else { 0.0 }
    })
}

macro_rules! absent_get {
    ($name:ident, $t:ty, $tyname:literal) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $name(
            c: fmi3Instance,
            vr: *const fmi3ValueReference,
            n: usize,
            _v: *mut $t,
            _nv: usize,
        ) -> fmi3Status {
            no_such_type(c, stringify!($name), vr, n, $tyname)
        }
    };
}

macro_rules! absent_set {
    ($name:ident, $t:ty, $tyname:literal) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $name(
            c: fmi3Instance,
            vr: *const fmi3ValueReference,
            n: usize,
            _v: *const $t,
            _nv: usize,
        ) -> fmi3Status {
            no_such_type(c, stringify!($name), vr, n, $tyname)
        }
    };
}

absent_get!(fmi3GetFloat32, fmi3Float32, "Float32");
absent_get!(fmi3GetInt8, fmi3Int8, "Int8");
absent_get!(fmi3GetUInt8, fmi3UInt8, "UInt8");
absent_get!(fmi3GetInt16, fmi3Int16, "Int16");
absent_get!(fmi3GetUInt16, fmi3UInt16, "UInt16");
absent_get!(fmi3GetUInt32, fmi3UInt32, "UInt32");
absent_get!(fmi3GetInt64, fmi3Int64, "Int64");
absent_get!(fmi3GetUInt64, fmi3UInt64, "UInt64");
absent_get!(fmi3GetString, fmi3String, "String");
absent_set!(fmi3SetFloat32, fmi3Float32, "Float32");
absent_set!(fmi3SetInt8, fmi3Int8, "Int8");
absent_set!(fmi3SetUInt8, fmi3UInt8, "UInt8");
absent_set!(fmi3SetInt16, fmi3Int16, "Int16");
absent_set!(fmi3SetUInt16, fmi3UInt16, "UInt16");
absent_set!(fmi3SetUInt32, fmi3UInt32, "UInt32");
absent_set!(fmi3SetInt64, fmi3Int64, "Int64");
absent_set!(fmi3SetUInt64, fmi3UInt64, "UInt64");
absent_set!(fmi3SetString, fmi3String, "String");

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetBinary(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: usize,
    _sizes: *mut usize,
    _v: *mut fmi3Binary,
    _nv: usize,
) -> fmi3Status {
    no_such_type(c, "fmi3GetBinary", vr, n, "Binary")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetBinary(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: usize,
    _sizes: *const usize,
    _v: *const fmi3Binary,
    _nv: usize,
) -> fmi3Status {
    no_such_type(c, "fmi3SetBinary", vr, n, "Binary")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetClock(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: usize,
    _v: *mut fmi3Clock,
) -> fmi3Status {
    no_such_type(c, "fmi3GetClock", vr, n, "Clock")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetClock(
    c: fmi3Instance,
    vr: *const fmi3ValueReference,
    n: usize,
    _v: *const fmi3Clock,
) -> fmi3Status {
    no_such_type(c, "fmi3SetClock", vr, n, "Clock")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetNumberOfVariableDependencies(
    c: fmi3Instance,
    _vr: fmi3ValueReference,
    _n: *mut usize,
) -> fmi3Status {
    unsupported(
        c,
        "fmi3GetNumberOfVariableDependencies",
        "dependency information",
    )
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetVariableDependencies(
    c: fmi3Instance,
    _d: fmi3ValueReference,
    _e: *mut usize,
    _i: *mut fmi3ValueReference,
    _ei: *mut usize,
    _k: *mut fmi3DependencyKind,
    _n: usize,
) -> fmi3Status {
    unsupported(c, "fmi3GetVariableDependencies", "dependency information")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetFMUState(c: fmi3Instance, state: *mut fmi3FMUState) -> fmi3Status {
    // SAFETY: the host passes a pointer to a state slot from this library (or NULL, refused).
    run(c, "fmi3GetFMUState", |i| {
        unsafe { cabi::get_state(i, state) }.map(|_| fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetFMUState(c: fmi3Instance, state: fmi3FMUState) -> fmi3Status {
    // SAFETY: the host passes a live state from this library (or NULL, refused).
    run(c, "fmi3SetFMUState", |i| {
        unsafe { cabi::set_state(i, state) }.map(|_| fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3FreeFMUState(c: fmi3Instance, state: *mut fmi3FMUState) -> fmi3Status {
    // SAFETY: the host passes a pointer to a state slot from this library (or NULL, refused).
    run(c, "fmi3FreeFMUState", |_| {
        unsafe { cabi::free_state(state) }.map(|_| fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SerializedFMUStateSize(
    c: fmi3Instance,
    state: fmi3FMUState,
    size: *mut usize,
) -> fmi3Status {
    // SAFETY: a live state from this library and a writable size (NULLs refused).
    run(c, "fmi3SerializedFMUStateSize", |_| {
        unsafe { cabi::state_size(state, size) }.map(|_| fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SerializeFMUState(
    c: fmi3Instance,
    state: fmi3FMUState,
    bytes: *mut fmi3Byte,
    size: usize,
) -> fmi3Status {
    // SAFETY: a live state and a host buffer of `size` bytes (NULLs refused).
    run(c, "fmi3SerializeFMUState", |_| {
        unsafe { cabi::serialize(state, bytes.cast(), size) }.map(|_| fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3DeserializeFMUState(
    c: fmi3Instance,
    bytes: *const fmi3Byte,
    size: usize,
    state: *mut fmi3FMUState,
) -> fmi3Status {
    // SAFETY: `size` bytes from the host and a state slot (NULLs refused).
    run(c, "fmi3DeserializeFMUState", |i| {
        unsafe { cabi::deserialize(i, bytes.cast(), size, state) }.map(|_| fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetDirectionalDerivative(
    c: fmi3Instance,
    _u: *const fmi3ValueReference,
    _nu: usize,
    _k: *const fmi3ValueReference,
    _nk: usize,
    _s: *const fmi3Float64,
    _ns: usize,
    _o: *mut fmi3Float64,
    _no: usize,
) -> fmi3Status {
    unsupported(c, "fmi3GetDirectionalDerivative", "directional derivatives")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetAdjointDerivative(
    c: fmi3Instance,
    _u: *const fmi3ValueReference,
    _nu: usize,
    _k: *const fmi3ValueReference,
    _nk: usize,
    _s: *const fmi3Float64,
    _ns: usize,
    _o: *mut fmi3Float64,
    _no: usize,
) -> fmi3Status {
    unsupported(c, "fmi3GetAdjointDerivative", "adjoint derivatives")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EnterConfigurationMode(c: fmi3Instance) -> fmi3Status {
    unsupported(
        c,
        "fmi3EnterConfigurationMode",
        "configuration mode (no structural parameters)",
    )
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3ExitConfigurationMode(c: fmi3Instance) -> fmi3Status {
    unsupported(
        c,
        "fmi3ExitConfigurationMode",
        "configuration mode (no structural parameters)",
    )
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetIntervalDecimal(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _i: *mut fmi3Float64,
    _q: *mut fmi3IntervalQualifier,
) -> fmi3Status {
    unsupported(c, "fmi3GetIntervalDecimal", "clocks")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetIntervalFraction(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _cn: *mut fmi3UInt64,
    _r: *mut fmi3UInt64,
    _q: *mut fmi3IntervalQualifier,
) -> fmi3Status {
    unsupported(c, "fmi3GetIntervalFraction", "clocks")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetShiftDecimal(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _s: *mut fmi3Float64,
) -> fmi3Status {
    unsupported(c, "fmi3GetShiftDecimal", "clocks")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetShiftFraction(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _cn: *mut fmi3UInt64,
    _r: *mut fmi3UInt64,
) -> fmi3Status {
    unsupported(c, "fmi3GetShiftFraction", "clocks")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetIntervalDecimal(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _i: *const fmi3Float64,
) -> fmi3Status {
    unsupported(c, "fmi3SetIntervalDecimal", "clocks")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetIntervalFraction(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _cn: *const fmi3UInt64,
    _r: *const fmi3UInt64,
) -> fmi3Status {
    unsupported(c, "fmi3SetIntervalFraction", "clocks")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetShiftDecimal(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _s: *const fmi3Float64,
) -> fmi3Status {
    unsupported(c, "fmi3SetShiftDecimal", "clocks")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetShiftFraction(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _cn: *const fmi3UInt64,
    _r: *const fmi3UInt64,
) -> fmi3Status {
    unsupported(c, "fmi3SetShiftFraction", "clocks")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EvaluateDiscreteStates(c: fmi3Instance) -> fmi3Status {
    unsupported(c, "fmi3EvaluateDiscreteStates", "event mode")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3UpdateDiscreteStates(
    c: fmi3Instance,
    _a: *mut fmi3Boolean,
    _b: *mut fmi3Boolean,
    _cb: *mut fmi3Boolean,
    _d: *mut fmi3Boolean,
    _e: *mut fmi3Boolean,
    _f: *mut fmi3Float64,
) -> fmi3Status {
    unsupported(c, "fmi3UpdateDiscreteStates", "event mode")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EnterContinuousTimeMode(c: fmi3Instance) -> fmi3Status {
    unsupported(c, "fmi3EnterContinuousTimeMode", "model exchange")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3CompletedIntegratorStep(
    c: fmi3Instance,
    _n: fmi3Boolean,
    _e: *mut fmi3Boolean,
    _t: *mut fmi3Boolean,
) -> fmi3Status {
    unsupported(c, "fmi3CompletedIntegratorStep", "model exchange")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetTime(c: fmi3Instance, _t: fmi3Float64) -> fmi3Status {
    unsupported(c, "fmi3SetTime", "model exchange")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3SetContinuousStates(
    c: fmi3Instance,
    _x: *const fmi3Float64,
    _n: usize,
) -> fmi3Status {
    unsupported(c, "fmi3SetContinuousStates", "model exchange")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetContinuousStateDerivatives(
    c: fmi3Instance,
    _x: *mut fmi3Float64,
    _n: usize,
) -> fmi3Status {
    unsupported(c, "fmi3GetContinuousStateDerivatives", "model exchange")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetEventIndicators(
    c: fmi3Instance,
    _x: *mut fmi3Float64,
    _n: usize,
) -> fmi3Status {
    unsupported(c, "fmi3GetEventIndicators", "model exchange")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetContinuousStates(
    c: fmi3Instance,
    _x: *mut fmi3Float64,
    _n: usize,
) -> fmi3Status {
    unsupported(c, "fmi3GetContinuousStates", "model exchange")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetNominalsOfContinuousStates(
    c: fmi3Instance,
    _x: *mut fmi3Float64,
    _n: usize,
) -> fmi3Status {
    unsupported(c, "fmi3GetNominalsOfContinuousStates", "model exchange")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetNumberOfEventIndicators(
    c: fmi3Instance,
    _n: *mut usize,
) -> fmi3Status {
    unsupported(c, "fmi3GetNumberOfEventIndicators", "model exchange")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetNumberOfContinuousStates(
    c: fmi3Instance,
    _n: *mut usize,
) -> fmi3Status {
    unsupported(c, "fmi3GetNumberOfContinuousStates", "model exchange")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3EnterStepMode(c: fmi3Instance) -> fmi3Status {
    unsupported(
        c,
        "fmi3EnterStepMode",
        "event mode (exitInitializationMode enters step mode directly)",
    )
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3GetOutputDerivatives(
    c: fmi3Instance,
    _vr: *const fmi3ValueReference,
    _n: usize,
    _o: *const fmi3Int32,
    _v: *mut fmi3Float64,
    _nv: usize,
) -> fmi3Status {
    unsupported(c, "fmi3GetOutputDerivatives", "output derivatives")
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3DoStep(
    c: fmi3Instance,
    t: fmi3Float64,
    h: fmi3Float64,
    _noSetFMUStatePriorToCurrentPoint: fmi3Boolean,
    eventHandlingNeeded: *mut fmi3Boolean,
    terminateSimulation: *mut fmi3Boolean,
    earlyReturn: *mut fmi3Boolean,
    lastSuccessfulTime: *mut fmi3Float64,
) -> fmi3Status {
    run(c, "fmi3DoStep", |i| {
        if eventHandlingNeeded.is_null()
            || terminateSimulation.is_null()
            || earlyReturn.is_null()
            || lastSuccessfulTime.is_null()
        {
            return Err("an output argument is NULL".into());
        }
        let r = i.do_step(t, h);
        // SAFETY: all four checked non-null above; the host owns them for the call.
        unsafe {
            *eventHandlingNeeded = false;
            *terminateSimulation = false;
            *earlyReturn = false;
            *lastSuccessfulTime = i.time();
        }
        r.map(|_| fmi3OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi3ActivateModelPartition(
    c: fmi3Instance,
    _clock: fmi3ValueReference,
    _t: fmi3Float64,
) -> fmi3Status {
    unsupported(c, "fmi3ActivateModelPartition", "scheduled execution")
}

// Each export has its header type from fmi-sys (a mismatch fails to compile).
const _: fmi3GetVersionTYPE = fmi3GetVersion;
const _: fmi3SetDebugLoggingTYPE = fmi3SetDebugLogging;
const _: fmi3InstantiateModelExchangeTYPE = fmi3InstantiateModelExchange;
const _: fmi3InstantiateCoSimulationTYPE = fmi3InstantiateCoSimulation;
const _: fmi3InstantiateScheduledExecutionTYPE = fmi3InstantiateScheduledExecution;
const _: fmi3FreeInstanceTYPE = fmi3FreeInstance;
const _: fmi3EnterInitializationModeTYPE = fmi3EnterInitializationMode;
const _: fmi3ExitInitializationModeTYPE = fmi3ExitInitializationMode;
const _: fmi3EnterEventModeTYPE = fmi3EnterEventMode;
const _: fmi3TerminateTYPE = fmi3Terminate;
const _: fmi3ResetTYPE = fmi3Reset;
const _: fmi3GetFloat32TYPE = fmi3GetFloat32;
const _: fmi3GetFloat64TYPE = fmi3GetFloat64;
const _: fmi3GetInt8TYPE = fmi3GetInt8;
const _: fmi3GetUInt8TYPE = fmi3GetUInt8;
const _: fmi3GetInt16TYPE = fmi3GetInt16;
const _: fmi3GetUInt16TYPE = fmi3GetUInt16;
const _: fmi3GetInt32TYPE = fmi3GetInt32;
const _: fmi3GetUInt32TYPE = fmi3GetUInt32;
const _: fmi3GetInt64TYPE = fmi3GetInt64;
const _: fmi3GetUInt64TYPE = fmi3GetUInt64;
const _: fmi3GetBooleanTYPE = fmi3GetBoolean;
const _: fmi3GetStringTYPE = fmi3GetString;
const _: fmi3GetBinaryTYPE = fmi3GetBinary;
const _: fmi3GetClockTYPE = fmi3GetClock;
const _: fmi3SetFloat32TYPE = fmi3SetFloat32;
const _: fmi3SetFloat64TYPE = fmi3SetFloat64;
const _: fmi3SetInt8TYPE = fmi3SetInt8;
const _: fmi3SetUInt8TYPE = fmi3SetUInt8;
const _: fmi3SetInt16TYPE = fmi3SetInt16;
const _: fmi3SetUInt16TYPE = fmi3SetUInt16;
const _: fmi3SetInt32TYPE = fmi3SetInt32;
const _: fmi3SetUInt32TYPE = fmi3SetUInt32;
const _: fmi3SetInt64TYPE = fmi3SetInt64;
const _: fmi3SetUInt64TYPE = fmi3SetUInt64;
const _: fmi3SetBooleanTYPE = fmi3SetBoolean;
const _: fmi3SetStringTYPE = fmi3SetString;
const _: fmi3SetBinaryTYPE = fmi3SetBinary;
const _: fmi3SetClockTYPE = fmi3SetClock;
const _: fmi3GetNumberOfVariableDependenciesTYPE = fmi3GetNumberOfVariableDependencies;
const _: fmi3GetVariableDependenciesTYPE = fmi3GetVariableDependencies;
const _: fmi3GetFMUStateTYPE = fmi3GetFMUState;
const _: fmi3SetFMUStateTYPE = fmi3SetFMUState;
const _: fmi3FreeFMUStateTYPE = fmi3FreeFMUState;
const _: fmi3SerializedFMUStateSizeTYPE = fmi3SerializedFMUStateSize;
const _: fmi3SerializeFMUStateTYPE = fmi3SerializeFMUState;
const _: fmi3DeserializeFMUStateTYPE = fmi3DeserializeFMUState;
const _: fmi3GetDirectionalDerivativeTYPE = fmi3GetDirectionalDerivative;
const _: fmi3GetAdjointDerivativeTYPE = fmi3GetAdjointDerivative;
const _: fmi3EnterConfigurationModeTYPE = fmi3EnterConfigurationMode;
const _: fmi3ExitConfigurationModeTYPE = fmi3ExitConfigurationMode;
const _: fmi3GetIntervalDecimalTYPE = fmi3GetIntervalDecimal;
const _: fmi3GetIntervalFractionTYPE = fmi3GetIntervalFraction;
const _: fmi3GetShiftDecimalTYPE = fmi3GetShiftDecimal;
const _: fmi3GetShiftFractionTYPE = fmi3GetShiftFraction;
const _: fmi3SetIntervalDecimalTYPE = fmi3SetIntervalDecimal;
const _: fmi3SetIntervalFractionTYPE = fmi3SetIntervalFraction;
const _: fmi3SetShiftDecimalTYPE = fmi3SetShiftDecimal;
const _: fmi3SetShiftFractionTYPE = fmi3SetShiftFraction;
const _: fmi3EvaluateDiscreteStatesTYPE = fmi3EvaluateDiscreteStates;
const _: fmi3UpdateDiscreteStatesTYPE = fmi3UpdateDiscreteStates;
const _: fmi3EnterContinuousTimeModeTYPE = fmi3EnterContinuousTimeMode;
const _: fmi3CompletedIntegratorStepTYPE = fmi3CompletedIntegratorStep;
const _: fmi3SetTimeTYPE = fmi3SetTime;
const _: fmi3SetContinuousStatesTYPE = fmi3SetContinuousStates;
const _: fmi3GetContinuousStateDerivativesTYPE = fmi3GetContinuousStateDerivatives;
const _: fmi3GetEventIndicatorsTYPE = fmi3GetEventIndicators;
const _: fmi3GetContinuousStatesTYPE = fmi3GetContinuousStates;
const _: fmi3GetNominalsOfContinuousStatesTYPE = fmi3GetNominalsOfContinuousStates;
const _: fmi3GetNumberOfEventIndicatorsTYPE = fmi3GetNumberOfEventIndicators;
const _: fmi3GetNumberOfContinuousStatesTYPE = fmi3GetNumberOfContinuousStates;
const _: fmi3EnterStepModeTYPE = fmi3EnterStepMode;
const _: fmi3GetOutputDerivativesTYPE = fmi3GetOutputDerivatives;
const _: fmi3DoStepTYPE = fmi3DoStep;
const _: fmi3ActivateModelPartitionTYPE = fmi3ActivateModelPartition;
