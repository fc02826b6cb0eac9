from tworotor_client._pb.tworotor.v1 import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from typing import ClassVar as _ClassVar, Iterable as _Iterable, Mapping as _Mapping, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Gains(_message.Message):
    __slots__ = ("kd", "kp", "ki", "structure")
    KD_FIELD_NUMBER: _ClassVar[int]
    KP_FIELD_NUMBER: _ClassVar[int]
    KI_FIELD_NUMBER: _ClassVar[int]
    STRUCTURE_FIELD_NUMBER: _ClassVar[int]
    kd: float
    kp: float
    ki: float
    structure: _common_pb2.Structure
    def __init__(self, kd: _Optional[float] = ..., kp: _Optional[float] = ..., ki: _Optional[float] = ..., structure: _Optional[_Union[_common_pb2.Structure, str]] = ...) -> None: ...

class DesignRequest(_message.Message):
    __slots__ = ("alpha1", "tau", "apply", "structure", "model_toml")
    ALPHA1_FIELD_NUMBER: _ClassVar[int]
    TAU_FIELD_NUMBER: _ClassVar[int]
    APPLY_FIELD_NUMBER: _ClassVar[int]
    STRUCTURE_FIELD_NUMBER: _ClassVar[int]
    MODEL_TOML_FIELD_NUMBER: _ClassVar[int]
    alpha1: float
    tau: float
    apply: bool
    structure: _common_pb2.Structure
    model_toml: str
    def __init__(self, alpha1: _Optional[float] = ..., tau: _Optional[float] = ..., apply: bool = ..., structure: _Optional[_Union[_common_pb2.Structure, str]] = ..., model_toml: _Optional[str] = ...) -> None: ...

class DesignReply(_message.Message):
    __slots__ = ("gains", "tau", "alphas", "stable", "overshoot_pi_d_pct", "overshoot_i_pd_pct", "settling_pi_d_s", "settling_i_pd_s", "poles_re", "poles_im", "applied", "model_source", "overshoot_model_pct", "overshoot_linear_pct")
    GAINS_FIELD_NUMBER: _ClassVar[int]
    TAU_FIELD_NUMBER: _ClassVar[int]
    ALPHAS_FIELD_NUMBER: _ClassVar[int]
    STABLE_FIELD_NUMBER: _ClassVar[int]
    OVERSHOOT_PI_D_PCT_FIELD_NUMBER: _ClassVar[int]
    OVERSHOOT_I_PD_PCT_FIELD_NUMBER: _ClassVar[int]
    SETTLING_PI_D_S_FIELD_NUMBER: _ClassVar[int]
    SETTLING_I_PD_S_FIELD_NUMBER: _ClassVar[int]
    POLES_RE_FIELD_NUMBER: _ClassVar[int]
    POLES_IM_FIELD_NUMBER: _ClassVar[int]
    APPLIED_FIELD_NUMBER: _ClassVar[int]
    MODEL_SOURCE_FIELD_NUMBER: _ClassVar[int]
    OVERSHOOT_MODEL_PCT_FIELD_NUMBER: _ClassVar[int]
    OVERSHOOT_LINEAR_PCT_FIELD_NUMBER: _ClassVar[int]
    gains: Gains
    tau: float
    alphas: _containers.RepeatedScalarFieldContainer[float]
    stable: bool
    overshoot_pi_d_pct: float
    overshoot_i_pd_pct: float
    settling_pi_d_s: float
    settling_i_pd_s: float
    poles_re: _containers.RepeatedScalarFieldContainer[float]
    poles_im: _containers.RepeatedScalarFieldContainer[float]
    applied: bool
    model_source: str
    overshoot_model_pct: float
    overshoot_linear_pct: float
    def __init__(self, gains: _Optional[_Union[Gains, _Mapping]] = ..., tau: _Optional[float] = ..., alphas: _Optional[_Iterable[float]] = ..., stable: bool = ..., overshoot_pi_d_pct: _Optional[float] = ..., overshoot_i_pd_pct: _Optional[float] = ..., settling_pi_d_s: _Optional[float] = ..., settling_i_pd_s: _Optional[float] = ..., poles_re: _Optional[_Iterable[float]] = ..., poles_im: _Optional[_Iterable[float]] = ..., applied: bool = ..., model_source: _Optional[str] = ..., overshoot_model_pct: _Optional[float] = ..., overshoot_linear_pct: _Optional[float] = ...) -> None: ...
