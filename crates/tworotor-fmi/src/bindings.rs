//! The standard's functions bound from a loaded FMU binary, each to its `fmi-sys` type: the
//! fixed list of what an FMI 2 or FMI 3 co-simulation FMU must export, and the bindings the
//! importer calls through.

use crate::{FmiError, Version};
use fmi_sys::fmi2::*;
use fmi_sys::fmi3::*;
use std::ffi::c_void;
use std::path::Path;

/// The FMI 2 functions the importer calls.
#[derive(Clone, Copy)]
pub(crate) struct Fmi2 {
    pub instantiate: fmi2InstantiateTYPE,
    pub free: fmi2FreeInstanceTYPE,
    pub setup: fmi2SetupExperimentTYPE,
    pub enter_init: fmi2EnterInitializationModeTYPE,
    pub exit_init: fmi2ExitInitializationModeTYPE,
    pub terminate: fmi2TerminateTYPE,
    pub reset: fmi2ResetTYPE,
    pub get_real: fmi2GetRealTYPE,
    pub get_integer: fmi2GetIntegerTYPE,
    pub get_boolean: fmi2GetBooleanTYPE,
    pub set_real: fmi2SetRealTYPE,
    pub set_integer: fmi2SetIntegerTYPE,
    pub set_boolean: fmi2SetBooleanTYPE,
    pub do_step: fmi2DoStepTYPE,
    pub get_string: fmi2GetStringTYPE,
    pub set_string: fmi2SetStringTYPE,
    pub get_real_status: fmi2GetRealStatusTYPE,
    pub get_boolean_status: fmi2GetBooleanStatusTYPE,
}

/// The FMI 3 functions the importer calls.
#[derive(Clone, Copy)]
pub(crate) struct Fmi3 {
    pub instantiate: fmi3InstantiateCoSimulationTYPE,
    pub free: fmi3FreeInstanceTYPE,
    pub enter_init: fmi3EnterInitializationModeTYPE,
    pub exit_init: fmi3ExitInitializationModeTYPE,
    pub terminate: fmi3TerminateTYPE,
    pub reset: fmi3ResetTYPE,
    pub get_f64: fmi3GetFloat64TYPE,
    pub get_i32: fmi3GetInt32TYPE,
    pub get_bool: fmi3GetBooleanTYPE,
    pub set_f64: fmi3SetFloat64TYPE,
    pub set_i32: fmi3SetInt32TYPE,
    pub set_bool: fmi3SetBooleanTYPE,
    pub do_step: fmi3DoStepTYPE,
    /// The other types' getters and setters: resolved if exported, and a missing one is named
    /// when a variable of its type is used.
    pub more: Fmi3More,
}

#[derive(Clone, Copy)]
pub(crate) struct Fmi3More {
    pub get_f32: Option<fmi3GetFloat32TYPE>,
    pub set_f32: Option<fmi3SetFloat32TYPE>,
    pub get_i8: Option<fmi3GetInt8TYPE>,
    pub set_i8: Option<fmi3SetInt8TYPE>,
    pub get_u8: Option<fmi3GetUInt8TYPE>,
    pub set_u8: Option<fmi3SetUInt8TYPE>,
    pub get_i16: Option<fmi3GetInt16TYPE>,
    pub set_i16: Option<fmi3SetInt16TYPE>,
    pub get_u16: Option<fmi3GetUInt16TYPE>,
    pub set_u16: Option<fmi3SetUInt16TYPE>,
    pub get_u32: Option<fmi3GetUInt32TYPE>,
    pub set_u32: Option<fmi3SetUInt32TYPE>,
    pub get_i64: Option<fmi3GetInt64TYPE>,
    pub set_i64: Option<fmi3SetInt64TYPE>,
    pub get_u64: Option<fmi3GetUInt64TYPE>,
    pub set_u64: Option<fmi3SetUInt64TYPE>,
    pub get_string: Option<fmi3GetStringTYPE>,
    pub set_string: Option<fmi3SetStringTYPE>,
    pub get_binary: Option<fmi3GetBinaryTYPE>,
    pub set_binary: Option<fmi3SetBinaryTYPE>,
}

#[derive(Clone, Copy)]
pub(crate) enum Bindings {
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

impl Bindings {
    /// Binds every function of standard `version` from `lib`, naming the first one missing
    /// (`path` and `libname` for the message).
    pub(crate) fn bind(
        lib: &libloading::Library,
        version: Version,
        path: &Path,
        libname: &str,
    ) -> Result<Bindings, FmiError> {
        let missing = |func: &str| FmiError::MissingFunction {
            path: path.to_path_buf(),
            lib: libname.to_string(),
            func: func.to_string(),
        };
        let names: &[&str] = match version {
            Version::V2 => &FMI2_FUNCTIONS,
            Version::V3 => &FMI3_FUNCTIONS,
        };
        for n in names {
            // SAFETY: only checks that the symbol exists; it is not called through this type.
            unsafe { lib.get::<*const c_void>(n.as_bytes()) }.map_err(|_| missing(n))?;
        }
        match version {
            Version::V2 => bind2(lib, &missing).map(Bindings::V2),
            Version::V3 => bind3(lib, &missing).map(Bindings::V3),
        }
    }
}

/// The symbol of that name as the field's function type, or the error naming it.
macro_rules! sym {
    ($lib:ident, $missing:ident, $name:literal) => {
        // SAFETY: the symbol is the standard's function of that name, whose C type is the
        // field's type (FMI 2.0 / 3.0 headers); the Library outlives every use (held by the
        // Fmu, which every Instance keeps alive).
        *unsafe { $lib.get($name.as_bytes()) }.map_err(|_| $missing($name))?
    };
}

/// An optional symbol: resolved if exported.
macro_rules! opt {
    ($lib:ident, $name:literal) => {
        // SAFETY: as for sym!: the standard's function of that name and C type.
        unsafe { $lib.get($name.as_bytes()) }.ok().map(|f| *f)
    };
}

fn bind2(lib: &libloading::Library, missing: &dyn Fn(&str) -> FmiError) -> Result<Fmi2, FmiError> {
    Ok(Fmi2 {
        instantiate: sym!(lib, missing, "fmi2Instantiate"),
        free: sym!(lib, missing, "fmi2FreeInstance"),
        setup: sym!(lib, missing, "fmi2SetupExperiment"),
        enter_init: sym!(lib, missing, "fmi2EnterInitializationMode"),
        exit_init: sym!(lib, missing, "fmi2ExitInitializationMode"),
        terminate: sym!(lib, missing, "fmi2Terminate"),
        reset: sym!(lib, missing, "fmi2Reset"),
        get_real: sym!(lib, missing, "fmi2GetReal"),
        get_integer: sym!(lib, missing, "fmi2GetInteger"),
        get_boolean: sym!(lib, missing, "fmi2GetBoolean"),
        set_real: sym!(lib, missing, "fmi2SetReal"),
        set_integer: sym!(lib, missing, "fmi2SetInteger"),
        set_boolean: sym!(lib, missing, "fmi2SetBoolean"),
        do_step: sym!(lib, missing, "fmi2DoStep"),
        get_string: sym!(lib, missing, "fmi2GetString"),
        set_string: sym!(lib, missing, "fmi2SetString"),
        get_real_status: sym!(lib, missing, "fmi2GetRealStatus"),
        get_boolean_status: sym!(lib, missing, "fmi2GetBooleanStatus"),
    })
}

fn bind3(lib: &libloading::Library, missing: &dyn Fn(&str) -> FmiError) -> Result<Fmi3, FmiError> {
    Ok(Fmi3 {
        instantiate: sym!(lib, missing, "fmi3InstantiateCoSimulation"),
        free: sym!(lib, missing, "fmi3FreeInstance"),
        enter_init: sym!(lib, missing, "fmi3EnterInitializationMode"),
        exit_init: sym!(lib, missing, "fmi3ExitInitializationMode"),
        terminate: sym!(lib, missing, "fmi3Terminate"),
        reset: sym!(lib, missing, "fmi3Reset"),
        get_f64: sym!(lib, missing, "fmi3GetFloat64"),
        get_i32: sym!(lib, missing, "fmi3GetInt32"),
        get_bool: sym!(lib, missing, "fmi3GetBoolean"),
        set_f64: sym!(lib, missing, "fmi3SetFloat64"),
        set_i32: sym!(lib, missing, "fmi3SetInt32"),
        set_bool: sym!(lib, missing, "fmi3SetBoolean"),
        do_step: sym!(lib, missing, "fmi3DoStep"),
        more: Fmi3More {
            get_f32: opt!(lib, "fmi3GetFloat32"),
            set_f32: opt!(lib, "fmi3SetFloat32"),
            get_i8: opt!(lib, "fmi3GetInt8"),
            set_i8: opt!(lib, "fmi3SetInt8"),
            get_u8: opt!(lib, "fmi3GetUInt8"),
            set_u8: opt!(lib, "fmi3SetUInt8"),
            get_i16: opt!(lib, "fmi3GetInt16"),
            set_i16: opt!(lib, "fmi3SetInt16"),
            get_u16: opt!(lib, "fmi3GetUInt16"),
            set_u16: opt!(lib, "fmi3SetUInt16"),
            get_u32: opt!(lib, "fmi3GetUInt32"),
            set_u32: opt!(lib, "fmi3SetUInt32"),
            get_i64: opt!(lib, "fmi3GetInt64"),
            set_i64: opt!(lib, "fmi3SetInt64"),
            get_u64: opt!(lib, "fmi3GetUInt64"),
            set_u64: opt!(lib, "fmi3SetUInt64"),
            get_string: opt!(lib, "fmi3GetString"),
            set_string: opt!(lib, "fmi3SetString"),
            get_binary: opt!(lib, "fmi3GetBinary"),
            set_binary: opt!(lib, "fmi3SetBinary"),
        },
    })
}
