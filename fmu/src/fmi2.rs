//! The FMI 2.0 co-simulation C boundary: the 34 functions of `fmi2Functions.h` for CS, and
//! nothing else.
//!
//! Every function is a thin delegation into [`ModelInstance`]: it checks its pointers, runs inside
//! `catch_unwind`, and turns the outcome into an `fmi2Status` (a refused call logs why and
//! returns fmi2Error; a caught panic returns fmi2Fatal). Types and signatures come from
//! `fmi-sys` (checked there against the official headers), and each export is checked against
//! its header type at compile time.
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
// crates/fmi-sys/tests/headers.rs), re-exported for the C-level tests and the fuzz target.
pub use fmi_sys::fmi2::*;

/// Runs `f` on the instance behind `c`, catching panics; maps the outcome to a status.
fn run(
    c: fmi2Component,
    func: &str,
    f: impl FnOnce(&mut ModelInstance) -> Result<fmi2Status, Refused>,
) -> fmi2Status {
    // SAFETY: a non-null fmi2Component is the pointer fmi2Instantiate returned (the host hands
    // back what it got, FMI 2.0 section 2.1.5) and fmi2FreeInstance has not been called on it.
    let Some(inst) = (unsafe { (c as *mut ModelInstance).as_mut() }) else {
        return fmi2Error;
    };
    match catch_unwind(AssertUnwindSafe(|| f(&mut *inst))) {
        Ok(Ok(s)) => s,
        Ok(Err(msg)) => {
            inst.log_error(func, &msg);
            fmi2Error
        }
        Err(_) => {
            inst.log_error(
                func,
                "internal error: a panic was caught at the FMI boundary",
            );
            fmi2Fatal
        }
    }
}

/// FMI 2 messages are printf formats with `#<type><vr>#` references: escape `%` and `#`.
fn escape(msg: &str) -> CString {
    let e = msg.replace('%', "%%").replace('#', "##").replace('\0', "");
    CString::new(e).unwrap_or_default()
}

fn logger(cb: &fmi2CallbackFunctions, name: &str) -> LogFn {
    let log = cb.logger;
    let env = cb.componentEnvironment as usize;
    let cname = CString::new(name.replace('\0', "")).unwrap_or_default();
    Box::new(move |sev, cat, msg| {
        let Some(f) = log else { return };
        let status = match sev {
            Severity::Ok => fmi2OK,
            Severity::Warning => fmi2Warning,
            Severity::Error => fmi2Error,
        };
        let ccat = CString::new(cat).unwrap_or_default();
        let cmsg = escape(msg);
        // SAFETY: the host's logger, called with the environment it gave and NUL-terminated
        // strings that live for the call; the message is an escaped format with no arguments.
        unsafe {
            f(
                env as fmi2ComponentEnvironment,
                cname.as_ptr(),
                status,
                ccat.as_ptr(),
                cmsg.as_ptr(),
            )
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    c"default".as_ptr()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetVersion() -> *const c_char {
    c"2.0".as_ptr()
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: fmi2Component,
    loggingOn: fmi2Boolean,
    n: usize,
    categories: *const fmi2String,
) -> fmi2Status {
    run(c, "fmi2SetDebugLogging", |i| {
        // SAFETY: the host passes n category strings, each NUL-terminated or NULL.
        let names = unsafe { cabi::strings(categories, n) }?;
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        i.set_debug_logging(loggingOn != 0, &refs).map(|_| fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Instantiate(
    instanceName: fmi2String,
    fmuType: fmi2Type,
    fmuGUID: fmi2String,
    _fmuResourceLocation: fmi2String,
    functions: *const fmi2CallbackFunctions,
    _visible: fmi2Boolean,
    loggingOn: fmi2Boolean,
) -> fmi2Component {
    let r = catch_unwind(|| {
        // SAFETY: the host passes a valid callback struct or null.
        let cb = unsafe { functions.as_ref() }?;
        // SAFETY: NUL-terminated or null.
        let name = unsafe { string(instanceName) }.unwrap_or_default();
        let log = logger(cb, &name);
        let fail = |msg: String| {
            log(
                Severity::Error,
                "logStatusError",
                &format!("fmi2Instantiate: {msg}"),
            );
            None
        };
        if name.is_empty() {
            return fail("instanceName is NULL or empty".into());
        }
        if fmuType != fmi2CoSimulation {
            return fail(format!(
                "fmuType = {fmuType}: this FMU supports co-simulation (1) only"
            ));
        }
        // SAFETY: NUL-terminated or null.
        let guid = unsafe { string(fmuGUID) }.unwrap_or_default();
        let Some(kind) = Kind::ALL.into_iter().find(|k| token(*k, Fmi::V2) == guid) else {
            return fail(format!(
                "GUID {guid} does not match this binary's models ({} or {})",
                token(Kind::Controller, Fmi::V2),
                token(Kind::Plant, Fmi::V2)
            ));
        };
        let inst = ModelInstance::new(&name, kind, log, loggingOn != 0);
        Some(Box::into_raw(Box::new(inst)) as fmi2Component)
    });
    r.ok().flatten().unwrap_or(std::ptr::null_mut())
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeInstance(c: fmi2Component) {
    if c.is_null() {
        return;
    }
    let _ = catch_unwind(|| {
        // SAFETY: c came from fmi2Instantiate (Box::into_raw) and is freed only here, once.
        drop(unsafe { Box::from_raw(c as *mut ModelInstance) });
    });
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: fmi2Component,
    _toleranceDefined: fmi2Boolean,
    _tolerance: fmi2Real,
    startTime: fmi2Real,
    stopTimeDefined: fmi2Boolean,
    stopTime: fmi2Real,
) -> fmi2Status {
    run(c, "fmi2SetupExperiment", |i| {
        i.setup_experiment(startTime, (stopTimeDefined != 0).then_some(stopTime))
            .map(|_| fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: fmi2Component) -> fmi2Status {
    run(c, "fmi2EnterInitializationMode", |i| {
        i.enter_initialization().map(|_| fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: fmi2Component) -> fmi2Status {
    run(c, "fmi2ExitInitializationMode", |i| {
        i.exit_initialization().map(|_| fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Terminate(c: fmi2Component) -> fmi2Status {
    run(c, "fmi2Terminate", |i| i.terminate().map(|_| fmi2OK))
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Reset(c: fmi2Component) -> fmi2Status {
    run(c, "fmi2Reset", |i| {
        i.reset();
        Ok(fmi2OK)
    })
}

fn get_into<T>(
    c: fmi2Component,
    func: &str,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *mut T,
    ty: Ty,
    conv: impl Fn(f64) -> T,
) -> fmi2Status {
    run(c, func, |i| {
        // SAFETY: the host passes n value references and room for n values.
        let vrs = unsafe { arr(vr, n, "vr") }?;
        // SAFETY: as above.
        let out = unsafe { arr_mut(value, n, "value") }?;
        let mut buf = vec![0.0; n];
        i.get(vrs, ty, &mut buf)?;
        for (o, b) in out.iter_mut().zip(buf) {
            *o = conv(b);
        }
        Ok(fmi2OK)
    })
}

fn set_from<T: Copy>(
    c: fmi2Component,
    func: &str,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *const T,
    ty: Ty,
    conv: impl Fn(T) -> f64,
) -> fmi2Status {
    run(c, func, |i| {
        // SAFETY: the host passes n value references and n values.
        let vrs = unsafe { arr(vr, n, "vr") }?;
        // SAFETY: as above.
        let vals = unsafe { arr(value, n, "value") }?;
        let v: Vec<f64> = vals.iter().map(|&x| conv(x)).collect();
        i.set(vrs, ty, &v).map(|_| fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *mut fmi2Real,
) -> fmi2Status {
    run(c, "fmi2GetReal", |i| {
        // SAFETY: the host passes n value references and room for n values.
        let vrs = unsafe { arr(vr, n, "vr") }?;
        // SAFETY: as above.
        let out = unsafe { arr_mut(value, n, "value") }?;
        i.get(vrs, Ty::Real, out).map(|_| fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *mut fmi2Integer,
) -> fmi2Status {
    get_into(c, "fmi2GetInteger", vr, n, value, Ty::Integer, |x| {
        x as fmi2Integer
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    get_into(c, "fmi2GetBoolean", vr, n, value, Ty::Boolean, |x| {
        (x != 0.0) as fmi2Boolean
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    _value: *mut fmi2String,
) -> fmi2Status {
    run(c, "fmi2GetString", |_| {
        if n == 0 {
            return Ok(fmi2OK);
        }
        // SAFETY: the host passes n value references.
        let vrs = unsafe { arr(vr, n, "vr") }?;
        Err(format!(
            "unknown value reference {} (this model has no String variables)",
            vrs[0]
        ))
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetReal(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *const fmi2Real,
) -> fmi2Status {
    run(c, "fmi2SetReal", |i| {
        // SAFETY: the host passes n value references and n values.
        let vrs = unsafe { arr(vr, n, "vr") }?;
        // SAFETY: as above.
        let vals = unsafe { arr(value, n, "value") }?;
        i.set(vrs, Ty::Real, vals).map(|_| fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetInteger(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *const fmi2Integer,
) -> fmi2Status {
    set_from(c, "fmi2SetInteger", vr, n, value, Ty::Integer, f64::from)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetBoolean(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    value: *const fmi2Boolean,
) -> fmi2Status {
    set_from(c, "fmi2SetBoolean", vr, n, value, Ty::Boolean, |x| {
        if x != 0 { 1.0 } else { 0.0 }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetString(
    c: fmi2Component,
    vr: *const fmi2ValueReference,
    n: usize,
    _value: *const fmi2String,
) -> fmi2Status {
    run(c, "fmi2SetString", |_| {
        if n == 0 {
            return Ok(fmi2OK);
        }
        // SAFETY: the host passes n value references.
        let vrs = unsafe { arr(vr, n, "vr") }?;
        Err(format!(
            "unknown value reference {} (this model has no String variables)",
            vrs[0]
        ))
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetFMUstate(c: fmi2Component, state: *mut fmi2FMUstate) -> fmi2Status {
    // SAFETY: the host passes a pointer to a state slot from this library (or NULL, refused).
    run(c, "fmi2GetFMUstate", |i| {
        unsafe { cabi::get_state(i, state) }.map(|_| fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetFMUstate(c: fmi2Component, state: fmi2FMUstate) -> fmi2Status {
    // SAFETY: the host passes a live state from this library (or NULL, refused).
    run(c, "fmi2SetFMUstate", |i| {
        unsafe { cabi::set_state(i, state) }.map(|_| fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeFMUstate(
    c: fmi2Component,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    // SAFETY: the host passes a pointer to a state slot from this library (or NULL, refused).
    run(c, "fmi2FreeFMUstate", |_| {
        unsafe { cabi::free_state(state) }.map(|_| fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializedFMUstateSize(
    c: fmi2Component,
    state: fmi2FMUstate,
    size: *mut usize,
) -> fmi2Status {
    // SAFETY: a live state from this library and a writable size (NULLs refused).
    run(c, "fmi2SerializedFMUstateSize", |_| {
        unsafe { cabi::state_size(state, size) }.map(|_| fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SerializeFMUstate(
    c: fmi2Component,
    state: fmi2FMUstate,
    bytes: *mut fmi2Byte,
    size: usize,
) -> fmi2Status {
    // SAFETY: a live state and a host buffer of `size` bytes (NULLs refused).
    run(c, "fmi2SerializeFMUstate", |_| {
        unsafe { cabi::serialize(state, bytes.cast(), size) }.map(|_| fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DeSerializeFMUstate(
    c: fmi2Component,
    bytes: *const fmi2Byte,
    size: usize,
    state: *mut fmi2FMUstate,
) -> fmi2Status {
    // SAFETY: `size` bytes from the host and a state slot (NULLs refused).
    run(c, "fmi2DeSerializeFMUstate", |i| {
        unsafe { cabi::deserialize(i, bytes.cast(), size, state) }.map(|_| fmi2OK)
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetDirectionalDerivative(
    c: fmi2Component,
    _u: *const fmi2ValueReference,
    _nu: usize,
    _z: *const fmi2ValueReference,
    _nz: usize,
    _dv: *const fmi2Real,
    _dz: *mut fmi2Real,
) -> fmi2Status {
    run(c, "fmi2GetDirectionalDerivative", |_| {
        Err(
            "directional derivatives are not provided (providesDirectionalDerivative = false)"
                .into(),
        )
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetRealInputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _n: usize,
    _order: *const fmi2Integer,
    _value: *const fmi2Real,
) -> fmi2Status {
    run(c, "fmi2SetRealInputDerivatives", |_| {
        Err("input derivatives are not supported (canInterpolateInputs = false)".into())
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealOutputDerivatives(
    c: fmi2Component,
    _vr: *const fmi2ValueReference,
    _n: usize,
    _order: *const fmi2Integer,
    _value: *mut fmi2Real,
) -> fmi2Status {
    run(c, "fmi2GetRealOutputDerivatives", |_| {
        Err("output derivatives are not provided (maxOutputDerivativeOrder = 0)".into())
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DoStep(
    c: fmi2Component,
    t: fmi2Real,
    h: fmi2Real,
    _noSetFMUStatePriorToCurrentPoint: fmi2Boolean,
) -> fmi2Status {
    run(c, "fmi2DoStep", |i| i.do_step(t, h).map(|_| fmi2OK))
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2CancelStep(c: fmi2Component) -> fmi2Status {
    run(c, "fmi2CancelStep", |_| {
        Err("fmi2CancelStep: steps are never asynchronous here".into())
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Status,
) -> fmi2Status {
    run(c, "fmi2GetStatus", |_| {
        // SAFETY: valid out-pointer or null.
        let out = unsafe { value.as_mut() }.ok_or("value is NULL")?;
        if s == fmi2DoStepStatus {
            *out = fmi2OK;
            Ok(fmi2OK)
        } else {
            Ok(fmi2Discard)
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Real,
) -> fmi2Status {
    run(c, "fmi2GetRealStatus", |i| {
        // SAFETY: valid out-pointer or null.
        let out = unsafe { value.as_mut() }.ok_or("value is NULL")?;
        if s == fmi2LastSuccessfulTime {
            *out = i.time();
            Ok(fmi2OK)
        } else {
            Ok(fmi2Discard)
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetIntegerStatus(
    c: fmi2Component,
    _s: fmi2StatusKind,
    _value: *mut fmi2Integer,
) -> fmi2Status {
    run(c, "fmi2GetIntegerStatus", |_| Ok(fmi2Discard))
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBooleanStatus(
    c: fmi2Component,
    s: fmi2StatusKind,
    value: *mut fmi2Boolean,
) -> fmi2Status {
    run(c, "fmi2GetBooleanStatus", |_| {
        // SAFETY: valid out-pointer or null.
        let out = unsafe { value.as_mut() }.ok_or("value is NULL")?;
        if s == fmi2Terminated {
            *out = 0;
            Ok(fmi2OK)
        } else {
            Ok(fmi2Discard)
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStringStatus(
    c: fmi2Component,
    _s: fmi2StatusKind,
    _value: *mut fmi2String,
) -> fmi2Status {
    run(c, "fmi2GetStringStatus", |_| Ok(fmi2Discard))
}

// Each export has its header type from fmi-sys (a mismatch fails to compile).
const _: fmi2GetTypesPlatformTYPE = fmi2GetTypesPlatform;
const _: fmi2GetVersionTYPE = fmi2GetVersion;
const _: fmi2SetDebugLoggingTYPE = fmi2SetDebugLogging;
const _: fmi2InstantiateTYPE = fmi2Instantiate;
const _: fmi2FreeInstanceTYPE = fmi2FreeInstance;
const _: fmi2SetupExperimentTYPE = fmi2SetupExperiment;
const _: fmi2EnterInitializationModeTYPE = fmi2EnterInitializationMode;
const _: fmi2ExitInitializationModeTYPE = fmi2ExitInitializationMode;
const _: fmi2TerminateTYPE = fmi2Terminate;
const _: fmi2ResetTYPE = fmi2Reset;
const _: fmi2GetRealTYPE = fmi2GetReal;
const _: fmi2GetIntegerTYPE = fmi2GetInteger;
const _: fmi2GetBooleanTYPE = fmi2GetBoolean;
const _: fmi2GetStringTYPE = fmi2GetString;
const _: fmi2SetRealTYPE = fmi2SetReal;
const _: fmi2SetIntegerTYPE = fmi2SetInteger;
const _: fmi2SetBooleanTYPE = fmi2SetBoolean;
const _: fmi2SetStringTYPE = fmi2SetString;
const _: fmi2GetFMUstateTYPE = fmi2GetFMUstate;
const _: fmi2SetFMUstateTYPE = fmi2SetFMUstate;
const _: fmi2FreeFMUstateTYPE = fmi2FreeFMUstate;
const _: fmi2SerializedFMUstateSizeTYPE = fmi2SerializedFMUstateSize;
const _: fmi2SerializeFMUstateTYPE = fmi2SerializeFMUstate;
const _: fmi2DeSerializeFMUstateTYPE = fmi2DeSerializeFMUstate;
const _: fmi2GetDirectionalDerivativeTYPE = fmi2GetDirectionalDerivative;
const _: fmi2SetRealInputDerivativesTYPE = fmi2SetRealInputDerivatives;
const _: fmi2GetRealOutputDerivativesTYPE = fmi2GetRealOutputDerivatives;
const _: fmi2DoStepTYPE = fmi2DoStep;
const _: fmi2CancelStepTYPE = fmi2CancelStep;
const _: fmi2GetStatusTYPE = fmi2GetStatus;
const _: fmi2GetRealStatusTYPE = fmi2GetRealStatus;
const _: fmi2GetIntegerStatusTYPE = fmi2GetIntegerStatus;
const _: fmi2GetBooleanStatusTYPE = fmi2GetBooleanStatus;
const _: fmi2GetStringStatusTYPE = fmi2GetStringStatus;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_are_escaped_for_printf_and_fmi_references() {
        assert_eq!(
            escape("50% of #r1# \0x").to_str().ok(),
            Some("50%% of ##r1## x")
        );
    }
}
