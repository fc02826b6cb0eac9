"""Typed errors: every failed call raises a :class:`RigError` carrying the gRPC status."""
from __future__ import annotations

import re
from typing import Any, Optional

import grpc


class RigError(Exception):
    """A call to the rig failed. ``code`` is the :class:`grpc.StatusCode`, ``details`` the
    server's message (which names the field and its limit for bad input)."""

    default_code = grpc.StatusCode.UNKNOWN

    def __init__(self, details: str = "", code: Optional[grpc.StatusCode] = None):
        self.code = code if code is not None else self.default_code
        self.details = details
        super().__init__(f"{self.code.name}: {details}")

    @property
    def code_name(self) -> str:
        return self.code.name


class InvalidArgument(RigError):
    """INVALID_ARGUMENT: a field is out of its range (e.g. a setpoint outside the envelope)."""

    default_code = grpc.StatusCode.INVALID_ARGUMENT


class FailedPrecondition(RigError):
    """FAILED_PRECONDITION: the rig is not in a state that allows the call (not armed, e-stop
    latched, lease held by another client, ...)."""

    default_code = grpc.StatusCode.FAILED_PRECONDITION


class LeaseHeld(FailedPrecondition):
    """FAILED_PRECONDITION: another live client holds the control lease. ``holder`` is its name,
    from the server's ``tworotor-lease-holder-bin`` trailer (not parsed from the message)."""

    def __init__(self, details: str = "", code: Optional[grpc.StatusCode] = None, holder: str = ""):
        super().__init__(details, code)
        self.holder = holder


#: The trailer that marks a lease-held refusal and names the holder (crates/tworotor-server/src/error.rs).
LEASE_HOLDER_TRAILER = "tworotor-lease-holder-bin"


class PermissionDenied(RigError):
    """PERMISSION_DENIED: the call needs the control lease and this client does not hold it
    (or, as :class:`RoleDenied`, a role above the caller's)."""

    default_code = grpc.StatusCode.PERMISSION_DENIED


class RoleDenied(PermissionDenied):
    """PERMISSION_DENIED for the caller's role (not the lease): the server's message names the
    role the call needs and the caller's own ("... needs the role operator; your role is
    observer ..."), which are kept as :attr:`needed` and :attr:`role` (lower case, or None when
    the message does not name them)."""

    def __init__(self, details: str = "", code: Optional[grpc.StatusCode] = None):
        super().__init__(details, code)
        m = _ROLE_RE.search(details)
        self.needed: Optional[str] = m.group(1) if m else None
        self.role: Optional[str] = m.group(2) if m else None


#: The server's wording of a role refusal (crates/tworotor-server/src/roles.rs).
_ROLE_RE = re.compile(r"needs the role (\w+); your role is (\w+)")


class Unauthenticated(RigError):
    """UNAUTHENTICATED: missing or wrong bearer token."""

    default_code = grpc.StatusCode.UNAUTHENTICATED


class Unavailable(RigError):
    """UNAVAILABLE: the server (or its control loop) cannot be reached."""

    default_code = grpc.StatusCode.UNAVAILABLE


class LeaseLost(RigError):
    """ABORTED: the control lease expired, was taken over or released. Acquire it again."""

    default_code = grpc.StatusCode.ABORTED


class SequenceIncomplete(RigError):
    """A step sequence ended before its last step's summary: cut by an e-stop, a disarm, a
    cancel or a broken stream. ``code`` is the stream's error status (ABORTED when the stream
    ended cleanly without completing), ``details`` says why, and ``run`` holds everything
    received up to the cut (a :class:`~tworotor_client.SequenceRun`, or None)."""

    default_code = grpc.StatusCode.ABORTED

    def __init__(self, details: str = "", code: Optional[grpc.StatusCode] = None, run: Any = None):
        super().__init__(details, code)
        self.run = run


_BY_CODE = {
    grpc.StatusCode.INVALID_ARGUMENT: InvalidArgument,
    grpc.StatusCode.FAILED_PRECONDITION: FailedPrecondition,
    grpc.StatusCode.PERMISSION_DENIED: PermissionDenied,
    grpc.StatusCode.UNAUTHENTICATED: Unauthenticated,
    grpc.StatusCode.UNAVAILABLE: Unavailable,
    grpc.StatusCode.ABORTED: LeaseLost,
}


def from_rpc_error(e: grpc.RpcError) -> RigError:
    """The typed error for a :class:`grpc.RpcError`."""
    try:
        code = e.code()
        details = e.details() or ""
    except Exception:  # not a call object
        code, details = grpc.StatusCode.UNKNOWN, str(e)
    if code == grpc.StatusCode.FAILED_PRECONDITION:
        try:
            trailers = e.trailing_metadata() or ()
        except Exception:
            trailers = ()
        for k, v in trailers:
            if k == LEASE_HOLDER_TRAILER:
                holder = v.decode("utf-8", "replace") if isinstance(v, bytes) else str(v)
                return LeaseHeld(details, code, holder=holder)
    if code == grpc.StatusCode.PERMISSION_DENIED and "role" in details:
        return RoleDenied(details, code)
    cls = _BY_CODE.get(code, RigError)
    return cls(details, code)


__all__ = [
    "RigError",
    "InvalidArgument",
    "FailedPrecondition",
    "LeaseHeld",
    "PermissionDenied",
    "RoleDenied",
    "Unauthenticated",
    "Unavailable",
    "LeaseLost",
    "SequenceIncomplete",
    "from_rpc_error",
]
