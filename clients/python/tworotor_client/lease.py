"""The control lease as the client holds it: its id, the heartbeat thread that keeps it, and
the rule for a broken heartbeat stream (re-established once while the lease may still be
valid, otherwise the lease is marked lost and the next command fails locally)."""
from __future__ import annotations

import threading
import time
from typing import Any, Callable, Iterator, List, Optional, Tuple

import grpc

from ._pb.tworotor.v1 import session_pb2
from .errors import LeaseLost

LEASE_METADATA = "tworotor-lease"


class Lease:
    """The lease state of one :class:`~tworotor_client.Rig` and its heartbeat thread.

    Args:
        heartbeat: the Session.Heartbeat stream method.
        metadata: returns the call metadata (the bearer token).
        heartbeat_s: heartbeat period; the server's heartbeat interval (``Lease.heartbeat_interval_ms``,
            which it derives from its lease timeout) caps it.
    """

    def __init__(self, heartbeat: Callable, metadata: Callable[[], List[Tuple[str, str]]], heartbeat_s: float):
        self._heartbeat = heartbeat
        self._metadata = metadata
        self.heartbeat_s = float(heartbeat_s)
        self.id: Optional[str] = None
        self.timeout_ms = 0
        self.interval_ms = 0
        self.lost: Optional[str] = None
        self.releasing = False
        self.heartbeats = 0
        self._thread: Optional[threading.Thread] = None
        self._stop = threading.Event()
        self._call: Any = None
        self._last_ok = 0.0

    @property
    def held(self) -> bool:
        """True while a lease is held that is not known to be lost."""
        return self.id is not None and self.lost is None

    def start(self, lease_id: str, timeout_ms: int, interval_ms: int) -> None:
        """Takes a lease the server granted (its timeout and the heartbeat interval it asks
        for) and starts its heartbeat."""
        self.stop()
        self.id = lease_id
        self.timeout_ms = timeout_ms
        self.interval_ms = interval_ms
        self.lost = None
        self.releasing = False
        self._last_ok = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._loop, args=(lease_id, self._stop), name="tworotor-heartbeat", daemon=True
        )
        self._thread.start()

    def stop(self) -> None:
        """Stops the heartbeat (the lease id stays until :meth:`forget`)."""
        self._stop.set()
        call = self._call
        if call is not None:
            call.cancel()
        t = self._thread
        if t is not None and t.is_alive() and t is not threading.current_thread():
            t.join(timeout=2.0)
        self._thread = None
        self._call = None

    def forget(self) -> None:
        self.stop()
        self.id = None
        self.releasing = False

    def mark_lost(self, why: str) -> None:
        if self.lost is None:
            self.lost = why

    def check(self) -> None:
        """Raises :class:`LeaseLost` if the lease is known to be lost."""
        if self.lost is not None:
            raise LeaseLost(f"the control lease was lost: {self.lost}")

    def period(self) -> float:
        p = self.heartbeat_s
        if self.interval_ms:
            p = min(p, self.interval_ms / 1000.0)
        return max(p, 0.005)

    def _loop(self, lease_id: str, stop: threading.Event) -> None:
        period = self.period()
        reconnected = False
        while not stop.is_set():
            stream_done = threading.Event()

            def requests(done: threading.Event = stream_done) -> Iterator[session_pb2.HeartbeatRequest]:
                while not stop.is_set() and not done.is_set():
                    yield session_pb2.HeartbeatRequest(lease_id=lease_id)
                    stop.wait(period)

            why: Optional[str] = None
            code: Optional[grpc.StatusCode] = None
            try:
                call = self._heartbeat(requests(), metadata=self._metadata())
                self._call = call
                if stop.is_set():
                    call.cancel()
                for st in call:
                    if not st.valid:
                        why = "the server answered the heartbeat with valid = false"
                        code = grpc.StatusCode.ABORTED
                        break
                    self._last_ok = time.monotonic()
                    self.heartbeats += 1
                    reconnected = False  # a working stream earns a new reconnection
                else:
                    why = "the heartbeat stream ended"
                    code = grpc.StatusCode.UNAVAILABLE
            except grpc.RpcError as e:
                if stop.is_set() or e.code() == grpc.StatusCode.CANCELLED:
                    return
                code, why = e.code(), e.details() or e.code().name
            finally:
                stream_done.set()
            if stop.is_set() or self.releasing:
                return
            if code in (grpc.StatusCode.ABORTED, grpc.StatusCode.PERMISSION_DENIED, grpc.StatusCode.UNAUTHENTICATED):
                self.mark_lost(why or "heartbeat refused")
                return
            # The stream broke (transport, server restart, ...): re-establish it once while
            # the lease may still be valid.
            age = time.monotonic() - self._last_ok
            if reconnected or age * 1000.0 >= self.timeout_ms:
                self.mark_lost(f"heartbeat stream broke ({why}) and could not be re-established in time")
                return
            reconnected = True
