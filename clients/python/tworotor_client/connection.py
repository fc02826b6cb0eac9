"""The channel to ``tworotor serve``: credentials, the bearer token file, and connecting, which
fails at once with gRPC's own cause when the server refuses or cannot be reached."""
from __future__ import annotations

import getpass
import os
import socket
from typing import Any, Callable, Optional, Union

import grpc

from .errors import Unavailable


def default_client_name() -> str:
    try:
        user = getpass.getuser()
    except Exception:
        user = "user"
    return f"tworotor-client:{user}@{socket.gethostname()}:{os.getpid()}"


def credentials(tls: Any) -> Optional[grpc.ChannelCredentials]:
    """Channel credentials from the ``tls`` argument of :class:`~tworotor_client.Rig`."""
    if tls is None or tls is False:
        return None
    if isinstance(tls, grpc.ChannelCredentials):
        return tls
    if tls is True:
        return grpc.ssl_channel_credentials()
    if isinstance(tls, (str, os.PathLike)):
        with open(tls, "rb") as f:
            return grpc.ssl_channel_credentials(root_certificates=f.read())
    if isinstance(tls, dict):

        def rd(k: str) -> Optional[bytes]:
            p = tls.get(k)
            if p is None:
                return None
            with open(p, "rb") as f:
                return f.read()

        return grpc.ssl_channel_credentials(
            root_certificates=rd("ca"), private_key=rd("key"), certificate_chain=rd("cert")
        )
    raise TypeError("tls must be None, True, a CA file path, a dict(ca=, cert=, key=) or grpc.ChannelCredentials")


def open_channel(addr: str, tls: Any) -> grpc.Channel:
    creds = credentials(tls)
    # No transparent retries: the client decides what may be retried (read-only calls only).
    opts = [("grpc.enable_retries", 0), ("grpc.keepalive_time_ms", 10000)]
    if creds is None:
        return grpc.insecure_channel(addr, options=opts)
    return grpc.secure_channel(addr, creds, options=opts)


def read_token_file(path: Union[str, os.PathLike]) -> str:
    """The bearer token in ``path`` (surrounding whitespace removed)."""
    with open(path, "r", encoding="utf-8") as f:
        return f.read().strip()


# Codes with which a server answers: the transport works, whatever the call thought of it.
_ANSWERED = {
    grpc.StatusCode.UNIMPLEMENTED,
    grpc.StatusCode.UNAUTHENTICATED,
    grpc.StatusCode.PERMISSION_DENIED,
    grpc.StatusCode.NOT_FOUND,
}


def wait_connected(probe: Callable[..., Any], addr: str, timeout_s: float) -> None:
    """Connects by one fail-fast call of ``probe`` (the health check): a refused connection,
    an unknown host or a TLS failure comes back at once as UNAVAILABLE with gRPC's cause
    ("... Connection refused"), which is raised as :class:`Unavailable`; a server that does
    not answer within ``timeout_s`` raises :class:`Unavailable` too."""
    try:
        probe("", timeout=timeout_s, wait_for_ready=False)
    except grpc.RpcError as e:
        code = e.code()
        if code in _ANSWERED:
            return
        if code == grpc.StatusCode.DEADLINE_EXCEEDED:
            raise Unavailable(f"cannot connect to {addr}: no answer within {timeout_s:g} s") from None
        raise Unavailable(f"cannot connect to {addr}: {e.details() or code.name}") from None
