from tworotor_client._pb.tworotor.v1 import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from typing import ClassVar as _ClassVar, Iterable as _Iterable, Mapping as _Mapping, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class PaperSteps(_message.Message):
    __slots__ = ("steps",)
    STEPS_FIELD_NUMBER: _ClassVar[int]
    steps: _containers.RepeatedCompositeFieldContainer[SequenceStep]
    def __init__(self, steps: _Optional[_Iterable[_Union[SequenceStep, _Mapping]]] = ...) -> None: ...

class SetpointRequest(_message.Message):
    __slots__ = ("theta_ref_deg", "ttl_ms")
    THETA_REF_DEG_FIELD_NUMBER: _ClassVar[int]
    TTL_MS_FIELD_NUMBER: _ClassVar[int]
    theta_ref_deg: float
    ttl_ms: int
    def __init__(self, theta_ref_deg: _Optional[float] = ..., ttl_ms: _Optional[int] = ...) -> None: ...

class SequenceStep(_message.Message):
    __slots__ = ("theta_ref_deg", "hold_s")
    THETA_REF_DEG_FIELD_NUMBER: _ClassVar[int]
    HOLD_S_FIELD_NUMBER: _ClassVar[int]
    theta_ref_deg: float
    hold_s: float
    def __init__(self, theta_ref_deg: _Optional[float] = ..., hold_s: _Optional[float] = ...) -> None: ...

class SequenceRequest(_message.Message):
    __slots__ = ("paper", "steps", "progress_rate_hz")
    PAPER_FIELD_NUMBER: _ClassVar[int]
    STEPS_FIELD_NUMBER: _ClassVar[int]
    PROGRESS_RATE_HZ_FIELD_NUMBER: _ClassVar[int]
    paper: bool
    steps: _containers.RepeatedCompositeFieldContainer[SequenceStep]
    progress_rate_hz: float
    def __init__(self, paper: bool = ..., steps: _Optional[_Iterable[_Union[SequenceStep, _Mapping]]] = ..., progress_rate_hz: _Optional[float] = ...) -> None: ...

class StepSummary(_message.Message):
    __slots__ = ("step", "from_deg", "to_deg", "overshoot_pct", "settling_time_s", "steady_state_error_deg", "iae")
    STEP_FIELD_NUMBER: _ClassVar[int]
    FROM_DEG_FIELD_NUMBER: _ClassVar[int]
    TO_DEG_FIELD_NUMBER: _ClassVar[int]
    OVERSHOOT_PCT_FIELD_NUMBER: _ClassVar[int]
    SETTLING_TIME_S_FIELD_NUMBER: _ClassVar[int]
    STEADY_STATE_ERROR_DEG_FIELD_NUMBER: _ClassVar[int]
    IAE_FIELD_NUMBER: _ClassVar[int]
    step: int
    from_deg: float
    to_deg: float
    overshoot_pct: float
    settling_time_s: float
    steady_state_error_deg: float
    iae: float
    def __init__(self, step: _Optional[int] = ..., from_deg: _Optional[float] = ..., to_deg: _Optional[float] = ..., overshoot_pct: _Optional[float] = ..., settling_time_s: _Optional[float] = ..., steady_state_error_deg: _Optional[float] = ..., iae: _Optional[float] = ...) -> None: ...

class SequenceProgress(_message.Message):
    __slots__ = ("step", "t_s", "theta_ref_deg", "theta_deg", "theta_hat_deg", "tracking_error_deg", "summary", "done")
    STEP_FIELD_NUMBER: _ClassVar[int]
    T_S_FIELD_NUMBER: _ClassVar[int]
    THETA_REF_DEG_FIELD_NUMBER: _ClassVar[int]
    THETA_DEG_FIELD_NUMBER: _ClassVar[int]
    THETA_HAT_DEG_FIELD_NUMBER: _ClassVar[int]
    TRACKING_ERROR_DEG_FIELD_NUMBER: _ClassVar[int]
    SUMMARY_FIELD_NUMBER: _ClassVar[int]
    DONE_FIELD_NUMBER: _ClassVar[int]
    step: int
    t_s: float
    theta_ref_deg: float
    theta_deg: float
    theta_hat_deg: float
    tracking_error_deg: float
    summary: StepSummary
    done: bool
    def __init__(self, step: _Optional[int] = ..., t_s: _Optional[float] = ..., theta_ref_deg: _Optional[float] = ..., theta_deg: _Optional[float] = ..., theta_hat_deg: _Optional[float] = ..., tracking_error_deg: _Optional[float] = ..., summary: _Optional[_Union[StepSummary, _Mapping]] = ..., done: bool = ...) -> None: ...
