//! FMI 2.0: `fmi2TypesPlatform.h` and `fmi2FunctionTypes.h` (every type; the function types of
//! the common and co-simulation functions).

use core::ffi::{c_char, c_int, c_uint, c_void};

c_types! {
    fmi2Component = *mut c_void;
    fmi2ComponentEnvironment = *mut c_void;
    fmi2FMUstate = *mut c_void;
    fmi2ValueReference = c_uint;
    fmi2Real = f64;
    fmi2Integer = c_int;
    fmi2Boolean = c_int;
    fmi2Char = c_char;
    fmi2String = *const fmi2Char;
    fmi2Byte = c_char;
}

/// `fmi2True` and `fmi2False` (`fmi2TypesPlatform.h`).
pub const fmi2True: fmi2Boolean = 1;
pub const fmi2False: fmi2Boolean = 0;

c_enum! {
    /// `fmi2Status`.
    Status(fmi2Status), STATUS_VALUES {
        Ok = fmi2OK = 0,
        Warning = fmi2Warning = 1,
        Discard = fmi2Discard = 2,
        Error = fmi2Error = 3,
        Fatal = fmi2Fatal = 4,
        Pending = fmi2Pending = 5,
    }
}

c_enum! {
    /// `fmi2Type`.
    Type(fmi2Type), TYPE_VALUES {
        ModelExchange = fmi2ModelExchange = 0,
        CoSimulation = fmi2CoSimulation = 1,
    }
}

c_enum! {
    /// `fmi2StatusKind`.
    StatusKind(fmi2StatusKind), STATUS_KIND_VALUES {
        DoStepStatus = fmi2DoStepStatus = 0,
        PendingStatus = fmi2PendingStatus = 1,
        LastSuccessfulTime = fmi2LastSuccessfulTime = 2,
        Terminated = fmi2Terminated = 3,
    }
}

c_callbacks! { VARIADIC_CALLBACKS, variadic;
    fmi2CallbackLogger = fn(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String);
}

c_callbacks! { CALLBACKS;
    fmi2CallbackAllocateMemory = fn(usize, usize) -> *mut c_void;
    fmi2CallbackFreeMemory = fn(*mut c_void);
    fmi2StepFinished = fn(fmi2ComponentEnvironment, fmi2Status);
}

/// `fmi2CallbackFunctions` (the header packs it at 8, which is its natural layout on every
/// platform this project builds for; the header check compares size and offsets).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct fmi2CallbackFunctions {
    pub logger: fmi2CallbackLogger,
    pub allocateMemory: fmi2CallbackAllocateMemory,
    pub freeMemory: fmi2CallbackFreeMemory,
    pub stepFinished: fmi2StepFinished,
    pub componentEnvironment: fmi2ComponentEnvironment,
}

c_functions! { FUNCTION_TYPES;
    fmi2GetTypesPlatformTYPE = fn() -> *const c_char;
    fmi2GetVersionTYPE = fn() -> *const c_char;
    fmi2SetDebugLoggingTYPE = fn(fmi2Component, fmi2Boolean, usize, *const fmi2String) -> fmi2Status;
    fmi2InstantiateTYPE = fn(
        fmi2String,
        fmi2Type,
        fmi2String,
        fmi2String,
        *const fmi2CallbackFunctions,
        fmi2Boolean,
        fmi2Boolean,
    ) -> fmi2Component;
    fmi2FreeInstanceTYPE = fn(fmi2Component);
    fmi2SetupExperimentTYPE = fn(
        fmi2Component,
        fmi2Boolean,
        fmi2Real,
        fmi2Real,
        fmi2Boolean,
        fmi2Real,
    ) -> fmi2Status;
    fmi2EnterInitializationModeTYPE = fn(fmi2Component) -> fmi2Status;
    fmi2ExitInitializationModeTYPE = fn(fmi2Component) -> fmi2Status;
    fmi2TerminateTYPE = fn(fmi2Component) -> fmi2Status;
    fmi2ResetTYPE = fn(fmi2Component) -> fmi2Status;
    fmi2GetRealTYPE = fn(fmi2Component, *const fmi2ValueReference, usize, *mut fmi2Real) -> fmi2Status;
    fmi2GetIntegerTYPE = fn(fmi2Component, *const fmi2ValueReference, usize, *mut fmi2Integer) -> fmi2Status;
    fmi2GetBooleanTYPE = fn(fmi2Component, *const fmi2ValueReference, usize, *mut fmi2Boolean) -> fmi2Status;
    fmi2GetStringTYPE = fn(fmi2Component, *const fmi2ValueReference, usize, *mut fmi2String) -> fmi2Status;
    fmi2SetRealTYPE = fn(fmi2Component, *const fmi2ValueReference, usize, *const fmi2Real) -> fmi2Status;
    fmi2SetIntegerTYPE = fn(fmi2Component, *const fmi2ValueReference, usize, *const fmi2Integer) -> fmi2Status;
    fmi2SetBooleanTYPE = fn(fmi2Component, *const fmi2ValueReference, usize, *const fmi2Boolean) -> fmi2Status;
    fmi2SetStringTYPE = fn(fmi2Component, *const fmi2ValueReference, usize, *const fmi2String) -> fmi2Status;
    fmi2GetFMUstateTYPE = fn(fmi2Component, *mut fmi2FMUstate) -> fmi2Status;
    fmi2SetFMUstateTYPE = fn(fmi2Component, fmi2FMUstate) -> fmi2Status;
    fmi2FreeFMUstateTYPE = fn(fmi2Component, *mut fmi2FMUstate) -> fmi2Status;
    fmi2SerializedFMUstateSizeTYPE = fn(fmi2Component, fmi2FMUstate, *mut usize) -> fmi2Status;
    fmi2SerializeFMUstateTYPE = fn(fmi2Component, fmi2FMUstate, *mut fmi2Byte, usize) -> fmi2Status;
    fmi2DeSerializeFMUstateTYPE = fn(fmi2Component, *const fmi2Byte, usize, *mut fmi2FMUstate) -> fmi2Status;
    fmi2GetDirectionalDerivativeTYPE = fn(
        fmi2Component,
        *const fmi2ValueReference,
        usize,
        *const fmi2ValueReference,
        usize,
        *const fmi2Real,
        *mut fmi2Real,
    ) -> fmi2Status;
    fmi2SetRealInputDerivativesTYPE = fn(
        fmi2Component,
        *const fmi2ValueReference,
        usize,
        *const fmi2Integer,
        *const fmi2Real,
    ) -> fmi2Status;
    fmi2GetRealOutputDerivativesTYPE = fn(
        fmi2Component,
        *const fmi2ValueReference,
        usize,
        *const fmi2Integer,
        *mut fmi2Real,
    ) -> fmi2Status;
    fmi2DoStepTYPE = fn(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean) -> fmi2Status;
    fmi2CancelStepTYPE = fn(fmi2Component) -> fmi2Status;
    fmi2GetStatusTYPE = fn(fmi2Component, fmi2StatusKind, *mut fmi2Status) -> fmi2Status;
    fmi2GetRealStatusTYPE = fn(fmi2Component, fmi2StatusKind, *mut fmi2Real) -> fmi2Status;
    fmi2GetIntegerStatusTYPE = fn(fmi2Component, fmi2StatusKind, *mut fmi2Integer) -> fmi2Status;
    fmi2GetBooleanStatusTYPE = fn(fmi2Component, fmi2StatusKind, *mut fmi2Boolean) -> fmi2Status;
    fmi2GetStringStatusTYPE = fn(fmi2Component, fmi2StatusKind, *mut fmi2String) -> fmi2Status;
}
