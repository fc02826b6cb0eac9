from tworotor_client._pb.tworotor.v1 import common_pb2 as _common_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from typing import ClassVar as _ClassVar, Iterable as _Iterable, Mapping as _Mapping, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Role(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    ROLE_UNSPECIFIED: _ClassVar[Role]
    OBSERVER: _ClassVar[Role]
    OPERATOR: _ClassVar[Role]
    ADMIN: _ClassVar[Role]
ROLE_UNSPECIFIED: Role
OBSERVER: Role
OPERATOR: Role
ADMIN: Role

class MethodRole(_message.Message):
    __slots__ = ("method", "role")
    METHOD_FIELD_NUMBER: _ClassVar[int]
    ROLE_FIELD_NUMBER: _ClassVar[int]
    method: str
    role: Role
    def __init__(self, method: _Optional[str] = ..., role: _Optional[_Union[Role, str]] = ...) -> None: ...

class Identity(_message.Message):
    __slots__ = ("name", "role", "credential", "peer", "methods")
    NAME_FIELD_NUMBER: _ClassVar[int]
    ROLE_FIELD_NUMBER: _ClassVar[int]
    CREDENTIAL_FIELD_NUMBER: _ClassVar[int]
    PEER_FIELD_NUMBER: _ClassVar[int]
    METHODS_FIELD_NUMBER: _ClassVar[int]
    name: str
    role: Role
    credential: str
    peer: str
    methods: _containers.RepeatedCompositeFieldContainer[MethodRole]
    def __init__(self, name: _Optional[str] = ..., role: _Optional[_Union[Role, str]] = ..., credential: _Optional[str] = ..., peer: _Optional[str] = ..., methods: _Optional[_Iterable[_Union[MethodRole, _Mapping]]] = ...) -> None: ...

class CalibrateRequest(_message.Message):
    __slots__ = ("duration_s", "write")
    DURATION_S_FIELD_NUMBER: _ClassVar[int]
    WRITE_FIELD_NUMBER: _ClassVar[int]
    duration_s: float
    write: bool
    def __init__(self, duration_s: _Optional[float] = ..., write: bool = ...) -> None: ...

class CalibrateReply(_message.Message):
    __slots__ = ("frames", "gyro_offset", "accel_offset_x", "accel_offset_z", "old_gyro_offset", "old_accel_offset_x", "old_accel_offset_z", "written_to")
    FRAMES_FIELD_NUMBER: _ClassVar[int]
    GYRO_OFFSET_FIELD_NUMBER: _ClassVar[int]
    ACCEL_OFFSET_X_FIELD_NUMBER: _ClassVar[int]
    ACCEL_OFFSET_Z_FIELD_NUMBER: _ClassVar[int]
    OLD_GYRO_OFFSET_FIELD_NUMBER: _ClassVar[int]
    OLD_ACCEL_OFFSET_X_FIELD_NUMBER: _ClassVar[int]
    OLD_ACCEL_OFFSET_Z_FIELD_NUMBER: _ClassVar[int]
    WRITTEN_TO_FIELD_NUMBER: _ClassVar[int]
    frames: int
    gyro_offset: float
    accel_offset_x: float
    accel_offset_z: float
    old_gyro_offset: float
    old_accel_offset_x: float
    old_accel_offset_z: float
    written_to: str
    def __init__(self, frames: _Optional[int] = ..., gyro_offset: _Optional[float] = ..., accel_offset_x: _Optional[float] = ..., accel_offset_z: _Optional[float] = ..., old_gyro_offset: _Optional[float] = ..., old_accel_offset_x: _Optional[float] = ..., old_accel_offset_z: _Optional[float] = ..., written_to: _Optional[str] = ...) -> None: ...

class LinkStatus(_message.Message):
    __slots__ = ("connected", "down_cause", "reconnects", "frames_tx", "frames_rx", "frames_lost", "corrupt_frames", "timeouts", "rtt_last_us", "rtt_p50_us", "rtt_max_us", "mcu_state", "firmware", "uplink_latency_us", "downlink_latency_us", "mcu_period_us", "mcu_period_jitter_us", "not_armed_frames")
    CONNECTED_FIELD_NUMBER: _ClassVar[int]
    DOWN_CAUSE_FIELD_NUMBER: _ClassVar[int]
    RECONNECTS_FIELD_NUMBER: _ClassVar[int]
    FRAMES_TX_FIELD_NUMBER: _ClassVar[int]
    FRAMES_RX_FIELD_NUMBER: _ClassVar[int]
    FRAMES_LOST_FIELD_NUMBER: _ClassVar[int]
    CORRUPT_FRAMES_FIELD_NUMBER: _ClassVar[int]
    TIMEOUTS_FIELD_NUMBER: _ClassVar[int]
    RTT_LAST_US_FIELD_NUMBER: _ClassVar[int]
    RTT_P50_US_FIELD_NUMBER: _ClassVar[int]
    RTT_MAX_US_FIELD_NUMBER: _ClassVar[int]
    MCU_STATE_FIELD_NUMBER: _ClassVar[int]
    FIRMWARE_FIELD_NUMBER: _ClassVar[int]
    UPLINK_LATENCY_US_FIELD_NUMBER: _ClassVar[int]
    DOWNLINK_LATENCY_US_FIELD_NUMBER: _ClassVar[int]
    MCU_PERIOD_US_FIELD_NUMBER: _ClassVar[int]
    MCU_PERIOD_JITTER_US_FIELD_NUMBER: _ClassVar[int]
    NOT_ARMED_FRAMES_FIELD_NUMBER: _ClassVar[int]
    connected: bool
    down_cause: str
    reconnects: int
    frames_tx: int
    frames_rx: int
    frames_lost: int
    corrupt_frames: int
    timeouts: int
    rtt_last_us: float
    rtt_p50_us: float
    rtt_max_us: float
    mcu_state: str
    firmware: str
    uplink_latency_us: float
    downlink_latency_us: float
    mcu_period_us: float
    mcu_period_jitter_us: float
    not_armed_frames: int
    def __init__(self, connected: bool = ..., down_cause: _Optional[str] = ..., reconnects: _Optional[int] = ..., frames_tx: _Optional[int] = ..., frames_rx: _Optional[int] = ..., frames_lost: _Optional[int] = ..., corrupt_frames: _Optional[int] = ..., timeouts: _Optional[int] = ..., rtt_last_us: _Optional[float] = ..., rtt_p50_us: _Optional[float] = ..., rtt_max_us: _Optional[float] = ..., mcu_state: _Optional[str] = ..., firmware: _Optional[str] = ..., uplink_latency_us: _Optional[float] = ..., downlink_latency_us: _Optional[float] = ..., mcu_period_us: _Optional[float] = ..., mcu_period_jitter_us: _Optional[float] = ..., not_armed_frames: _Optional[int] = ...) -> None: ...

class AcquireControlRequest(_message.Message):
    __slots__ = ("client_name", "takeover")
    CLIENT_NAME_FIELD_NUMBER: _ClassVar[int]
    TAKEOVER_FIELD_NUMBER: _ClassVar[int]
    client_name: str
    takeover: bool
    def __init__(self, client_name: _Optional[str] = ..., takeover: bool = ...) -> None: ...

class Lease(_message.Message):
    __slots__ = ("lease_id", "lease_timeout_ms", "heartbeat_interval_ms")
    LEASE_ID_FIELD_NUMBER: _ClassVar[int]
    LEASE_TIMEOUT_MS_FIELD_NUMBER: _ClassVar[int]
    HEARTBEAT_INTERVAL_MS_FIELD_NUMBER: _ClassVar[int]
    lease_id: str
    lease_timeout_ms: int
    heartbeat_interval_ms: int
    def __init__(self, lease_id: _Optional[str] = ..., lease_timeout_ms: _Optional[int] = ..., heartbeat_interval_ms: _Optional[int] = ...) -> None: ...

class ReleaseControlRequest(_message.Message):
    __slots__ = ("lease_id",)
    LEASE_ID_FIELD_NUMBER: _ClassVar[int]
    lease_id: str
    def __init__(self, lease_id: _Optional[str] = ...) -> None: ...

class HeartbeatRequest(_message.Message):
    __slots__ = ("lease_id",)
    LEASE_ID_FIELD_NUMBER: _ClassVar[int]
    lease_id: str
    def __init__(self, lease_id: _Optional[str] = ...) -> None: ...

class LeaseStatus(_message.Message):
    __slots__ = ("valid", "remaining_ms")
    VALID_FIELD_NUMBER: _ClassVar[int]
    REMAINING_MS_FIELD_NUMBER: _ClassVar[int]
    valid: bool
    remaining_ms: int
    def __init__(self, valid: bool = ..., remaining_ms: _Optional[int] = ...) -> None: ...

class EmergencyStopRequest(_message.Message):
    __slots__ = ("reason",)
    REASON_FIELD_NUMBER: _ClassVar[int]
    reason: str
    def __init__(self, reason: _Optional[str] = ...) -> None: ...

class Status(_message.Message):
    __slots__ = ("safety", "latched_cause", "estop_latched", "lease_holder", "rig_healthy", "rig", "time_s", "seq", "theta_ref_deg", "theta_deg", "theta_hat_deg", "estimator_settled", "loop_period_s", "overruns", "sequence_running", "envelope_deg", "realtime", "link", "late_periods", "later_estops", "last_estop_reason")
    SAFETY_FIELD_NUMBER: _ClassVar[int]
    LATCHED_CAUSE_FIELD_NUMBER: _ClassVar[int]
    ESTOP_LATCHED_FIELD_NUMBER: _ClassVar[int]
    LEASE_HOLDER_FIELD_NUMBER: _ClassVar[int]
    RIG_HEALTHY_FIELD_NUMBER: _ClassVar[int]
    RIG_FIELD_NUMBER: _ClassVar[int]
    TIME_S_FIELD_NUMBER: _ClassVar[int]
    SEQ_FIELD_NUMBER: _ClassVar[int]
    THETA_REF_DEG_FIELD_NUMBER: _ClassVar[int]
    THETA_DEG_FIELD_NUMBER: _ClassVar[int]
    THETA_HAT_DEG_FIELD_NUMBER: _ClassVar[int]
    ESTIMATOR_SETTLED_FIELD_NUMBER: _ClassVar[int]
    LOOP_PERIOD_S_FIELD_NUMBER: _ClassVar[int]
    OVERRUNS_FIELD_NUMBER: _ClassVar[int]
    SEQUENCE_RUNNING_FIELD_NUMBER: _ClassVar[int]
    ENVELOPE_DEG_FIELD_NUMBER: _ClassVar[int]
    REALTIME_FIELD_NUMBER: _ClassVar[int]
    LINK_FIELD_NUMBER: _ClassVar[int]
    LATE_PERIODS_FIELD_NUMBER: _ClassVar[int]
    LATER_ESTOPS_FIELD_NUMBER: _ClassVar[int]
    LAST_ESTOP_REASON_FIELD_NUMBER: _ClassVar[int]
    safety: _common_pb2.SafetyState
    latched_cause: str
    estop_latched: bool
    lease_holder: str
    rig_healthy: bool
    rig: str
    time_s: float
    seq: int
    theta_ref_deg: float
    theta_deg: float
    theta_hat_deg: float
    estimator_settled: bool
    loop_period_s: float
    overruns: int
    sequence_running: bool
    envelope_deg: float
    realtime: bool
    link: LinkStatus
    late_periods: int
    later_estops: int
    last_estop_reason: str
    def __init__(self, safety: _Optional[_Union[_common_pb2.SafetyState, str]] = ..., latched_cause: _Optional[str] = ..., estop_latched: bool = ..., lease_holder: _Optional[str] = ..., rig_healthy: bool = ..., rig: _Optional[str] = ..., time_s: _Optional[float] = ..., seq: _Optional[int] = ..., theta_ref_deg: _Optional[float] = ..., theta_deg: _Optional[float] = ..., theta_hat_deg: _Optional[float] = ..., estimator_settled: bool = ..., loop_period_s: _Optional[float] = ..., overruns: _Optional[int] = ..., sequence_running: bool = ..., envelope_deg: _Optional[float] = ..., realtime: bool = ..., link: _Optional[_Union[LinkStatus, _Mapping]] = ..., late_periods: _Optional[int] = ..., later_estops: _Optional[int] = ..., last_estop_reason: _Optional[str] = ...) -> None: ...
