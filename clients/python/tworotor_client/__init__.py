"""Python client for the tworotor gRPC control service (``tworotor serve``).

    from tworotor_client import Rig
    with Rig("127.0.0.1:50051") as rig:
        rig.arm()
        rig.setpoint(10)
"""
from .connection import read_token_file
from .errors import (
    FailedPrecondition,
    InvalidArgument,
    LeaseHeld,
    LeaseLost,
    PermissionDenied,
    RigError,
    RoleDenied,
    SequenceIncomplete,
    Unauthenticated,
    Unavailable,
)
from .rig import Rig
from .sequence import SequenceRun
from .telemetry import TelemetryRecorder, TelemetryStream

__version__ = "0.1.0"

__all__ = [
    "Rig",
    "SequenceRun",
    "TelemetryRecorder",
    "TelemetryStream",
    "read_token_file",
    "RigError",
    "InvalidArgument",
    "FailedPrecondition",
    "PermissionDenied",
    "RoleDenied",
    "Unauthenticated",
    "Unavailable",
    "LeaseHeld",
    "LeaseLost",
    "SequenceIncomplete",
    "__version__",
]
