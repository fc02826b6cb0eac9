from tworotor_client._pb.tworotor.v1 import common_pb2 as _common_pb2
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class AcquireControlRequest(_message.Message):
    __slots__ = ("client_name", "takeover")
    CLIENT_NAME_FIELD_NUMBER: _ClassVar[int]
    TAKEOVER_FIELD_NUMBER: _ClassVar[int]
    client_name: str
    takeover: bool
    def __init__(self, client_name: _Optional[str] = ..., takeover: bool = ...) -> None: ...

class Lease(_message.Message):
    __slots__ = ("lease_id", "lease_timeout_ms")
    LEASE_ID_FIELD_NUMBER: _ClassVar[int]
    LEASE_TIMEOUT_MS_FIELD_NUMBER: _ClassVar[int]
    lease_id: str
    lease_timeout_ms: int
    def __init__(self, lease_id: _Optional[str] = ..., lease_timeout_ms: _Optional[int] = ...) -> None: ...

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
    __slots__ = ("safety", "latched_cause", "estop_latched", "lease_holder", "rig_healthy", "rig", "time_s", "seq", "theta_ref_deg", "theta_deg", "theta_hat_deg", "estimator_settled", "loop_period_s", "overruns", "sequence_running", "envelope_deg", "realtime")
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
    def __init__(self, safety: _Optional[_Union[_common_pb2.SafetyState, str]] = ..., latched_cause: _Optional[str] = ..., estop_latched: bool = ..., lease_holder: _Optional[str] = ..., rig_healthy: bool = ..., rig: _Optional[str] = ..., time_s: _Optional[float] = ..., seq: _Optional[int] = ..., theta_ref_deg: _Optional[float] = ..., theta_deg: _Optional[float] = ..., theta_hat_deg: _Optional[float] = ..., estimator_settled: bool = ..., loop_period_s: _Optional[float] = ..., overruns: _Optional[int] = ..., sequence_running: bool = ..., envelope_deg: _Optional[float] = ..., realtime: bool = ...) -> None: ...
