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

import os
import threading
import time
from pathlib import Path
from typing import Any, Callable, Dict, Iterable, Iterator, List, Optional, Tuple, Union

import grpc

from . import _convert
from ._convert import FILTER_KINDS, FILTER_PARAMS, FILTER_SHORT, MOTORS, STRUCTURES, StepLike, filter_kind, motor_value, structure_value  # noqa: F401  # noqa: F401 - public since 0.1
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
from .connection import default_client_name, open_channel, read_token_file, wait_connected
from .errors import LeaseLost, RigError, SequenceIncomplete, Unavailable, from_rpc_error
from .lease import LEASE_METADATA, Lease
from .sequence import CUT_CODES, SequenceRun, completed, incomplete
from .telemetry import BUFFER_SAMPLES, MAX_LAG_S, TelemetryRecorder, TelemetryStream


class Rig:
    """A connection to ``tworotor serve``.

    Args:
        addr: ``HOST:PORT`` of the server.
        token: bearer token (sent as ``authorization: Bearer <token>`` on every call).
        tls: None (plaintext), True (system roots), a CA PEM path, a dict(ca=, cert=, key=) for
            mutual TLS, or ready :class:`grpc.ChannelCredentials`.
        client_name: shown in the status as the lease holder.
        heartbeat_s: heartbeat period; the server's heartbeat interval (``Lease.heartbeat_interval_ms``)
            caps it.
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
        self.client_name = client_name or default_client_name()
        self.control = control
        self.takeover = takeover
        self.timeout_s = timeout_s
        self.read_retries = int(read_retries)
        self.connect_timeout_s = connect_timeout_s
        self._channel = open_channel(addr, tls)
        self._session = session_pb2_grpc.SessionStub(self._channel)
        self._attitude = attitude_pb2_grpc.AttitudeStub(self._channel)
        self._estimator = estimator_pb2_grpc.EstimatorStub(self._channel)
        self._controller = controller_pb2_grpc.ControllerStub(self._channel)
        self._motors = motors_pb2_grpc.MotorsStub(self._channel)
        self._telemetry = telemetry_pb2_grpc.TelemetryStub(self._channel)
        self._health = self._channel.unary_unary(
            "/grpc.health.v1.Health/Check",
            request_serializer=_convert.health_request,
            response_deserializer=_convert.health_response,
        )
        self._lock = threading.RLock()
        self._lease = Lease(self._session.Heartbeat, self._metadata, heartbeat_s)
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
        state = "lease" if self.has_lease else ("lease lost" if self._lease.lost else "observer")
        return f"Rig({self.addr!r}, {state})"

    def connect(self, timeout_s: Optional[float] = None) -> None:
        """Connects; raises :class:`Unavailable` at once with the cause when the connection is
        refused (or the host unknown, or TLS fails), and after ``timeout_s`` (default
        ``connect_timeout_s``) when the server does not answer."""
        t = self.connect_timeout_s if timeout_s is None else timeout_s
        wait_connected(self._health, self.addr, t)

    def acquire(self, takeover: Optional[bool] = None) -> Dict[str, Any]:
        """Takes the control lease and starts the heartbeat thread. Raises
        :class:`FailedPrecondition` if another client holds it (unless ``takeover``)."""
        with self._lock:
            if self.has_lease:
                return {
                    "lease_id": self._lease.id,
                    "lease_timeout_ms": self._lease.timeout_ms,
                    "heartbeat_interval_ms": self._lease.interval_ms,
                }
            self._lease.stop()
            tk = self.takeover if takeover is None else takeover
            req = session_pb2.AcquireControlRequest(client_name=self.client_name, takeover=tk)
            lease = self._unary(self._session.AcquireControl, req)
            self._lease.start(lease.lease_id, lease.lease_timeout_ms, lease.heartbeat_interval_ms)
            return _convert.to_dict(lease)

    def release(self, disarm: bool = True) -> None:
        """Disarms (if asked), gives the lease back and stops the heartbeat. Errors are
        swallowed when the lease is already gone."""
        with self._lock:
            lease = self._lease.id
            if lease is None:
                self._lease.stop()
                return
            self._lease.releasing = True
            try:
                if disarm and self._lease.lost is None:
                    try:
                        self._unary(self._session.Disarm, common_pb2.Empty(), lease=True)
                    except RigError:
                        pass
                if self._lease.lost is None:
                    try:
                        self._unary(
                            self._session.ReleaseControl,
                            session_pb2.ReleaseControlRequest(lease_id=lease),
                        )
                    except RigError:
                        pass
            finally:
                self._lease.forget()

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
        return self._lease.held

    @property
    def lease_id(self) -> Optional[str]:
        return self._lease.id

    @property
    def lease_timeout_ms(self) -> int:
        return self._lease.timeout_ms

    @property
    def lease_lost(self) -> Optional[str]:
        """Why the lease was lost, or None."""
        return self._lease.lost

    @property
    def heartbeats(self) -> int:
        """Heartbeats answered so far (all streams)."""
        return self._lease.heartbeats

    # ----------------------------------------------------------------- plumbing

    def _metadata(self, lease: bool = False) -> List[Tuple[str, str]]:
        md: List[Tuple[str, str]] = []
        if self.token:
            md.append(("authorization", f"Bearer {self.token}"))
        if lease and self._lease.id is not None:
            md.append((LEASE_METADATA, self._lease.id))
        return md

    def _unary(self, method: Callable, req: Any, lease: bool = False, timeout_s: Optional[float] = None) -> Any:
        try:
            return method(req, metadata=self._metadata(lease), timeout=timeout_s or self.timeout_s)
        except grpc.RpcError as e:
            err = from_rpc_error(e)
            if isinstance(err, LeaseLost) and lease:
                self._lease.mark_lost(err.details)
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
        self._lease.check()
        return self._unary(method, req, lease=True, timeout_s=timeout_s)

    # ----------------------------------------------------------------- session

    def health(self, service: str = "") -> str:
        """grpc.health.v1 Check: 'SERVING', 'NOT_SERVING', ... (open without a token)."""
        return self._read(self._health, service)

    def status(self) -> Dict[str, Any]:
        """Rig, safety and loop status (safety as 'DISARMED', 'ARMED', 'MOTOR_TEST', 'ESTOP')."""
        return _convert.to_dict(self._read(self._session.GetStatus, common_pb2.Empty()))

    def whoami(self) -> Dict[str, Any]:
        """Who the server takes this client for (:func:`_convert.identity`)."""
        return _convert.identity(self._read(self._session.WhoAmI, common_pb2.Empty()))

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
        self._lease.check()
        if wait_settled_s:
            try:
                self.wait_until(lambda s: self.armable(s) or s["safety"] != "DISARMED", wait_settled_s)
            except TimeoutError:
                pass  # let the server say why
        return _convert.to_dict(self._command(self._session.Arm, common_pb2.Empty()))

    def disarm(self) -> Dict[str, Any]:
        """Disarms (motors to their safe state). Retried on UNAVAILABLE: it only makes the rig safer."""
        self._lease.check()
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

    def run_sequence(
        self,
        steps: Optional[Iterable[StepLike]] = None,
        paper: bool = False,
        progress_rate_hz: float = 0.0,
    ) -> Iterator[Dict[str, Any]]:
        """Runs a step sequence (armed) and yields its progress dicts (step, t_s, theta_ref_deg,
        theta_deg, theta_hat_deg, tracking_error_deg, summary, done); the last has done=True.
        ``steps``: (theta_ref_deg, hold_s) pairs or dicts; None (or paper=True) runs the paper's
        sequence (:meth:`paper_steps`). Hold times are rig seconds. If the iteration is abandoned
        before the end, the sequence is cancelled (theta_ref holds)."""
        self._lease.check()
        if steps is None:
            paper = True
        req = attitude_pb2.SequenceRequest(
            paper=paper, steps=[] if paper else _convert.steps(steps or []), progress_rate_hz=float(progress_rate_hz)
        )
        return self._sequence_iter(req)

    def _sequence_iter(self, req: attitude_pb2.SequenceRequest) -> Iterator[Dict[str, Any]]:
        call = self._attitude.RunSequence(req, metadata=self._metadata(lease=True))
        done = False
        started = False
        try:
            for msg in call:
                started = True
                d = _convert.to_dict(msg)
                done = d["done"]
                yield d
                if done:
                    return
        except grpc.RpcError as e:
            err = from_rpc_error(e)
            if started and e.code() in CUT_CODES:
                # A running sequence cut short: the server ends the stream ABORTED (e-stop,
                # safety rule, disarm, lease taken), CANCELLED (a cancel) or UNAVAILABLE (the
                # server is shutting down), naming the cause. Not a lost lease: that is refused
                # at the start, and the heartbeat finds out by itself.
                raise SequenceIncomplete(err.details, err.code) from None
            if isinstance(err, LeaseLost):
                self._lease.mark_lost(err.details)
            raise err from None
        finally:
            call.cancel()
            if not done and self.has_lease:
                try:
                    self._unary(self._attitude.CancelSequence, common_pb2.Empty(), lease=True)
                except RigError:
                    pass
        raise _StreamEnded("the sequence stream ended without its final message")

    def paper_steps(self) -> List[Tuple[float, float]]:
        """The paper's step sequence as the server runs it for ``paper=True``:
        (theta_ref_deg, hold_s) pairs (Attitude.GetPaperSteps)."""
        r = self._read(self._attitude.GetPaperSteps, common_pb2.Empty())
        return [(s.theta_ref_deg, s.hold_s) for s in r.steps]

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
        that :meth:`SequenceRun.frame` has the motor outputs too.

        Raises :class:`SequenceIncomplete` when the sequence did not run to its end (an e-stop
        or disarm from anywhere, a cancel, a broken stream): its ``details`` name the reason
        (the stream's error status, or the rig's state and latched cause), and its ``run``
        holds everything received up to the cut."""
        paper = paper or steps is None
        step_list = [] if paper else list(steps or [])
        n_steps = len(self.paper_steps()) if paper else len(step_list)
        it = self.run_sequence(step_list, paper=paper, progress_rate_hz=progress_rate_hz)
        rec = self.record_telemetry(0.0) if with_telemetry else None
        progress: List[Dict[str, Any]] = []
        cut: Optional[RigError] = None
        try:
            try:
                for p in it:
                    progress.append(p)
                    if on_progress is not None:
                        on_progress(p)
            except _StreamEnded:
                pass  # the stream ended early without a status: the rig's status says why
            except RigError as e:
                if not progress:
                    raise  # refused at the start: nothing ran
                cut = e
            if rec is not None and progress:
                rec.wait_until_t(max(p["t_s"] for p in progress), timeout_s=2.0)
        finally:
            tel = rec.stop() if rec is not None else []
        summaries = [p["summary"] for p in progress if p["summary"] is not None]
        t0 = min((p["t_s"] for p in progress if p["t_s"] > 0), default=0.0)
        t1 = max((p["t_s"] for p in progress), default=0.0)
        tel = [s for s in tel if t0 - 1e-9 <= s["t_s"] <= t1 + 1e-9]
        run = SequenceRun(progress=progress, summaries=summaries, telemetry=tel)
        if cut is None and completed(progress, n_steps):
            return run
        raise self._incomplete(run, n_steps, cut) from cut

    def _incomplete(self, run: SequenceRun, n_steps: int, cut: Optional[RigError]) -> SequenceIncomplete:
        """The error of a sequence that did not run to its end, with the rig's state now."""
        st: Optional[Dict[str, Any]] = None
        try:
            st = self.status()
        except RigError:
            pass
        return incomplete(run, n_steps, cut, st)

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
        self._lease.check()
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

    def design(self, alpha1: float, tau: Optional[float] = None, apply: bool = False, structure: Any = None, model: Any = None) -> Dict[str, Any]:
        """CRA design for alpha_1 (tau imposes tau instead of alpha_3). ``apply`` needs the lease. ``model``: a rig-model.toml
        path to design for, whose text the server checks (unset: the server's ``--model``, else Table 2)."""
        text = None if model is None else Path(model).read_text(encoding="utf-8")
        req = controller_pb2.DesignRequest(alpha1=float(alpha1), apply=bool(apply), tau=None if tau is None else float(tau), model_toml=text)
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
        self._lease.check()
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
                self._lease.mark_lost(err.details)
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
        max_lag_s: Optional[float] = MAX_LAG_S,
        buffer_samples: int = BUFFER_SAMPLES,
    ) -> TelemetryStream:
        """Telemetry samples as dicts (t_s, seq, theta_ref_deg, theta_deg, theta_hat_deg,
        y_a_deg, y_g_dps, u, u_r, u_l, filter, safety, ..., dropped, missed) at up to
        ``rate_hz`` (0: every loop sample) for ``seconds`` (wall clock) or ``max_samples``, or
        until the caller stops (or calls ``.close()``).

        The iterator keeps up by design: a thread drains the stream into a buffer, and a
        consumer more than ``max_lag_s`` (wall-clock seconds; None: no time bound) or
        ``buffer_samples`` samples behind loses the oldest samples, counted in ``missed``
        (``dropped`` counts what the server dropped). So a slow consumer sees live data and a
        stalled one does not grow memory. The server applies the same bound to what it sends
        (``SubscribeRequest.max_lag_ms``). On UNAVAILABLE it resubscribes with backoff, at most
        ``read_retries`` times in a row (``dropped`` counts per subscription)."""

        def subscribe(timeout: Optional[float]) -> Any:
            # Called once TelemetryStream has checked max_lag_s. The server holds back samples
            # older than the same bound (0: none), so that what it sends after a stall is
            # live; the drainer bounds what grpcio buffered past it.
            lag_ms = 0 if max_lag_s is None else max(1, min(600_000, round(max_lag_s * 1000)))
            req = telemetry_pb2.SubscribeRequest(rate_hz=float(rate_hz), max_lag_ms=lag_ms)
            return self._telemetry.Subscribe(req, metadata=self._metadata(), timeout=timeout)

        return TelemetryStream(
            subscribe,
            seconds=seconds,
            max_samples=max_samples,
            retries=self.read_retries if reconnect else 0,
            max_lag_s=max_lag_s,
            buffer_samples=buffer_samples,
        )

    def record_telemetry(self, rate_hz: float = 0.0) -> TelemetryRecorder:
        """Starts collecting every telemetry sample in the background; use as a context
        manager, then ``.samples`` or ``.frame()``."""
        return TelemetryRecorder(self, rate_hz).start()

    def telemetry_frame(self, seconds: float, rate_hz: float = 0.0):
        """Telemetry for ``seconds`` as a pandas DataFrame (one row per sample, columns as in
        :meth:`telemetry`)."""
        import pandas as pd

        return pd.DataFrame(list(self.telemetry(rate_hz, seconds=seconds, max_lag_s=None)))

    def record_csv(self, path: Union[str, os.PathLike], seconds: float, rate_hz: float = 0.0):
        """Writes ``seconds`` of telemetry to a CSV file; returns the DataFrame."""
        df = self.telemetry_frame(seconds, rate_hz)
        df.to_csv(path, index=False)
        return df


class _StreamEnded(SequenceIncomplete):
    """The sequence stream ended without its final message and without an error status."""


__all__ = ["Rig", "SequenceRun", "TelemetryRecorder", "TelemetryStream", "read_token_file", "LEASE_METADATA"]
