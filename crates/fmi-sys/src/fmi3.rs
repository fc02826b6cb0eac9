//! FMI 3.0: `fmi3PlatformTypes.h` and `fmi3FunctionTypes.h` (every type and function type).

use core::ffi::{c_char, c_void};

c_types! {
    fmi3Instance = *mut c_void;
    fmi3InstanceEnvironment = *mut c_void;
    fmi3FMUState = *mut c_void;
    fmi3ValueReference = u32;
    fmi3Float32 = f32;
    fmi3Float64 = f64;
    fmi3Int8 = i8;
    fmi3UInt8 = u8;
    fmi3Int16 = i16;
    fmi3UInt16 = u16;
    fmi3Int32 = i32;
    fmi3UInt32 = u32;
    fmi3Int64 = i64;
    fmi3UInt64 = u64;
    fmi3Boolean = bool;
    fmi3Char = c_char;
    fmi3String = *const fmi3Char;
    fmi3Byte = u8;
    fmi3Binary = *const fmi3Byte;
    fmi3Clock = bool;
}

c_enum! {
    /// `fmi3Status`.
    Status(fmi3Status), STATUS_VALUES {
        Ok = fmi3OK = 0,
        Warning = fmi3Warning = 1,
        Discard = fmi3Discard = 2,
        Error = fmi3Error = 3,
        Fatal = fmi3Fatal = 4,
    }
}

c_enum! {
    /// `fmi3DependencyKind`.
    DependencyKind(fmi3DependencyKind), DEPENDENCY_KIND_VALUES {
        Independent = fmi3Independent = 0,
        Constant = fmi3Constant = 1,
        Fixed = fmi3Fixed = 2,
        Tunable = fmi3Tunable = 3,
        Discrete = fmi3Discrete = 4,
        Dependent = fmi3Dependent = 5,
    }
}

c_enum! {
    /// `fmi3IntervalQualifier`.
    IntervalQualifier(fmi3IntervalQualifier), INTERVAL_QUALIFIER_VALUES {
        NotYetKnown = fmi3IntervalNotYetKnown = 0,
        Unchanged = fmi3IntervalUnchanged = 1,
        Changed = fmi3IntervalChanged = 2,
    }
}

c_callbacks! { CALLBACKS;
    fmi3LogMessageCallback = fn(fmi3InstanceEnvironment, fmi3Status, fmi3String, fmi3String);
    fmi3ClockUpdateCallback = fn(fmi3InstanceEnvironment);
    fmi3IntermediateUpdateCallback = fn(
        fmi3InstanceEnvironment,
        fmi3Float64,
        fmi3Boolean,
        fmi3Boolean,
        fmi3Boolean,
        fmi3Boolean,
        *mut fmi3Boolean,
        *mut fmi3Float64,
    );
    fmi3LockPreemptionCallback = fn();
    fmi3UnlockPreemptionCallback = fn();
}

c_functions! { FUNCTION_TYPES;
    fmi3GetVersionTYPE = fn() -> *const c_char;
    fmi3SetDebugLoggingTYPE = fn(fmi3Instance, fmi3Boolean, usize, *const fmi3String) -> fmi3Status;
    fmi3InstantiateModelExchangeTYPE = fn(
        fmi3String,
        fmi3String,
        fmi3String,
        fmi3Boolean,
        fmi3Boolean,
        fmi3InstanceEnvironment,
        fmi3LogMessageCallback,
    ) -> fmi3Instance;
    fmi3InstantiateCoSimulationTYPE = fn(
        fmi3String,
        fmi3String,
        fmi3String,
        fmi3Boolean,
        fmi3Boolean,
        fmi3Boolean,
        fmi3Boolean,
        *const fmi3ValueReference,
        usize,
        fmi3InstanceEnvironment,
        fmi3LogMessageCallback,
        fmi3IntermediateUpdateCallback,
    ) -> fmi3Instance;
    fmi3InstantiateScheduledExecutionTYPE = fn(
        fmi3String,
        fmi3String,
        fmi3String,
        fmi3Boolean,
        fmi3Boolean,
        fmi3InstanceEnvironment,
        fmi3LogMessageCallback,
        fmi3ClockUpdateCallback,
        fmi3LockPreemptionCallback,
        fmi3UnlockPreemptionCallback,
    ) -> fmi3Instance;
    fmi3FreeInstanceTYPE = fn(fmi3Instance);
    fmi3EnterInitializationModeTYPE = fn(
        fmi3Instance,
        fmi3Boolean,
        fmi3Float64,
        fmi3Float64,
        fmi3Boolean,
        fmi3Float64,
    ) -> fmi3Status;
    fmi3ExitInitializationModeTYPE = fn(fmi3Instance) -> fmi3Status;
    fmi3EnterEventModeTYPE = fn(fmi3Instance) -> fmi3Status;
    fmi3TerminateTYPE = fn(fmi3Instance) -> fmi3Status;
    fmi3ResetTYPE = fn(fmi3Instance) -> fmi3Status;
    fmi3GetFloat32TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *mut fmi3Float32, usize) -> fmi3Status;
    fmi3GetFloat64TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *mut fmi3Float64, usize) -> fmi3Status;
    fmi3GetInt8TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *mut fmi3Int8, usize) -> fmi3Status;
    fmi3GetUInt8TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *mut fmi3UInt8, usize) -> fmi3Status;
    fmi3GetInt16TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *mut fmi3Int16, usize) -> fmi3Status;
    fmi3GetUInt16TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *mut fmi3UInt16, usize) -> fmi3Status;
    fmi3GetInt32TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *mut fmi3Int32, usize) -> fmi3Status;
    fmi3GetUInt32TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *mut fmi3UInt32, usize) -> fmi3Status;
    fmi3GetInt64TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *mut fmi3Int64, usize) -> fmi3Status;
    fmi3GetUInt64TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *mut fmi3UInt64, usize) -> fmi3Status;
    fmi3GetBooleanTYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *mut fmi3Boolean, usize) -> fmi3Status;
    fmi3GetStringTYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *mut fmi3String, usize) -> fmi3Status;
    fmi3GetBinaryTYPE = fn(
        fmi3Instance,
        *const fmi3ValueReference,
        usize,
        *mut usize,
        *mut fmi3Binary,
        usize,
    ) -> fmi3Status;
    fmi3GetClockTYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *mut fmi3Clock) -> fmi3Status;
    fmi3SetFloat32TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3Float32, usize) -> fmi3Status;
    fmi3SetFloat64TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3Float64, usize) -> fmi3Status;
    fmi3SetInt8TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3Int8, usize) -> fmi3Status;
    fmi3SetUInt8TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3UInt8, usize) -> fmi3Status;
    fmi3SetInt16TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3Int16, usize) -> fmi3Status;
    fmi3SetUInt16TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3UInt16, usize) -> fmi3Status;
    fmi3SetInt32TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3Int32, usize) -> fmi3Status;
    fmi3SetUInt32TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3UInt32, usize) -> fmi3Status;
    fmi3SetInt64TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3Int64, usize) -> fmi3Status;
    fmi3SetUInt64TYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3UInt64, usize) -> fmi3Status;
    fmi3SetBooleanTYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3Boolean, usize) -> fmi3Status;
    fmi3SetStringTYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3String, usize) -> fmi3Status;
    fmi3SetBinaryTYPE = fn(
        fmi3Instance,
        *const fmi3ValueReference,
        usize,
        *const usize,
        *const fmi3Binary,
        usize,
    ) -> fmi3Status;
    fmi3SetClockTYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3Clock) -> fmi3Status;
    fmi3GetNumberOfVariableDependenciesTYPE = fn(fmi3Instance, fmi3ValueReference, *mut usize) -> fmi3Status;
    fmi3GetVariableDependenciesTYPE = fn(
        fmi3Instance,
        fmi3ValueReference,
        *mut usize,
        *mut fmi3ValueReference,
        *mut usize,
        *mut fmi3DependencyKind,
        usize,
    ) -> fmi3Status;
    fmi3GetFMUStateTYPE = fn(fmi3Instance, *mut fmi3FMUState) -> fmi3Status;
    fmi3SetFMUStateTYPE = fn(fmi3Instance, fmi3FMUState) -> fmi3Status;
    fmi3FreeFMUStateTYPE = fn(fmi3Instance, *mut fmi3FMUState) -> fmi3Status;
    fmi3SerializedFMUStateSizeTYPE = fn(fmi3Instance, fmi3FMUState, *mut usize) -> fmi3Status;
    fmi3SerializeFMUStateTYPE = fn(fmi3Instance, fmi3FMUState, *mut fmi3Byte, usize) -> fmi3Status;
    fmi3DeserializeFMUStateTYPE = fn(fmi3Instance, *const fmi3Byte, usize, *mut fmi3FMUState) -> fmi3Status;
    fmi3GetDirectionalDerivativeTYPE = fn(
        fmi3Instance,
        *const fmi3ValueReference,
        usize,
        *const fmi3ValueReference,
        usize,
        *const fmi3Float64,
        usize,
        *mut fmi3Float64,
        usize,
    ) -> fmi3Status;
    fmi3GetAdjointDerivativeTYPE = fn(
        fmi3Instance,
        *const fmi3ValueReference,
        usize,
        *const fmi3ValueReference,
        usize,
        *const fmi3Float64,
        usize,
        *mut fmi3Float64,
        usize,
    ) -> fmi3Status;
    fmi3EnterConfigurationModeTYPE = fn(fmi3Instance) -> fmi3Status;
    fmi3ExitConfigurationModeTYPE = fn(fmi3Instance) -> fmi3Status;
    fmi3GetIntervalDecimalTYPE = fn(
        fmi3Instance,
        *const fmi3ValueReference,
        usize,
        *mut fmi3Float64,
        *mut fmi3IntervalQualifier,
    ) -> fmi3Status;
    fmi3GetIntervalFractionTYPE = fn(
        fmi3Instance,
        *const fmi3ValueReference,
        usize,
        *mut fmi3UInt64,
        *mut fmi3UInt64,
        *mut fmi3IntervalQualifier,
    ) -> fmi3Status;
    fmi3GetShiftDecimalTYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *mut fmi3Float64) -> fmi3Status;
    fmi3GetShiftFractionTYPE = fn(
        fmi3Instance,
        *const fmi3ValueReference,
        usize,
        *mut fmi3UInt64,
        *mut fmi3UInt64,
    ) -> fmi3Status;
    fmi3SetIntervalDecimalTYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3Float64) -> fmi3Status;
    fmi3SetIntervalFractionTYPE = fn(
        fmi3Instance,
        *const fmi3ValueReference,
        usize,
        *const fmi3UInt64,
        *const fmi3UInt64,
    ) -> fmi3Status;
    fmi3SetShiftDecimalTYPE = fn(fmi3Instance, *const fmi3ValueReference, usize, *const fmi3Float64) -> fmi3Status;
    fmi3SetShiftFractionTYPE = fn(
        fmi3Instance,
        *const fmi3ValueReference,
        usize,
        *const fmi3UInt64,
        *const fmi3UInt64,
    ) -> fmi3Status;
    fmi3EvaluateDiscreteStatesTYPE = fn(fmi3Instance) -> fmi3Status;
    fmi3UpdateDiscreteStatesTYPE = fn(
        fmi3Instance,
        *mut fmi3Boolean,
        *mut fmi3Boolean,
        *mut fmi3Boolean,
        *mut fmi3Boolean,
        *mut fmi3Boolean,
        *mut fmi3Float64,
    ) -> fmi3Status;
    fmi3EnterContinuousTimeModeTYPE = fn(fmi3Instance) -> fmi3Status;
    fmi3CompletedIntegratorStepTYPE = fn(fmi3Instance, fmi3Boolean, *mut fmi3Boolean, *mut fmi3Boolean) -> fmi3Status;
    fmi3SetTimeTYPE = fn(fmi3Instance, fmi3Float64) -> fmi3Status;
    fmi3SetContinuousStatesTYPE = fn(fmi3Instance, *const fmi3Float64, usize) -> fmi3Status;
    fmi3GetContinuousStateDerivativesTYPE = fn(fmi3Instance, *mut fmi3Float64, usize) -> fmi3Status;
    fmi3GetEventIndicatorsTYPE = fn(fmi3Instance, *mut fmi3Float64, usize) -> fmi3Status;
    fmi3GetContinuousStatesTYPE = fn(fmi3Instance, *mut fmi3Float64, usize) -> fmi3Status;
    fmi3GetNominalsOfContinuousStatesTYPE = fn(fmi3Instance, *mut fmi3Float64, usize) -> fmi3Status;
    fmi3GetNumberOfEventIndicatorsTYPE = fn(fmi3Instance, *mut usize) -> fmi3Status;
    fmi3GetNumberOfContinuousStatesTYPE = fn(fmi3Instance, *mut usize) -> fmi3Status;
    fmi3EnterStepModeTYPE = fn(fmi3Instance) -> fmi3Status;
    fmi3GetOutputDerivativesTYPE = fn(
        fmi3Instance,
        *const fmi3ValueReference,
        usize,
        *const fmi3Int32,
        *mut fmi3Float64,
        usize,
    ) -> fmi3Status;
    fmi3DoStepTYPE = fn(
        fmi3Instance,
        fmi3Float64,
        fmi3Float64,
        fmi3Boolean,
        *mut fmi3Boolean,
        *mut fmi3Boolean,
        *mut fmi3Boolean,
        *mut fmi3Float64,
    ) -> fmi3Status;
    fmi3ActivateModelPartitionTYPE = fn(fmi3Instance, fmi3ValueReference, fmi3Float64) -> fmi3Status;
}
