from tworotor_client._pb.tworotor.v1 import common_pb2 as _common_pb2
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from typing import ClassVar as _ClassVar, Mapping as _Mapping, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class FollowRequest(_message.Message):
    __slots__ = ("subscribe", "credits")
    SUBSCRIBE_FIELD_NUMBER: _ClassVar[int]
    CREDITS_FIELD_NUMBER: _ClassVar[int]
    subscribe: SubscribeRequest
    credits: int
    def __init__(self, subscribe: _Optional[_Union[SubscribeRequest, _Mapping]] = ..., credits: _Optional[int] = ...) -> None: ...

class SubscribeRequest(_message.Message):
    __slots__ = ("rate_hz", "max_lag_ms")
    RATE_HZ_FIELD_NUMBER: _ClassVar[int]
    MAX_LAG_MS_FIELD_NUMBER: _ClassVar[int]
    rate_hz: float
    max_lag_ms: int
    def __init__(self, rate_hz: _Optional[float] = ..., max_lag_ms: _Optional[int] = ...) -> None: ...

class TelemetrySample(_message.Message):
    __slots__ = ("t_s", "seq", "theta_ref_deg", "theta_deg", "theta_hat_deg", "y_a_deg", "y_g_dps", "u", "u_r", "u_l", "filter", "safety", "loop_work_us", "loop_late_us", "dropped", "bias_hat_dps", "wall_time_unix_ns", "rig_healthy", "link_rtt_us", "late_periods")
    T_S_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    THETA_REF_DEG_FIELD_NUMBER: _ClassVar[int]
    THETA_DEG_FIELD_NUMBER: _ClassVar[int]
    THETA_HAT_DEG_FIELD_NUMBER: _ClassVar[int]
    Y_A_DEG_FIELD_NUMBER: _ClassVar[int]
    Y_G_DPS_FIELD_NUMBER: _ClassVar[int]
    U_FIELD_NUMBER: _ClassVar[int]
    U_R_FIELD_NUMBER: _ClassVar[int]
    U_L_FIELD_NUMBER: _ClassVar[int]
    FILTER_FIELD_NUMBER: _ClassVar[int]
    SAFETY_FIELD_NUMBER: _ClassVar[int]
    LOOP_WORK_US_FIELD_NUMBER: _ClassVar[int]
    LOOP_LATE_US_FIELD_NUMBER: _ClassVar[int]
    DROPPED_FIELD_NUMBER: _ClassVar[int]
    BIAS_HAT_DPS_FIELD_NUMBER: _ClassVar[int]
    WALL_TIME_UNIX_NS_FIELD_NUMBER: _ClassVar[int]
    RIG_HEALTHY_FIELD_NUMBER: _ClassVar[int]
    LINK_RTT_US_FIELD_NUMBER: _ClassVar[int]
    LATE_PERIODS_FIELD_NUMBER: _ClassVar[int]
    t_s: float
    seq: int
    theta_ref_deg: float
    theta_deg: float
    theta_hat_deg: float
    y_a_deg: float
    y_g_dps: float
    u: float
    u_r: float
    u_l: float
    filter: _common_pb2.FilterKind
    safety: _common_pb2.SafetyState
    loop_work_us: float
    loop_late_us: float
    dropped: int
    bias_hat_dps: float
    wall_time_unix_ns: int
    rig_healthy: bool
    link_rtt_us: float
    late_periods: int
    def __init__(self, t_s: _Optional[float] = ..., seq: _Optional[int] = ..., theta_ref_deg: _Optional[float] = ..., theta_deg: _Optional[float] = ..., theta_hat_deg: _Optional[float] = ..., y_a_deg: _Optional[float] = ..., y_g_dps: _Optional[float] = ..., u: _Optional[float] = ..., u_r: _Optional[float] = ..., u_l: _Optional[float] = ..., filter: _Optional[_Union[_common_pb2.FilterKind, str]] = ..., safety: _Optional[_Union[_common_pb2.SafetyState, str]] = ..., loop_work_us: _Optional[float] = ..., loop_late_us: _Optional[float] = ..., dropped: _Optional[int] = ..., bias_hat_dps: _Optional[float] = ..., wall_time_unix_ns: _Optional[int] = ..., rig_healthy: bool = ..., link_rtt_us: _Optional[float] = ..., late_periods: _Optional[int] = ...) -> None: ...
