//! A native FMI 2.0 / 3.0 co-simulation importer and master (I/O layer, not the pure core):
//! read an FMU's modelDescription.xml, unpack and load its binary with libloading, drive
//! instances through a safe RAII wrapper with typed get/set by variable name, and run them in a
//! fixed-step Gauss-Seidel master.
//!
//! One job per file: `model_description` parses the XML, `library` unpacks the FMU and loads
//! its binary, `bindings` binds its functions, `instance` makes the calls and keeps the state
//! machine, `logging` routes the FMU's messages to `tracing`, `value` holds typed values,
//! `master` runs a co-simulation, `cosim` builds one from its callers' description (the CLI's
//! and the Python module's). The C types are those of `fmi-sys` (checked against the official
//! headers).
//!
//! Architecture Invariant: a loaded `Library` outlives every instance whose code lives in it
//! (instances hold an `Arc<Fmu>`); every FMI status is checked, and an error names the function
//! and the instance. FMU log messages go to `tracing` (FMI 2 through the C shim `shim.c`, since
//! its logger is C-variadic).

mod bindings;
pub mod cosim;
mod instance;
mod library;
mod logging;
pub mod master;
mod model_description;
mod value;

pub use bindings::{FMI2_FUNCTIONS, FMI3_FUNCTIONS};
pub use cosim::{Cosim, CosimError, CosimPlan};
pub use instance::{Instance, StepEnd, fmi2_resource_uri, fmi3_resource_path};
pub use library::Fmu;
pub use model_description::{ModelDescription, VarType, Variable, parse_model_description};
pub use value::Value;

use model_description::attrs;

use fmi_sys::{fmi2, fmi3};
use std::ffi::c_int;
use std::path::PathBuf;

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
    /// The status a function of standard `v` returned, or None for a code outside its enum.
    pub fn from_raw(v: Version, s: c_int) -> Option<Status> {
        match v {
            Version::V2 => fmi2::Status::from_raw(s).map(|s| match s {
                fmi2::Status::Ok => Status::Ok,
                fmi2::Status::Warning => Status::Warning,
                fmi2::Status::Discard => Status::Discard,
                fmi2::Status::Error => Status::Error,
                fmi2::Status::Fatal => Status::Fatal,
                fmi2::Status::Pending => Status::Pending,
            }),
            Version::V3 => fmi3::Status::from_raw(s).map(|s| match s {
                fmi3::Status::Ok => Status::Ok,
                fmi3::Status::Warning => Status::Warning,
                fmi3::Status::Discard => Status::Discard,
                fmi3::Status::Error => Status::Error,
                fmi3::Status::Fatal => Status::Fatal,
            }),
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn status_codes_follow_each_standards_enum() {
        assert_eq!(Status::from_raw(Version::V2, 0), Some(Status::Ok));
        assert_eq!(Status::from_raw(Version::V2, 2), Some(Status::Discard));
        assert_eq!(Status::from_raw(Version::V2, 5), Some(Status::Pending));
        assert_eq!(Status::from_raw(Version::V3, 4), Some(Status::Fatal));
        // fmi3Status has no Pending, and neither standard has a negative code.
        assert_eq!(Status::from_raw(Version::V3, 5), None);
        assert_eq!(Status::from_raw(Version::V2, -1), None);
        assert_eq!(Status::name(None), "an unknown status");
    }
}
