from tworotor_client._pb.tworotor.v1 import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from typing import ClassVar as _ClassVar, Iterable as _Iterable, Mapping as _Mapping, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Motor(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    MOTOR_UNSPECIFIED: _ClassVar[Motor]
    RIGHT: _ClassVar[Motor]
    LEFT: _ClassVar[Motor]
MOTOR_UNSPECIFIED: Motor
RIGHT: Motor
LEFT: Motor

class MotorState(_message.Message):
    __slots__ = ("motor", "pwm_command", "pwm_target")
    MOTOR_FIELD_NUMBER: _ClassVar[int]
    PWM_COMMAND_FIELD_NUMBER: _ClassVar[int]
    PWM_TARGET_FIELD_NUMBER: _ClassVar[int]
    motor: Motor
    pwm_command: float
    pwm_target: float
    def __init__(self, motor: _Optional[_Union[Motor, str]] = ..., pwm_command: _Optional[float] = ..., pwm_target: _Optional[float] = ...) -> None: ...

class MotorStates(_message.Message):
    __slots__ = ("motors", "safety", "slew_rate_pwm_per_s")
    MOTORS_FIELD_NUMBER: _ClassVar[int]
    SAFETY_FIELD_NUMBER: _ClassVar[int]
    SLEW_RATE_PWM_PER_S_FIELD_NUMBER: _ClassVar[int]
    motors: _containers.RepeatedCompositeFieldContainer[MotorState]
    safety: _common_pb2.SafetyState
    slew_rate_pwm_per_s: float
    def __init__(self, motors: _Optional[_Iterable[_Union[MotorState, _Mapping]]] = ..., safety: _Optional[_Union[_common_pb2.SafetyState, str]] = ..., slew_rate_pwm_per_s: _Optional[float] = ...) -> None: ...

class MotorPwmRequest(_message.Message):
    __slots__ = ("motor", "pwm", "ttl_ms")
    MOTOR_FIELD_NUMBER: _ClassVar[int]
    PWM_FIELD_NUMBER: _ClassVar[int]
    TTL_MS_FIELD_NUMBER: _ClassVar[int]
    motor: Motor
    pwm: float
    ttl_ms: int
    def __init__(self, motor: _Optional[_Union[Motor, str]] = ..., pwm: _Optional[float] = ..., ttl_ms: _Optional[int] = ...) -> None: ...

class ThrustTestRequest(_message.Message):
    __slots__ = ("motor", "base_pwm", "step_pwm", "duration_s")
    MOTOR_FIELD_NUMBER: _ClassVar[int]
    BASE_PWM_FIELD_NUMBER: _ClassVar[int]
    STEP_PWM_FIELD_NUMBER: _ClassVar[int]
    DURATION_S_FIELD_NUMBER: _ClassVar[int]
    motor: Motor
    base_pwm: float
    step_pwm: float
    duration_s: float
    def __init__(self, motor: _Optional[_Union[Motor, str]] = ..., base_pwm: _Optional[float] = ..., step_pwm: _Optional[float] = ..., duration_s: _Optional[float] = ...) -> None: ...

class ThrustSample(_message.Message):
    __slots__ = ("t_s", "pwm_r", "pwm_l", "theta_deg", "y_g_dps")
    T_S_FIELD_NUMBER: _ClassVar[int]
    PWM_R_FIELD_NUMBER: _ClassVar[int]
    PWM_L_FIELD_NUMBER: _ClassVar[int]
    THETA_DEG_FIELD_NUMBER: _ClassVar[int]
    Y_G_DPS_FIELD_NUMBER: _ClassVar[int]
    t_s: float
    pwm_r: float
    pwm_l: float
    theta_deg: float
    y_g_dps: float
    def __init__(self, t_s: _Optional[float] = ..., pwm_r: _Optional[float] = ..., pwm_l: _Optional[float] = ..., theta_deg: _Optional[float] = ..., y_g_dps: _Optional[float] = ...) -> None: ...
