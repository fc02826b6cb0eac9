from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from typing import ClassVar as _ClassVar

DESCRIPTOR: _descriptor.FileDescriptor

class SafetyState(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    SAFETY_STATE_UNSPECIFIED: _ClassVar[SafetyState]
    DISARMED: _ClassVar[SafetyState]
    ARMED: _ClassVar[SafetyState]
    MOTOR_TEST: _ClassVar[SafetyState]
    ESTOP: _ClassVar[SafetyState]

class FilterKind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    FILTER_KIND_UNSPECIFIED: _ClassVar[FilterKind]
    COMPLEMENTARY: _ClassVar[FilterKind]
    KALMAN: _ClassVar[FilterKind]
    INDIRECT_KALMAN: _ClassVar[FilterKind]
    BIAS_KALMAN: _ClassVar[FilterKind]

class Structure(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    STRUCTURE_UNSPECIFIED: _ClassVar[Structure]
    PI_D: _ClassVar[Structure]
    I_PD: _ClassVar[Structure]
SAFETY_STATE_UNSPECIFIED: SafetyState
DISARMED: SafetyState
ARMED: SafetyState
MOTOR_TEST: SafetyState
ESTOP: SafetyState
FILTER_KIND_UNSPECIFIED: FilterKind
COMPLEMENTARY: FilterKind
KALMAN: FilterKind
INDIRECT_KALMAN: FilterKind
BIAS_KALMAN: FilterKind
STRUCTURE_UNSPECIFIED: Structure
PI_D: Structure
I_PD: Structure

class Empty(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...
