"""The rig client: one object for the six ``tworotor.v1`` services.

    from tworotor_client import Rig

    with Rig("127.0.0.1:50051") as rig:          # acquires the lease, starts the heartbeat
        rig.arm()
        rig.setpoint(10.0)
        df = rig.telemetry_frame(seconds=2.0, rate_hz=50)
    # here the rig is disarmed and the lease released

    with Rig("127.0.0.1:50051", control=False) as obs:   # observer: no lease
        print(obs.status()["safety"])

Safety rules of the client:

* the lease lives as long as the ``with`` block (or until :meth:`Rig.close`); on the way out the
  client disarms and releases it, and stops the heartbeat;
* if the heartbeat stream breaks, the client re-establishes it once while the lease may still
  be valid (less than the lease timeout since the last answered heartbeat); otherwise it marks
  the lease lost and the next command raises :class:`LeaseLost` without reaching the server;
* read-only calls (status, filter/gains/motor state, design without apply, telemetry) are
  retried with exponential backoff on UNAVAILABLE a bounded number of times; so are ``disarm``
  and ``estop``, which only make the rig safer and are idempotent. Commands that can move the
  rig (arm, setpoint, sequences, gains, filter, motor test, PWM) are never retried.
"""
from __future__ import annotations

import dataclasses
import getpass
import os
import socket
import threading
import time
from typing import Any, Callable, Dict, Iterable, Iterator, List, Optional, Sequence, Tuple, Union

import grpc

from . import _convert
from ._pb.tworotor.v1 import (
    attitude_pb2,
    attitude_pb2_grpc,
    common_pb2,
    controller_pb2,
    controller_pb2_grpc,
    estimator_pb2,
    estimator_pb2_grpc,
    motors_pb2,
    motors_pb2_grpc,
    session_pb2,
    session_pb2_grpc,
    telemetry_pb2,
    telemetry_pb2_grpc,
)
from .errors import (
    FailedPrecondition,
    InvalidArgument,
    LeaseLost,
    RigError,
    Unavailable,
    from_rpc_error,
)

LEASE_METADATA = "tworotor-lease"

FILTER_KINDS = {
    "cf": common_pb2.COMPLEMENTARY,
    "complementary": common_pb2.COMPLEMENTARY,
    "kf": common_pb2.KALMAN,
    "kalman": common_pb2.KALMAN,
    "ikf": common_pb2.INDIRECT_KALMAN,
    "indirect_kalman": common_pb2.INDIRECT_KALMAN,
    "bkf": common_pb2.BIAS_KALMAN,
    "bias_kalman": common_pb2.BIAS_KALMAN,
}
FILTER_SHORT = {
    common_pb2.COMPLEMENTARY: "cf",
    common_pb2.KALMAN: "kf",
    common_pb2.INDIRECT_KALMAN: "ikf",
    common_pb2.BIAS_KALMAN: "bkf",
}
FILTER_PARAMS = ("a_c", "q", "r_a", "r_g", "q_bias")
STRUCTURES = {
    "pi-d": common_pb2.PI_D,
    "pi_d": common_pb2.PI_D,
    "fig4": common_pb2.PI_D,
    "i-pd": common_pb2.I_PD,
    "i_pd": common_pb2.I_PD,
}
MOTORS = {"right": motors_pb2.RIGHT, "r": motors_pb2.RIGHT, "left": motors_pb2.LEFT, "l": motors_pb2.LEFT}

StepLike = Union[Tuple[float, float], Dict[str, float], "attitude_pb2.SequenceStep"]


def _enum(value: Any, table: Dict[str, int], enum_type: Any, what: str) -> int:
    """An enum value from a short name, the proto name, or the number."""
    if isinstance(value, bool):
        raise InvalidArgument(f"{what} = {value!r}: not a valid value")
    if isinstance(value, int):
        return value
    s = str(value).strip()
    if s.lower() in table:
        return table[s.lower()]
    try:
        return enum_type.Value(s.upper().replace("-", "_"))
    except ValueError:
        names = sorted({k for k in table if "_" not in k})
        raise InvalidArgument(f"{what} = {value!r}: must be one of {', '.join(names)}") from None


def filter_kind(value: Any) -> int:
    return _enum(value, FILTER_KINDS, common_pb2.FilterKind, "filter kind")


def structure_value(value: Any) -> int:
    return _enum(value, STRUCTURES, common_pb2.Structure, "structure")


def motor_value(value: Any) -> int:
    return _enum(value, MOTORS, motors_pb2.Motor, "motor")


def _default_client_name() -> str:
    try:
        user = getpass.getuser()
    except Exception:
        user = "user"
    return f"tworotor-client:{user}@{socket.gethostname()}:{os.getpid()}"


def _credentials(tls: Any) -> Optional[grpc.ChannelCredentials]:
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


def read_token_file(path: Union[str, os.PathLike]) -> str:
    """The bearer token in ``path`` (surrounding whitespace removed)."""
    with open(path, "r", encoding="utf-8") as f:
        return f.read().strip()


@dataclasses.dataclass
class SequenceRun:
    """Everything a sequence produced (see :meth:`Rig.sequence`)."""

    progress: List[Dict[str, Any]]
    summaries: List[Dict[str, Any]]
    telemetry: List[Dict[str, Any]]

    def frame(self):
        """The run as a DataFrame: one row per loop sample with columns t, step, theta_ref,
        theta, theta_hat, tracking_error and, joined from the telemetry by rig time, u, u_R,
        u_L, y_a, y_g, bias_hat (NaN where the telemetry lost the sample)."""
        import pandas as pd

        rows = [
            p
            for p in self.progress
            if not (p["done"] and p["t_s"] == 0.0 and p["summary"] is None)  # end markers
        ]
        prog = pd.DataFrame(
            {
                "t": [p["t_s"] for p in rows],
                "step": [p["step"] for p in rows],
                "theta_ref": [p["theta_ref_deg"] for p in rows],
                "theta": [p["theta_deg"] for p in rows],
                "theta_hat": [p["theta_hat_deg"] for p in rows],
                "tracking_error": [p["tracking_error_deg"] for p in rows],
            }
        )
        # A step's summary comes with the first sample of the next step, which is then sent
        # again as progress: keep one row per instant (the later, which has the new step).
        prog = prog.drop_duplicates(subset="t", keep="last").sort_values("t").reset_index(drop=True)
        cols = ["u", "u_R", "u_L", "y_a", "y_g", "bias_hat"]
        if not self.telemetry:
            for c in cols:
                prog[c] = float("nan")
            return prog
        tel = pd.DataFrame(
            {
                "t": [s["t_s"] for s in self.telemetry],
                "u": [s["u"] for s in self.telemetry],
                "u_R": [s["u_r"] for s in self.telemetry],
                "u_L": [s["u_l"] for s in self.telemetry],
                "y_a": [s["y_a_deg"] for s in self.telemetry],
                "y_g": [s["y_g_dps"] for s in self.telemetry],
                "bias_hat": [s["bias_hat_dps"] for s in self.telemetry],
            }
        )
        tel = tel.drop_duplicates(subset="t").sort_values("t").reset_index(drop=True)
        if len(tel) > 1:
            tol = float(tel["t"].diff().median()) / 2.0
        else:
            tol = 1e-6
        return pd.merge_asof(prog, tel, on="t", direction="nearest", tolerance=max(tol, 1e-9))

    def to_csv(self, path: Union[str, os.PathLike]):
        df = self.frame()
        df.to_csv(path, index=False)
        return df


class TelemetryRecorder:
    """Collects telemetry in a background thread (see :meth:`Rig.record_telemetry`)."""

    def __init__(self, rig: "Rig", rate_hz: float = 0.0):
        self.samples: List[Dict[str, Any]] = []
        self._rig = rig
        self._rate = rate_hz
        self._first = threading.Event()
        self._stop = threading.Event()
        self._call: Any = None
        self.error: Optional[BaseException] = None
        self._thread = threading.Thread(target=self._run, name="tworotor-telemetry", daemon=True)

    def start(self, wait_first_s: float = 5.0) -> "TelemetryRecorder":
        self._thread.start()
        if not self._first.wait(wait_first_s) and self.error is None:
            self.stop()
            raise Unavailable(f"no telemetry within {wait_first_s} s")
        if self.error is not None:
            raise self.error
        return self

    def _run(self) -> None:
        try:
            for s in self._rig.telemetry(self._rate, _call_sink=self._set_call):
                self.samples.append(s)
                self._first.set()
                if self._stop.is_set():
                    break
        except RigError as e:
            if not self._stop.is_set():
                self.error = e
        finally:
            self._first.set()

    def _set_call(self, call: Any) -> None:
        self._call = call
        if self._stop.is_set():
            call.cancel()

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
        c = self._call
        if c is not None:
            c.cancel()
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


class Rig:
    """A connection to ``tworotor serve``.

    Args:
        addr: ``HOST:PORT`` of the server.
        token: bearer token (sent as ``authorization: Bearer <token>`` on every call).
        tls: None (plaintext), True (system roots), a CA PEM path, a dict(ca=, cert=, key=) for
            mutual TLS, or ready :class:`grpc.ChannelCredentials`.
        client_name: shown in the status as the lease holder.
        heartbeat_s: heartbeat period; at most a third of the server's lease timeout is used.
        control: acquire the control lease on enter. ``control=False`` is an observer.
        takeover: take the lease from its current holder.
        timeout_s: deadline of unary calls.
        read_retries: retries of read-only calls on UNAVAILABLE (backoff 0.1 s doubling, max 2 s).
        connect_timeout_s: how long :meth:`connect` waits for the channel.
    """

    def __init__(
        self,
        addr: str = "127.0.0.1:50051",
        token: Optional[str] = None,
        tls: Any = None,
        client_name: Optional[str] = None,
        heartbeat_s: float = 0.1,
        control: bool = True,
        takeover: bool = False,
        timeout_s: float = 5.0,
        read_retries: int = 3,
        connect_timeout_s: float = 5.0,
    ):
        self.addr = addr
        self.token = token
        self.client_name = client_name or _default_client_name()
        self.heartbeat_s = float(heartbeat_s)
        self.control = control
        self.takeover = takeover
        self.timeout_s = timeout_s
        self.read_retries = int(read_retries)
        self.connect_timeout_s = connect_timeout_s
        creds = _credentials(tls)
        opts = [("grpc.enable_retries", 0), ("grpc.keepalive_time_ms", 10000)]
        if creds is None:
            self._channel = grpc.insecure_channel(addr, options=opts)
        else:
            self._channel = grpc.secure_channel(addr, creds, options=opts)
        self._session = session_pb2_grpc.SessionStub(self._channel)
        self._attitude = attitude_pb2_grpc.AttitudeStub(self._channel)
        self._estimator = estimator_pb2_grpc.EstimatorStub(self._channel)
        self._controller = controller_pb2_grpc.ControllerStub(self._channel)
        self._motors = motors_pb2_grpc.MotorsStub(self._channel)
        self._telemetry = telemetry_pb2_grpc.TelemetryStub(self._channel)
        self._health = self._channel.unary_unary(
            "/grpc.health.v1.Health/Check",
            request_serializer=_health_request,
            response_deserializer=_health_response,
        )
        self._lock = threading.RLock()
        self._lease_id: Optional[str] = None
        self._lease_timeout_ms: int = 0
        self._lost: Optional[str] = None
        self._hb_thread: Optional[threading.Thread] = None
        self._hb_stop = threading.Event()
        self._hb_call: Any = None
        self._hb_last_ok = 0.0
        self._hb_count = 0
        self._releasing = False
        self._closed = False

    # ----------------------------------------------------------------- lifecycle

    def __enter__(self) -> "Rig":
        try:
            self.connect()
            if self.control:
                self.acquire()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "lease" if self.has_lease else ("lease lost" if self._lost else "observer")
        return f"Rig({self.addr!r}, {state})"

    def connect(self, timeout_s: Optional[float] = None) -> None:
        """Waits until the channel is connected; raises :class:`Unavailable` if it is not."""
        t = self.connect_timeout_s if timeout_s is None else timeout_s
        try:
            grpc.channel_ready_future(self._channel).result(timeout=t)
        except grpc.FutureTimeoutError:
            raise Unavailable(f"cannot connect to {self.addr} within {t} s") from None

    def acquire(self, takeover: Optional[bool] = None) -> Dict[str, Any]:
        """Takes the control lease and starts the heartbeat thread. Raises
        :class:`FailedPrecondition` if another client holds it (unless ``takeover``)."""
        with self._lock:
            if self.has_lease:
                return {"lease_id": self._lease_id, "lease_timeout_ms": self._lease_timeout_ms}
            self._stop_heartbeat()
            tk = self.takeover if takeover is None else takeover
            req = session_pb2.AcquireControlRequest(client_name=self.client_name, takeover=tk)
            lease = self._unary(self._session.AcquireControl, req)
            self._lease_id = lease.lease_id
            self._lease_timeout_ms = lease.lease_timeout_ms or 300
            self._lost = None
            self._releasing = False
            self._hb_last_ok = time.monotonic()
            self._start_heartbeat()
            return _convert.to_dict(lease)

    def release(self, disarm: bool = True) -> None:
        """Disarms (if asked), gives the lease back and stops the heartbeat. Errors are
        swallowed when the lease is already gone."""
        with self._lock:
            lease = self._lease_id
            if lease is None:
                self._stop_heartbeat()
                return
            self._releasing = True
            try:
                if disarm and self._lost is None:
                    try:
                        self._unary(self._session.Disarm, common_pb2.Empty(), lease=True)
                    except RigError:
                        pass
                if self._lost is None:
                    try:
                        self._unary(
                            self._session.ReleaseControl,
                            session_pb2.ReleaseControlRequest(lease_id=lease),
                        )
                    except RigError:
                        pass
            finally:
                self._stop_heartbeat()
                self._lease_id = None
                self._releasing = False

    def close(self) -> None:
        """Disarms and releases the lease (if held), stops the heartbeat, closes the channel."""
        if self._closed:
            return
        try:
            self.release()
        finally:
            self._closed = True
            self._channel.close()

    @property
    def has_lease(self) -> bool:
        """True while this client holds a lease it has not lost (as far as it knows)."""
        return self._lease_id is not None and self._lost is None

    @property
    def lease_id(self) -> Optional[str]:
        return self._lease_id

    @property
    def lease_timeout_ms(self) -> int:
        return self._lease_timeout_ms

    @property
    def lease_lost(self) -> Optional[str]:
        """Why the lease was lost, or None."""
        return self._lost

    @property
    def heartbeats(self) -> int:
        """Heartbeats answered so far (all streams)."""
        return self._hb_count

    # ----------------------------------------------------------------- heartbeat

    def _start_heartbeat(self) -> None:
        self._hb_stop = threading.Event()
        self._hb_thread = threading.Thread(
            target=self._heartbeat_loop, args=(self._lease_id, self._hb_stop), name="tworotor-heartbeat", daemon=True
        )
        self._hb_thread.start()

    def _stop_heartbeat(self) -> None:
        self._hb_stop.set()
        call = self._hb_call
        if call is not None:
            call.cancel()
        t = self._hb_thread
        if t is not None and t.is_alive() and t is not threading.current_thread():
            t.join(timeout=2.0)
        self._hb_thread = None
        self._hb_call = None

    def _heartbeat_period(self) -> float:
        p = self.heartbeat_s
        if self._lease_timeout_ms:
            p = min(p, self._lease_timeout_ms / 1000.0 / 3.0)
        return max(p, 0.005)

    def _heartbeat_loop(self, lease_id: str, stop: threading.Event) -> None:
        period = self._heartbeat_period()
        reconnected = False
        while not stop.is_set():
            stream_done = threading.Event()

            def requests() -> Iterator[session_pb2.HeartbeatRequest]:
                while not stop.is_set() and not stream_done.is_set():
                    yield session_pb2.HeartbeatRequest(lease_id=lease_id)
                    stop.wait(period)

            why: Optional[str] = None
            code: Optional[grpc.StatusCode] = None
            try:
                call = self._session.Heartbeat(requests(), metadata=self._metadata())
                self._hb_call = call
                if stop.is_set():
                    call.cancel()
                for st in call:
                    if not st.valid:
                        why = "the server answered the heartbeat with valid = false"
                        code = grpc.StatusCode.ABORTED
                        break
                    self._hb_last_ok = time.monotonic()
                    self._hb_count += 1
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
            if stop.is_set() or self._releasing:
                return
            if code in (grpc.StatusCode.ABORTED, grpc.StatusCode.PERMISSION_DENIED, grpc.StatusCode.UNAUTHENTICATED):
                self._mark_lost(why or "heartbeat refused")
                return
            # The stream broke (transport, server restart, ...): re-establish it once while
            # the lease may still be valid.
            age = time.monotonic() - self._hb_last_ok
            if reconnected or age * 1000.0 >= self._lease_timeout_ms:
                self._mark_lost(f"heartbeat stream broke ({why}) and could not be re-established in time")
                return
            reconnected = True

    def _mark_lost(self, why: str) -> None:
        if self._lost is None:
            self._lost = why

    # ----------------------------------------------------------------- plumbing

    def _metadata(self, lease: bool = False) -> List[Tuple[str, str]]:
        md: List[Tuple[str, str]] = []
        if self.token:
            md.append(("authorization", f"Bearer {self.token}"))
        if lease and self._lease_id is not None:
            md.append((LEASE_METADATA, self._lease_id))
        return md

    def _unary(self, method: Callable, req: Any, lease: bool = False, timeout_s: Optional[float] = None) -> Any:
        try:
            return method(req, metadata=self._metadata(lease), timeout=timeout_s or self.timeout_s)
        except grpc.RpcError as e:
            err = from_rpc_error(e)
            if isinstance(err, LeaseLost) and lease:
                self._mark_lost(err.details)
            raise err from None

    def _read(self, method: Callable, req: Any, lease: bool = False) -> Any:
        """A call that changes nothing (or only makes the rig safer): retried on UNAVAILABLE."""
        delay = 0.1
        for attempt in range(self.read_retries + 1):
            try:
                return self._unary(method, req, lease=lease)
            except Unavailable:
                if attempt >= self.read_retries:
                    raise
                time.sleep(delay)
                delay = min(delay * 2.0, 2.0)
        raise AssertionError("unreachable")

    def _command(self, method: Callable, req: Any, timeout_s: Optional[float] = None) -> Any:
        """A command: carries the lease, is never retried."""
        self._check_lease()
        return self._unary(method, req, lease=True, timeout_s=timeout_s)

    def _check_lease(self) -> None:
        if self._lost is not None:
            raise LeaseLost(f"the control lease was lost: {self._lost}")

    # ----------------------------------------------------------------- session

    def health(self, service: str = "") -> str:
        """grpc.health.v1 Check: 'SERVING', 'NOT_SERVING', ... (open without a token)."""
        return self._read(self._health, service)

    def status(self) -> Dict[str, Any]:
        """Rig, safety and loop status (safety as 'DISARMED', 'ARMED', 'MOTOR_TEST', 'ESTOP')."""
        return _convert.to_dict(self._read(self._session.GetStatus, common_pb2.Empty()))

    def wait_until(self, pred: Callable[[Dict[str, Any]], bool], timeout_s: float = 5.0, poll_s: float = 0.02) -> Dict[str, Any]:
        """Polls the status until ``pred(status)``; raises TimeoutError."""
        end = time.monotonic() + timeout_s
        while True:
            st = self.status()
            if pred(st):
                return st
            if time.monotonic() >= end:
                raise TimeoutError(f"condition not met within {timeout_s} s (status: {st})")
            time.sleep(poll_s)

    def wait_settled(self, timeout_s: float = 10.0) -> Dict[str, Any]:
        """Waits until the estimator has settled (an arm precheck)."""
        return self.wait_until(lambda s: s["estimator_settled"], timeout_s)

    def armable(self, st: Optional[Dict[str, Any]] = None) -> bool:
        """Whether the prechecks that depend on the rig's motion hold: estimator settled and
        the estimate inside the envelope (e-stop and health are left to the server)."""
        st = self.status() if st is None else st
        env = st["envelope_deg"] or 30.0
        return bool(st["estimator_settled"]) and abs(st["theta_hat_deg"]) < env

    def arm(self, wait_settled_s: Optional[float] = 10.0) -> Dict[str, Any]:
        """Arms the closed loop (theta_ref starts at the current estimate). First waits (reading
        the status only) up to ``wait_settled_s`` for the estimator to settle and the angle to be
        inside the envelope; None skips that. Arm itself is sent once."""
        self._check_lease()
        if wait_settled_s:
            try:
                self.wait_until(lambda s: self.armable(s) or s["safety"] != "DISARMED", wait_settled_s)
            except TimeoutError:
                pass  # let the server say why
        return _convert.to_dict(self._command(self._session.Arm, common_pb2.Empty()))

    def disarm(self) -> Dict[str, Any]:
        """Disarms (motors to their safe state). Retried on UNAVAILABLE: it only makes the rig safer."""
        self._check_lease()
        return _convert.to_dict(self._read(self._session.Disarm, common_pb2.Empty(), lease=True))

    def estop(self, reason: str = "") -> Dict[str, Any]:
        """Latches the emergency stop (any client, no lease needed). Retried on UNAVAILABLE."""
        req = session_pb2.EmergencyStopRequest(reason=reason)
        return _convert.to_dict(self._read(self._session.EmergencyStop, req))

    def clear_estop(self) -> Dict[str, Any]:
        """Clears a latched emergency stop (lease holder, rig disarmed)."""
        return _convert.to_dict(self._command(self._session.ClearEmergencyStop, common_pb2.Empty()))

    # ----------------------------------------------------------------- attitude

    def setpoint(self, deg: float, ttl_ms: int = 0) -> None:
        """Sets theta_ref (deg, inside the envelope; armed). ``ttl_ms`` > 0: back to 0 deg after."""
        self._command(self._attitude.SetSetpoint, attitude_pb2.SetpointRequest(theta_ref_deg=float(deg), ttl_ms=int(ttl_ms)))

    @staticmethod
    def _steps(steps: Iterable[StepLike]) -> List[attitude_pb2.SequenceStep]:
        out = []
        for s in steps:
            if isinstance(s, attitude_pb2.SequenceStep):
                out.append(s)
            elif isinstance(s, dict):
                out.append(attitude_pb2.SequenceStep(theta_ref_deg=float(s["theta_ref_deg"]), hold_s=float(s["hold_s"])))
            else:
                deg, hold = s
                out.append(attitude_pb2.SequenceStep(theta_ref_deg=float(deg), hold_s=float(hold)))
        return out

    def run_sequence(
        self,
        steps: Optional[Iterable[StepLike]] = None,
        paper: bool = False,
        progress_rate_hz: float = 0.0,
    ) -> Iterator[Dict[str, Any]]:
        """Runs a step sequence (armed) and yields its progress dicts (step, t_s, theta_ref_deg,
        theta_deg, theta_hat_deg, tracking_error_deg, summary, done); the last has done=True.
        ``steps``: (theta_ref_deg, hold_s) pairs or dicts; None (or paper=True) runs the paper's
        0, -15, 0, 15, 0 deg, 10 s each. Hold times are rig seconds. If the iteration is abandoned
        before the end, the sequence is cancelled (theta_ref holds)."""
        self._check_lease()
        if steps is None:
            paper = True
        req = attitude_pb2.SequenceRequest(
            paper=paper, steps=[] if paper else self._steps(steps or []), progress_rate_hz=float(progress_rate_hz)
        )
        return self._sequence_iter(req)

    def _sequence_iter(self, req: attitude_pb2.SequenceRequest) -> Iterator[Dict[str, Any]]:
        call = self._attitude.RunSequence(req, metadata=self._metadata(lease=True))
        done = False
        try:
            for msg in call:
                d = _convert.to_dict(msg)
                done = d["done"]
                yield d
                if done:
                    return
        except grpc.RpcError as e:
            err = from_rpc_error(e)
            if isinstance(err, LeaseLost):
                self._mark_lost(err.details)
            raise err from None
        finally:
            call.cancel()
            if not done and self.has_lease:
                try:
                    self._unary(self._attitude.CancelSequence, common_pb2.Empty(), lease=True)
                except RigError:
                    pass

    def sequence(
        self,
        steps: Optional[Iterable[StepLike]] = None,
        paper: bool = False,
        progress_rate_hz: float = 0.0,
        with_telemetry: bool = True,
        on_progress: Optional[Callable[[Dict[str, Any]], None]] = None,
    ) -> SequenceRun:
        """Runs a sequence and collects it: the progress, the step summaries and (if
        ``with_telemetry``) every telemetry sample from just before the start to the end, so
        that :meth:`SequenceRun.frame` has the motor outputs too."""
        it = self.run_sequence(steps, paper=paper, progress_rate_hz=progress_rate_hz)
        rec = TelemetryRecorder(self, 0.0).start() if with_telemetry else None
        progress: List[Dict[str, Any]] = []
        try:
            for p in it:
                progress.append(p)
                if on_progress is not None:
                    on_progress(p)
            if rec is not None and progress:
                rec.wait_until_t(max(p["t_s"] for p in progress), timeout_s=2.0)
        finally:
            tel = rec.stop() if rec is not None else []
        summaries = [p["summary"] for p in progress if p["summary"] is not None]
        t0 = min((p["t_s"] for p in progress if p["t_s"] > 0), default=0.0)
        t1 = max((p["t_s"] for p in progress), default=0.0)
        tel = [s for s in tel if t0 - 1e-9 <= s["t_s"] <= t1 + 1e-9]
        return SequenceRun(progress=progress, summaries=summaries, telemetry=tel)

    def cancel_sequence(self) -> None:
        """Stops a running sequence; theta_ref holds its current value."""
        self._command(self._attitude.CancelSequence, common_pb2.Empty())

    # ----------------------------------------------------------------- estimator

    def set_filter(self, kind: Any, **params: float) -> Dict[str, Any]:
        """Switches the estimator: kind 'cf', 'kf', 'ikf', 'bkf' (or the proto name); params
        a_c, q, r_a, r_g, q_bias (unset ones keep their defaults). Bumpless while armed."""
        bad = set(params) - set(FILTER_PARAMS)
        if bad:
            raise TypeError(f"unknown filter parameter(s): {', '.join(sorted(bad))} (known: {', '.join(FILTER_PARAMS)})")
        cfg = estimator_pb2.FilterConfig(kind=filter_kind(kind), **{k: float(v) for k, v in params.items() if v is not None})
        return self._filter_dict(self._command(self._estimator.SetFilter, cfg))

    def get_filter(self) -> Dict[str, Any]:
        return self._filter_dict(self._read(self._estimator.GetFilter, common_pb2.Empty()))

    @staticmethod
    def _filter_dict(msg: Any) -> Dict[str, Any]:
        d = _convert.to_dict(msg)
        d["short"] = FILTER_SHORT.get(msg.kind, "")
        return d

    # ----------------------------------------------------------------- controller

    def set_gains(
        self,
        kp: Optional[float] = None,
        ki: Optional[float] = None,
        kd: Optional[float] = None,
        structure: Any = None,
    ) -> Dict[str, Any]:
        """Sets the gains and structure ('pi-d' = the paper's Fig. 4, 'i-pd'); those not given
        keep their current values. Bumpless."""
        self._check_lease()
        cur = None
        if kp is None or ki is None or kd is None or structure is None:
            cur = self._read(self._controller.GetGains, common_pb2.Empty())
        g = controller_pb2.Gains(
            kp=float(cur.kp if kp is None else kp),
            ki=float(cur.ki if ki is None else ki),
            kd=float(cur.kd if kd is None else kd),
            structure=cur.structure if structure is None else structure_value(structure),
        )
        return _convert.to_dict(self._command(self._controller.SetGains, g))

    def get_gains(self) -> Dict[str, Any]:
        return _convert.to_dict(self._read(self._controller.GetGains, common_pb2.Empty()))

    def design(self, alpha1: float, tau: Optional[float] = None, apply: bool = False, structure: Any = None) -> Dict[str, Any]:
        """CRA design for alpha_1 (tau imposes tau instead of alpha_3). ``apply`` needs the lease."""
        req = controller_pb2.DesignRequest(alpha1=float(alpha1), apply=bool(apply))
        if tau is not None:
            req.tau = float(tau)
        if structure is not None:
            req.structure = structure_value(structure)
        if apply:
            return _convert.to_dict(self._command(self._controller.DesignGains, req))
        return _convert.to_dict(self._read(self._controller.DesignGains, req))

    # ----------------------------------------------------------------- motors

    def motor_state(self) -> Dict[str, Any]:
        return _convert.to_dict(self._read(self._motors.GetMotorState, common_pb2.Empty()))

    def enter_test_mode(self) -> Dict[str, Any]:
        """MOTOR_TEST (lease holder, disarmed): direct PWM; motors start at their safe PWM."""
        return _convert.to_dict(self._command(self._motors.EnterTestMode, common_pb2.Empty()))

    def exit_test_mode(self) -> Dict[str, Any]:
        return _convert.to_dict(self._command(self._motors.ExitTestMode, common_pb2.Empty()))

    def set_pwm(self, motor: Any, pwm: float, ttl_ms: int = 1000) -> Dict[str, Any]:
        """One motor's PWM target in test mode (slew-limited; back to safe after ttl_ms, 1..10000)."""
        req = motors_pb2.MotorPwmRequest(motor=motor_value(motor), pwm=float(pwm), ttl_ms=int(ttl_ms))
        return _convert.to_dict(self._command(self._motors.SetMotorPwm, req))

    def iter_thrust_test(self, motor: Any, base_pwm: float, step_pwm: float, duration_s: float) -> Iterator[Dict[str, Any]]:
        """In test mode: streams every loop sample (t_s, pwm_r, pwm_l, theta_deg, y_g_dps)."""
        self._check_lease()
        req = motors_pb2.ThrustTestRequest(
            motor=motor_value(motor), base_pwm=float(base_pwm), step_pwm=float(step_pwm), duration_s=float(duration_s)
        )
        call = self._motors.RunThrustTest(req, metadata=self._metadata(lease=True))
        try:
            for msg in call:
                yield _convert.to_dict(msg)
        except grpc.RpcError as e:
            err = from_rpc_error(e)
            if isinstance(err, LeaseLost):
                self._mark_lost(err.details)
            raise err from None
        finally:
            call.cancel()

    def thrust_test(self, motor: Any, base_pwm: float, step_pwm: float, duration_s: float) -> List[Dict[str, Any]]:
        """Runs a thrust test and returns all its samples."""
        return list(self.iter_thrust_test(motor, base_pwm, step_pwm, duration_s))

    # ----------------------------------------------------------------- telemetry

    def telemetry(
        self,
        rate_hz: float = 0.0,
        seconds: Optional[float] = None,
        max_samples: Optional[int] = None,
        reconnect: bool = True,
        _call_sink: Optional[Callable[[Any], None]] = None,
    ) -> Iterator[Dict[str, Any]]:
        """Yields telemetry samples as dicts (t_s, seq, theta_ref_deg, theta_deg, theta_hat_deg,
        y_a_deg, y_g_dps, u, u_r, u_l, filter, safety, ..., dropped) at up to ``rate_hz`` (0:
        every loop sample) for ``seconds`` (wall clock) or ``max_samples``, or until the caller
        stops. On UNAVAILABLE it resubscribes with backoff, at most ``read_retries`` times in a
        row (``dropped`` counts per subscription)."""
        end = None if seconds is None else time.monotonic() + seconds
        n = 0
        failures = 0
        delay = 0.1
        req = telemetry_pb2.SubscribeRequest(rate_hz=float(rate_hz))
        while True:
            remaining = None if end is None else end - time.monotonic()
            if remaining is not None and remaining <= 0:
                return
            call = self._telemetry.Subscribe(req, metadata=self._metadata(), timeout=remaining)
            if _call_sink is not None:
                _call_sink(call)
            try:
                for msg in call:
                    failures, delay = 0, 0.1
                    yield _convert.to_dict(msg)
                    n += 1
                    if max_samples is not None and n >= max_samples:
                        return
                    if end is not None and time.monotonic() >= end:
                        return
                return  # the server ended the stream (shutdown)
            except grpc.RpcError as e:
                code = e.code()
                if code == grpc.StatusCode.DEADLINE_EXCEEDED and end is not None:
                    return
                if code == grpc.StatusCode.CANCELLED:
                    return
                if code == grpc.StatusCode.UNAVAILABLE and reconnect and failures < self.read_retries:
                    failures += 1
                    time.sleep(delay)
                    delay = min(delay * 2.0, 2.0)
                    continue
                raise from_rpc_error(e) from None
            finally:
                call.cancel()

    def record_telemetry(self, rate_hz: float = 0.0) -> TelemetryRecorder:
        """Starts collecting telemetry in the background; use as a context manager, then
        ``.samples`` or ``.frame()``."""
        return TelemetryRecorder(self, rate_hz).start()

    def telemetry_frame(self, seconds: float, rate_hz: float = 0.0):
        """Telemetry for ``seconds`` as a pandas DataFrame (one row per sample, columns as in
        :meth:`telemetry`)."""
        import pandas as pd

        return pd.DataFrame(list(self.telemetry(rate_hz, seconds=seconds)))

    def record_csv(self, path: Union[str, os.PathLike], seconds: float, rate_hz: float = 0.0):
        """Writes ``seconds`` of telemetry to a CSV file; returns the DataFrame."""
        df = self.telemetry_frame(seconds, rate_hz)
        df.to_csv(path, index=False)
        return df


# grpc.health.v1 by hand (two tiny messages, no extra dependency or descriptor registration):
# HealthCheckRequest { string service = 1; }  HealthCheckResponse { ServingStatus status = 1; }
_HEALTH = {0: "UNKNOWN", 1: "SERVING", 2: "NOT_SERVING", 3: "SERVICE_UNKNOWN"}


def _varint(n: int) -> bytes:
    out = bytearray()
    while True:
        b = n & 0x7F
        n >>= 7
        if n:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def _health_request(service: str) -> bytes:
    b = service.encode("utf-8")
    return (b"\x0a" + _varint(len(b)) + b) if b else b""


def _health_response(data: bytes) -> str:
    i, status = 0, 0
    while i < len(data):
        key = data[i]
        i += 1
        if key == 0x08:  # field 1, varint
            v, shift = 0, 0
            while True:
                c = data[i]
                i += 1
                v |= (c & 0x7F) << shift
                shift += 7
                if not c & 0x80:
                    break
            status = v
        else:
            break  # unknown field: stop (the status comes first)
    return _HEALTH.get(status, str(status))


__all__ = ["Rig", "SequenceRun", "TelemetryRecorder", "read_token_file", "LEASE_METADATA"]
