"""Telemetry that keeps up by design: a drainer thread reads the stream as fast as the server
sends it into a bounded buffer of the newest samples, so a slow consumer sees live data (at
most ``max_lag_s`` behind) and a count of the samples it missed, and a stalled one holds at
most ``buffer_samples`` samples in memory. Also the background recorder of a sequence."""
from __future__ import annotations

import collections
import threading
import time
from typing import Any, Callable, Deque, Dict, List, Optional, Tuple

import grpc

from . import _convert
from .errors import RigError, Unavailable, from_rpc_error

#: Default bound of a consumer's lag behind the newest sample received (wall-clock seconds).
MAX_LAG_S = 0.25
#: Default bound of the samples held for a consumer that does not read.
BUFFER_SAMPLES = 4096


class _Drainer:
    """The thread's half: subscribes (and resubscribes on UNAVAILABLE), appends each sample
    with the loop's time stamp, and drops from the old end what is past the bounds. It holds no
    reference to the :class:`TelemetryStream`, so an abandoned stream is collected and stops it."""

    def __init__(
        self,
        subscribe: Callable[[Optional[float]], Any],
        end: Optional[float],
        retries: int,
        max_lag_s: Optional[float],
        capacity: int,
    ):
        self.subscribe = subscribe
        self.end = end
        self.retries = retries
        self.max_lag_s = max_lag_s
        self.buf: Deque[Tuple[float, Any]] = collections.deque()
        self.capacity = capacity
        self.cond = threading.Condition()
        self.missed = 0
        self.received = 0
        self.newest: Any = None
        self.done = False
        self.error: Optional[BaseException] = None
        self.stopping = False
        self.call: Any = None
        self.thread = threading.Thread(target=self.run, name="tworotor-telemetry-drainer", daemon=True)

    def push(self, msg: Any) -> None:
        # The loop's own clock stamps each sample: the lag is measured against the loop, also
        # when samples arrive in a burst. Arrival time only for a server that does not stamp.
        stamp = msg.wall_time_unix_ns
        now = stamp / 1e9 if stamp else time.time()
        with self.cond:
            self.received += 1
            self.newest = msg
            if len(self.buf) >= self.capacity:
                self.buf.popleft()
                self.missed += 1
            self.buf.append((now, msg))
            if self.max_lag_s is not None:
                while self.buf and now - self.buf[0][0] > self.max_lag_s:
                    self.buf.popleft()
                    self.missed += 1
            self.cond.notify()

    def run(self) -> None:
        failures, delay = 0, 0.1
        try:
            while not self.stopping:
                remaining = None if self.end is None else self.end - time.monotonic()
                if remaining is not None and remaining <= 0:
                    return
                call = self.subscribe(remaining)
                with self.cond:
                    self.call = call
                    if self.stopping:
                        call.cancel()
                try:
                    for msg in call:
                        failures, delay = 0, 0.1
                        self.push(msg)
                    return  # the server ended the stream (shutdown)
                except grpc.RpcError as e:
                    code = e.code()
                    if code == grpc.StatusCode.CANCELLED or self.stopping:
                        return
                    if code == grpc.StatusCode.DEADLINE_EXCEEDED and self.end is not None:
                        return
                    if code == grpc.StatusCode.UNAVAILABLE and failures < self.retries:
                        failures += 1
                        time.sleep(delay)
                        delay = min(delay * 2.0, 2.0)
                        continue
                    self.error = from_rpc_error(e)
                    return
                finally:
                    call.cancel()
        finally:
            with self.cond:
                self.done = True
                self.cond.notify_all()

    def stop(self) -> None:
        with self.cond:
            self.stopping = True
            call = self.call
            self.cond.notify_all()
        if call is not None:
            call.cancel()
        if self.thread.is_alive() and self.thread is not threading.current_thread():
            self.thread.join(timeout=5.0)


class TelemetryStream:
    """An iterator of telemetry samples as dicts (see :meth:`~tworotor_client.Rig.telemetry`).

    Each dict has the fields of ``TelemetrySample`` (``dropped``: samples the server dropped
    for this subscription) and ``missed``: samples this client dropped so far because the
    consumer was more than ``max_lag_s`` behind or ``buffer_samples`` samples behind. With
    every loop sample subscribed (rate 0), the seq gap between two consecutive samples minus
    one is the growth of ``dropped`` plus that of ``missed``.
    """

    def __init__(
        self,
        subscribe: Callable[[Optional[float]], Any],
        seconds: Optional[float] = None,
        max_samples: Optional[int] = None,
        retries: int = 0,
        max_lag_s: Optional[float] = MAX_LAG_S,
        buffer_samples: int = BUFFER_SAMPLES,
    ):
        if max_lag_s is not None and not max_lag_s > 0:
            raise ValueError(f"max_lag_s = {max_lag_s!r}: must be > 0 (or None for no time bound)")
        if int(buffer_samples) < 1:
            raise ValueError(f"buffer_samples = {buffer_samples!r}: must be >= 1")
        self._end = None if seconds is None else time.monotonic() + seconds
        self._max = max_samples
        self._n = 0
        self._d = _Drainer(subscribe, self._end, retries, max_lag_s, int(buffer_samples))
        self._d.thread.start()

    def __iter__(self) -> "TelemetryStream":
        return self

    def __next__(self) -> Dict[str, Any]:
        d = self._d
        if (self._max is not None and self._n >= self._max) or (self._end is not None and time.monotonic() >= self._end):
            self.close()
            raise StopIteration
        with d.cond:
            while not d.buf and not d.done:
                wait = 0.5 if self._end is None else min(0.5, self._end - time.monotonic())
                if wait <= 0:
                    break
                d.cond.wait(wait)
            if d.buf:
                _, msg = d.buf.popleft()
                missed = d.missed
            else:
                msg = None
        if msg is None:
            self.close()
            if d.error is not None:
                raise d.error
            raise StopIteration
        self._n += 1
        out = _convert.to_dict(msg)
        out["missed"] = missed
        return out

    @property
    def missed(self) -> int:
        """Samples this client dropped so far (the consumer was too far behind)."""
        return self._d.missed

    @property
    def received(self) -> int:
        """Samples received from the server so far."""
        return self._d.received

    @property
    def buffered(self) -> int:
        """Samples received and not yet consumed (at most ``buffer_samples``)."""
        return len(self._d.buf)

    @property
    def newest(self) -> Optional[Dict[str, Any]]:
        """The newest sample received (consumed or not), or None."""
        m = self._d.newest
        return None if m is None else _convert.to_dict(m)

    def close(self) -> None:
        """Cancels the subscription and stops the drainer thread."""
        self._d.stop()

    def __enter__(self) -> "TelemetryStream":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self._d.stop()
        except Exception:
            pass


class TelemetryRecorder:
    """Collects every telemetry sample in a background thread (see
    :meth:`~tworotor_client.Rig.record_telemetry`): no time bound, so nothing is dropped while
    the recorder keeps up with the stream, which it does (it only appends)."""

    def __init__(self, source: Any, rate_hz: float = 0.0):
        """``source``: a :class:`~tworotor_client.Rig`, or its ``telemetry`` method."""
        self.samples: List[Dict[str, Any]] = []
        self._open: Callable[..., TelemetryStream] = getattr(source, "telemetry", source)
        self._rate = rate_hz
        self._first = threading.Event()
        self._stop = threading.Event()
        self._stream: Optional[TelemetryStream] = None
        self.error: Optional[BaseException] = None
        self._thread = threading.Thread(target=self._run, name="tworotor-telemetry", daemon=True)

    def start(self, wait_first_s: float = 5.0) -> "TelemetryRecorder":
        self._stream = self._open(self._rate, max_lag_s=None)
        self._thread.start()
        if not self._first.wait(wait_first_s) and self.error is None:
            self.stop()
            raise Unavailable(f"no telemetry within {wait_first_s} s")
        if self.error is not None:
            raise self.error
        return self

    def _run(self) -> None:
        try:
            assert self._stream is not None
            for s in self._stream:
                self.samples.append(s)
                self._first.set()
                if self._stop.is_set():
                    break
        except RigError as e:
            if not self._stop.is_set():
                self.error = e
        finally:
            self._first.set()

    def wait_until_t(self, t: float, timeout_s: float = 2.0) -> bool:
        """Waits until a sample at rig time >= t has arrived."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if self.samples and self.samples[-1]["t_s"] >= t:
                return True
            time.sleep(0.01)
        return False

    def stop(self) -> List[Dict[str, Any]]:
        self._stop.set()
        if self._stream is not None:
            self._stream.close()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        return self.samples

    def frame(self):
        import pandas as pd

        return pd.DataFrame(self.samples)

    def __enter__(self) -> "TelemetryRecorder":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()
