//! The FMU's log messages to `tracing` (target `fmu`): FMI 2 through the C shim `shim.c` (its
//! logger is C-variadic, which stable Rust cannot define), FMI 3 directly.

use super::{Status, Version};
use fmi_sys::fmi2::{fmi2ComponentEnvironment, fmi2Status, fmi2String};
use fmi_sys::fmi3::{fmi3InstanceEnvironment, fmi3Status, fmi3String};
use std::ffi::{CStr, c_char};

unsafe extern "C" {
    /// The shim's `fmi2CallbackLogger`: formats the message and calls the sink.
    pub(super) fn tworotor_fmi2_logger(
        env: fmi2ComponentEnvironment,
        instance: fmi2String,
        status: fmi2Status,
        category: fmi2String,
        message: fmi2String,
        ...
    );
    /// Where the shim sends formatted messages (one sink for the process).
    pub(super) fn tworotor_fmi2_set_sink(
        sink: extern "C" fn(
            fmi2ComponentEnvironment,
            fmi2String,
            fmi2Status,
            fmi2String,
            fmi2String,
        ),
    );
}

fn log_to_tracing(instance: &str, status: Option<Status>, category: &str, message: &str) {
    match status {
        Some(Status::Ok) => tracing::debug!(target: "fmu", instance, category, "{message}"),
        Some(Status::Warning) => tracing::warn!(target: "fmu", instance, category, "{message}"),
        _ => tracing::error!(target: "fmu", instance, category, "{message}"),
    }
}

/// The shim's sink: one formatted FMI 2 message.
pub(super) extern "C" fn sink2(
    _env: fmi2ComponentEnvironment,
    instance: fmi2String,
    status: fmi2Status,
    category: fmi2String,
    message: fmi2String,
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
        Status::from_raw(Version::V2, status),
        &c.to_string_lossy(),
        &m.to_string_lossy(),
    );
}

/// The `fmi3LogMessageCallback`; the environment is the instance's boxed name.
pub(super) unsafe extern "C" fn log3(
    env: fmi3InstanceEnvironment,
    status: fmi3Status,
    category: fmi3String,
    message: fmi3String,
) {
    // SAFETY: env is the instance's boxed name (see Instance::new), alive while the instance is.
    let name = unsafe { (env as *const String).as_ref() }.map_or("", |s| s.as_str());
    let text = |p: *const c_char| {
        if p.is_null() {
            String::new()
        } else {
            // SAFETY: non-null and NUL-terminated (the FMU's strings for this call).
            unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
        }
    };
    log_to_tracing(
        name,
        Status::from_raw(Version::V3, status),
        &text(category),
        &text(message),
    );
}
