"""The Rig API against a real server."""
from __future__ import annotations

import math
import signal
import time

import grpc
import pytest
from conftest import TOKEN

from tworotor_client import (
    FailedPrecondition,
    InvalidArgument,
    LeaseLost,
    PermissionDenied,
    Rig,
    RigError,
    SequenceIncomplete,
    Unauthenticated,
    Unavailable,
)
from tworotor_client.errors import from_rpc_error


def wait_for(pred, timeout=3.0, poll=0.02):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(poll)
    return pred()


# ---------------------------------------------------------------- read-only, observer


def test_observer_reads(server):
    with Rig(server.addr, control=False) as obs:
        assert not obs.has_lease
        assert obs.health() == "SERVING"
        assert obs.health("tworotor.v1.Session") == "SERVING"
        st = obs.status()
        assert st["safety"] in ("DISARMED", "ARMED", "MOTOR_TEST", "ESTOP")
        assert st["rig"] == "sim" and st["envelope_deg"] == 30.0 and st["loop_period_s"] > 0
        f = obs.get_filter()
        assert f["kind"] in ("COMPLEMENTARY", "KALMAN", "INDIRECT_KALMAN", "BIAS_KALMAN") and f["a_c"] > 0
        g = obs.get_gains()
        assert set(g) == {"kp", "ki", "kd", "structure"}
        m = obs.motor_state()
        assert [x["motor"] for x in m["motors"]] == ["RIGHT", "LEFT"] and m["slew_rate_pwm_per_s"] > 0
        d = obs.design(2.6)
        assert d["stable"] and not d["applied"] and d["alphas"][0] == pytest.approx(2.6)
        assert len(d["poles_re"]) == len(d["poles_im"]) > 0
        d2 = obs.design(2.6, tau=1.2)
        assert d2["tau"] == pytest.approx(1.2)


def test_observer_commands_are_permission_denied(server):
    with Rig(server.addr, control=False) as obs:
        for call in (obs.arm, obs.clear_estop, obs.cancel_sequence, obs.enter_test_mode, lambda: obs.setpoint(1.0),
                     lambda: obs.set_filter("kf"), lambda: obs.set_gains(kp=1.0, ki=1.0, kd=1.0, structure="pi-d"),
                     lambda: obs.design(2.6, apply=True), lambda: obs.set_pwm("right", 50, 100)):
            with pytest.raises(PermissionDenied) as e:
                call()
            assert e.value.code == grpc.StatusCode.PERMISSION_DENIED
            assert "lease" in e.value.details
        with pytest.raises(PermissionDenied):
            next(obs.run_sequence([(5, 1)]))


def test_telemetry(server, tmp_path):
    with Rig(server.addr, control=False) as obs:
        t0 = time.monotonic()
        samples = list(obs.telemetry(rate_hz=50, seconds=0.5))
        assert time.monotonic() - t0 < 1.5
        assert 10 <= len(samples) <= 40
        s = samples[-1]
        for k in ("t_s", "seq", "theta_ref_deg", "theta_deg", "theta_hat_deg", "y_a_deg", "y_g_dps", "u", "u_r", "u_l", "dropped"):
            assert k in s
        assert s["filter"] in ("COMPLEMENTARY", "KALMAN", "INDIRECT_KALMAN", "BIAS_KALMAN")
        seqs = [x["seq"] for x in samples]
        assert seqs == sorted(seqs)
        assert len(list(obs.telemetry(0, max_samples=7))) == 7
        df = obs.telemetry_frame(0.3, rate_hz=100)
        assert len(df) > 10 and {"t_s", "theta_deg", "u_r", "u_l"} <= set(df.columns)
        p = tmp_path / "tel.csv"
        df2 = obs.record_csv(p, 0.3, rate_hz=100)
        text = p.read_text().splitlines()
        assert text[0].startswith("t_s,seq,") and len(text) == len(df2) + 1
        with pytest.raises(InvalidArgument):
            list(obs.telemetry(rate_hz=-1, seconds=0.5))


# ---------------------------------------------------------------- auth


def test_auth(auth_server):
    with pytest.raises(Unauthenticated) as e:
        Rig(auth_server.addr, token="wrong", control=False).status()
    assert e.value.code == grpc.StatusCode.UNAUTHENTICATED and "token" in e.value.details
    with pytest.raises(Unauthenticated) as e:
        Rig(auth_server.addr, control=False).status()
    assert "authorization" in e.value.details
    with pytest.raises(Unauthenticated):
        with Rig(auth_server.addr, token="wrong"):
            pass
    # health is open without a token
    assert Rig(auth_server.addr, control=False).health() == "SERVING"
    with Rig(auth_server.addr, token=TOKEN) as rig:
        # The lease holder is the authenticated name (the one --token-file user is "admin"),
        # never the client_name a client chose.
        assert rig.status()["lease_holder"] == "admin" != rig.client_name
        assert rig.whoami() | {"peer": "", "methods": {}} == {"name": "admin", "role": "ADMIN", "credential": "token", "peer": "", "methods": {}}
        time.sleep(0.5)  # the heartbeat carries the token too
        assert rig.has_lease and rig.heartbeats >= 3
        rig.set_filter("cf")


# ---------------------------------------------------------------- lease


def test_lease_conflict_and_takeover(server):
    with Rig(server.addr, client_name="first") as a:
        with pytest.raises(FailedPrecondition) as e:
            Rig(server.addr, client_name="second").__enter__()
        assert "first" in e.value.details
        with Rig(server.addr, client_name="second", takeover=True) as b:
            assert b.status()["lease_holder"] == "second"
            with pytest.raises(LeaseLost) as e:
                a.set_filter("cf")
            assert e.value.code == grpc.StatusCode.ABORTED and "taken over" in e.value.details
            assert wait_for(lambda: a.lease_lost is not None)
            with pytest.raises(LeaseLost):  # now refused locally
                a.set_filter("cf")
            b.set_filter("cf")
    # a's exit must not disturb anything and both are released
    with Rig(server.addr, control=False) as obs:
        assert obs.status()["lease_holder"] == ""


def test_the_heartbeat_runs_at_the_servers_interval(server):
    # The server says how often (a quarter of its 300 ms lease timeout); the client's own
    # period only caps it, and no rule of its own decides it.
    with Rig(server.addr, heartbeat_s=1.0) as rig:
        lease = rig.acquire()
        assert lease["heartbeat_interval_ms"] == 75
        assert rig._lease.period() == pytest.approx(0.075)
    with Rig(server.addr, heartbeat_s=0.05) as rig:
        assert rig._lease.period() == pytest.approx(0.05)


def test_paper_steps_come_from_the_server(server):
    with Rig(server.addr, control=False) as obs:
        assert obs.paper_steps() == [(0.0, 10.0), (-15.0, 10.0), (0.0, 10.0), (15.0, 10.0), (0.0, 10.0)]


def test_heartbeat_keeps_the_lease(fresh_server):
    with Rig(fresh_server.addr, heartbeat_s=0.05) as rig:
        assert rig.lease_timeout_ms == 300
        time.sleep(1.0)  # > 3 lease timeouts
        assert rig.has_lease and rig.heartbeats >= 10
        assert rig.arm()["safety"] == "ARMED"
        time.sleep(0.5)
        assert rig.status()["safety"] == "ARMED"


def test_lease_release_on_exit(fresh_server):
    with Rig(fresh_server.addr, client_name="holder") as rig:
        assert rig.arm()["safety"] == "ARMED"
        rig.setpoint(5.0)
    with Rig(fresh_server.addr, control=False) as obs:
        st = obs.status()
        assert st["safety"] == "DISARMED" and st["lease_holder"] == ""
    with Rig(fresh_server.addr, takeover=False) as second:  # no takeover needed
        assert second.has_lease


CHILD = """
import sys, time
from tworotor_client import Rig
rig = Rig(sys.argv[1], client_name="doomed").__enter__()
rig.arm()
print("armed", flush=True)
time.sleep(60)
"""


def test_lease_expires_when_the_process_is_killed(fresh_server):
    import subprocess
    import sys

    p = subprocess.Popen([sys.executable, "-c", CHILD, fresh_server.addr], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().strip() == "armed", p.stderr.read()
        with Rig(fresh_server.addr, control=False) as obs:
            st = obs.status()
            assert st["safety"] == "ARMED" and st["lease_holder"] == "doomed"
            p.send_signal(signal.SIGKILL)
            p.wait(5)
            t_kill = time.monotonic()
            st = wait_for(lambda: (lambda s: s if s["safety"] == "DISARMED" else None)(obs.status()), timeout=0.3 + 0.7)
            assert st, "the rig did not disarm within the lease timeout + 0.7 s"
            assert time.monotonic() - t_kill < 1.0
            assert "lease" in st["latched_cause"]
            assert st["lease_holder"] == ""
        with Rig(fresh_server.addr, takeover=False) as again:
            assert again.has_lease
    finally:
        if p.poll() is None:
            p.kill()


def test_heartbeat_break_marks_the_lease_lost(fresh_server):
    rig = Rig(fresh_server.addr).__enter__()
    try:
        assert rig.has_lease
        fresh_server.stop()  # SIGTERM: the server ends the streams and exits
        assert wait_for(lambda: rig.lease_lost is not None, timeout=3.0)
        with pytest.raises(LeaseLost):
            rig.setpoint(1.0)
        with pytest.raises(LeaseLost):
            rig.arm()
    finally:
        t = time.monotonic()
        rig.close()
        assert time.monotonic() - t < 3.0


# ---------------------------------------------------------------- retries


def test_read_only_calls_retry_on_unavailable_commands_do_not(monkeypatch, server):
    rig = Rig(server.addr, control=False, read_retries=2)
    calls = []
    real = rig._unary

    def flaky(method, req, lease=False, timeout_s=None):
        calls.append(method)
        if len(calls) <= 2:
            raise Unavailable("transient")
        return real(method, req, lease=lease, timeout_s=timeout_s)

    monkeypatch.setattr(rig, "_unary", flaky)
    assert rig.status()["rig"] == "sim"  # two failures, then success
    assert len(calls) == 3
    calls.clear()
    with pytest.raises(Unavailable):
        rig.setpoint(1.0)  # a command: one attempt only
    assert len(calls) == 1
    calls.clear()
    monkeypatch.setattr(rig, "_unary", lambda *a, **k: (calls.append(1), (_ for _ in ()).throw(Unavailable("down")))[1])
    with pytest.raises(Unavailable):
        rig.status()
    assert len(calls) == 3  # 1 + read_retries
    rig.close()


def test_unreachable_server_is_unavailable():
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    t = time.monotonic()
    with pytest.raises(Unavailable):
        with Rig(f"127.0.0.1:{port}", connect_timeout_s=0.5):
            pass
    rig = Rig(f"127.0.0.1:{port}", read_retries=2, timeout_s=0.5)
    with pytest.raises(Unavailable):
        rig.status()
    assert time.monotonic() - t < 6


def test_error_mapping():
    class E(grpc.RpcError):
        def __init__(self, c):
            self.c = c

        def code(self):
            return self.c

        def details(self):
            return "why"

    for code, cls in [
        (grpc.StatusCode.INVALID_ARGUMENT, InvalidArgument),
        (grpc.StatusCode.FAILED_PRECONDITION, FailedPrecondition),
        (grpc.StatusCode.PERMISSION_DENIED, PermissionDenied),
        (grpc.StatusCode.UNAUTHENTICATED, Unauthenticated),
        (grpc.StatusCode.UNAVAILABLE, Unavailable),
        (grpc.StatusCode.ABORTED, LeaseLost),
        (grpc.StatusCode.INTERNAL, RigError),
    ]:
        err = from_rpc_error(E(code))
        assert type(err) is cls and err.code == code and err.details == "why"
        assert isinstance(err, RigError) and str(err) == f"{code.name}: why"


# ---------------------------------------------------------------- flying


def test_arm_disarm_estop(fresh_server):
    with Rig(fresh_server.addr) as rig:
        assert rig.arm()["safety"] == "ARMED"
        with pytest.raises(FailedPrecondition):
            rig.arm()
        assert rig.disarm()["safety"] == "DISARMED"
        st = rig.estop("test stop")
        assert st["safety"] == "ESTOP" and st["estop_latched"] and "test stop" in st["latched_cause"]
        with pytest.raises(FailedPrecondition) as e:
            rig.arm(wait_settled_s=None)
        assert "emergency stop" in e.value.details
        with pytest.raises(FailedPrecondition):
            rig.enter_test_mode()
        assert rig.clear_estop()["safety"] == "DISARMED"
        with pytest.raises(FailedPrecondition):
            rig.clear_estop()
        assert rig.arm()["safety"] == "ARMED"
    with Rig(fresh_server.addr, control=False) as obs:  # an observer may e-stop too
        assert obs.estop()["estop_latched"]


def test_setpoint(fresh_server):
    with Rig(fresh_server.addr) as rig:
        with pytest.raises(FailedPrecondition):
            rig.setpoint(5.0)  # not armed
        rig.arm()
        with pytest.raises(InvalidArgument) as e:
            rig.setpoint(100.0)
        assert e.value.code == grpc.StatusCode.INVALID_ARGUMENT and "envelope" in e.value.details
        with pytest.raises(InvalidArgument):
            rig.setpoint(float("nan"))
        with pytest.raises(InvalidArgument):
            rig.setpoint(1.0, ttl_ms=4_000_000)
        rig.setpoint(10.0)
        st = wait_for(lambda: (lambda s: s if abs(s["theta_deg"] - 10) < 2 else None)(rig.status()), timeout=2.0)
        assert st and st["theta_ref_deg"] == 10.0
        rig.setpoint(8.0, ttl_ms=200)  # the TTL runs in wall-clock time
        assert wait_for(lambda: rig.status()["theta_ref_deg"] == 8.0, timeout=0.5)  # applied next period
        assert wait_for(lambda: rig.status()["theta_ref_deg"] == 0.0, timeout=1.5)


def test_sequence_collects_a_csv(fresh_server, tmp_path):
    with Rig(fresh_server.addr) as rig:
        rig.arm()
        seen = []
        run = rig.sequence([(0.0, 0.5), (10.0, 4.0)], on_progress=seen.append)
    assert seen and seen[-1]["done"]
    df = run.frame()
    for c in ("t", "theta_ref", "theta", "theta_hat", "u_R", "u_L"):
        assert c in df.columns
    assert df["t"].is_monotonic_increasing
    assert df["t"].iloc[-1] - df["t"].iloc[0] == pytest.approx(4.5, abs=0.1)
    assert set(df["theta_ref"].round(6)) == {0.0, 10.0}
    last = df.iloc[-1]
    # 4 s after a 10 deg step the paper's loop (about 41 % overshoot, settling near 10 s) can
    # still be near its peak: theta within that band, and the estimate close to the truth.
    assert last["theta_ref"] == 10.0 and abs(last["theta"] - 10.0) < 6.0
    assert abs(last["theta_hat"] - last["theta"]) < 3.0
    assert df["u_R"].notna().mean() > 0.8 and df["u_L"].notna().mean() > 0.8
    ok = df.dropna()
    assert ((ok["u_R"] + ok["u_L"]) / 2).between(40, 60).all()  # around u_nom = 50
    assert [s["to_deg"] for s in run.summaries] == [0.0, 10.0]
    s = run.summaries[1]
    assert s["from_deg"] == 0.0 and s["overshoot_pct"] >= 0 and math.isfinite(s["iae"])
    out = run.to_csv(tmp_path / "run.csv")
    assert (tmp_path / "run.csv").read_text().startswith("t,step,theta_ref,theta,theta_hat")
    assert len(out) == len(df)


def test_sequence_errors_and_cancel(fresh_server):
    with Rig(fresh_server.addr) as rig:
        with pytest.raises(FailedPrecondition):
            next(rig.run_sequence([(5.0, 1.0)]))  # not armed
        rig.arm()
        with pytest.raises(InvalidArgument) as e:
            next(rig.run_sequence([(5.0, 0.0)]))
        assert "hold_s" in e.value.details
        with pytest.raises(InvalidArgument) as e:
            next(rig.run_sequence([(50.0, 1.0)]))
        assert "envelope" in e.value.details
        it = rig.run_sequence(paper=True, progress_rate_hz=20)
        first = next(it)
        assert first["step"] == 0 and not first["done"]
        assert rig.status()["sequence_running"]
        with pytest.raises(FailedPrecondition):
            rig.setpoint(3.0)
        rig.cancel_sequence()
        with pytest.raises(SequenceIncomplete) as e:
            list(it)
        # Cancelled by its own client: the stream ends CANCELLED, never with a `done` message.
        assert e.value.code == grpc.StatusCode.CANCELLED, e.value
        assert "cancelled by its client" in e.value.details, e.value
        assert not rig.status()["sequence_running"]
        # abandoning the iterator cancels the sequence
        it = rig.run_sequence([(5.0, 100.0)])
        next(it)
        it.close()
        assert wait_for(lambda: not rig.status()["sequence_running"], timeout=1.0)
        rig.setpoint(0.0)


def test_filter_and_gains(fresh_server):
    with Rig(fresh_server.addr) as rig:
        f = rig.set_filter("kf", q=1000.0)
        assert f["kind"] == "KALMAN" and f["short"] == "kf" and f["q"] == 1000.0
        assert rig.get_filter()["kind"] == "KALMAN"
        f = rig.set_filter("BIAS_KALMAN", q_bias=0.02)
        assert f["kind"] == "BIAS_KALMAN" and f["q_bias"] == pytest.approx(0.02)
        assert rig.set_filter("ikf")["kind"] == "INDIRECT_KALMAN"
        with pytest.raises(InvalidArgument) as e:
            rig.set_filter("cf", a_c=-1.0)
        assert "a_c" in e.value.details
        with pytest.raises(InvalidArgument):
            rig.set_filter("nope")
        with pytest.raises(TypeError):
            rig.set_filter("cf", alpha=1.0)
        assert rig.set_filter("cf", a_c=5.3)["a_c"] == 5.3
        rig.arm()  # a bumpless switch while armed
        assert rig.set_filter("kf")["kind"] == "KALMAN"
        assert rig.status()["safety"] == "ARMED"
        g0 = rig.get_gains()
        g = rig.set_gains(kp=0.5)
        assert g["kp"] == 0.5 and g["ki"] == g0["ki"] and g["kd"] == g0["kd"] and g["structure"] == g0["structure"]
        g = rig.set_gains(structure="i-pd")
        assert g["structure"] == "I_PD" and g["kp"] == 0.5
        with pytest.raises(InvalidArgument):
            rig.set_gains(kp=float("nan"))
        with pytest.raises(InvalidArgument):
            rig.set_gains(structure="pid")
        d = rig.design(2.6, apply=True)
        assert d["applied"]
        g = rig.get_gains()
        assert g["kp"] == pytest.approx(d["gains"]["kp"]) and g["structure"] == "PI_D"
        with pytest.raises(InvalidArgument):
            rig.design(float("inf"))
        d = rig.design(2.8, tau=1.0, apply=True, structure="i-pd")
        assert d["applied"] and rig.get_gains()["structure"] == "I_PD"


def test_motor_test_mode(fresh_server):
    with Rig(fresh_server.addr) as rig:
        with pytest.raises(FailedPrecondition):
            rig.set_pwm("right", 55, 500)  # not in test mode
        m = rig.enter_test_mode()
        assert m["safety"] == "MOTOR_TEST"
        m = rig.set_pwm("right", 60.0, ttl_ms=2000)
        assert m["motors"][0]["pwm_target"] == 60.0
        time.sleep(0.2)  # slew-limited: 100 %/s of rig time
        m = rig.motor_state()
        assert 0.0 < m["motors"][0]["pwm_command"] <= 60.0 and m["motors"][1]["pwm_target"] == m["motors"][1]["pwm_command"]
        with pytest.raises(InvalidArgument):
            rig.set_pwm("left", 1000.0, 100)
        with pytest.raises(InvalidArgument) as e:
            rig.set_pwm("left", 50.0, 0)
        assert "ttl_ms" in e.value.details
        with pytest.raises(InvalidArgument):
            rig.set_pwm("middle", 50.0, 100)
        rig.set_pwm("right", 60.0, ttl_ms=100)
        assert wait_for(lambda: rig.motor_state()["motors"][0]["pwm_target"] < 60.0, timeout=1.0)  # TTL ran out
        samples = rig.thrust_test("left", base_pwm=50.0, step_pwm=5.0, duration_s=0.5)
        assert len(samples) > 10 and {"t_s", "pwm_r", "pwm_l", "theta_deg", "y_g_dps"} <= set(samples[0])
        assert max(s["pwm_l"] for s in samples) == pytest.approx(55.0)
        with pytest.raises(InvalidArgument):
            rig.thrust_test("left", 50.0, 5.0, 0.0)
        assert rig.exit_test_mode()["safety"] == "DISARMED"
        with pytest.raises(FailedPrecondition):
            rig.exit_test_mode()


# ---------------------------------------------------------------- issue 15: ends, connections


def test_refused_connection_fails_at_once_with_the_cause():
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    t = time.monotonic()
    with pytest.raises(Unavailable) as e:
        with Rig(f"127.0.0.1:{port}", connect_timeout_s=5.0):
            pass
    assert time.monotonic() - t < 1.0  # not after the 5 s timeout
    assert "refused" in e.value.details.lower() and str(port) in e.value.details


def test_a_sequence_cut_by_an_estop_raises_with_the_partial_run(fresh_server):
    with Rig(fresh_server.addr) as rig, Rig(fresh_server.addr, control=False) as other:
        rig.arm()
        seen = []

        def on_progress(p):
            seen.append(p)
            if len(seen) == 100:  # 100 loop samples in: e-stop from another client
                other.estop("cut by the test")

        with pytest.raises(SequenceIncomplete) as e:
            rig.sequence([(0.0, 0.5), (8.0, 30.0)], on_progress=on_progress)
    assert "cut by the test" in e.value.details and "of 2 steps" in e.value.details
    run = e.value.run
    df = run.frame()
    assert len(df) >= 99 and df["t"].diff().dropna().max() < 1.5 * 0.0243  # every sample up to the cut
    assert df["u_R"].notna().mean() > 0.8


def test_a_sequence_cancelled_or_ended_by_a_shutdown_is_incomplete(fresh_server):
    with Rig(fresh_server.addr) as rig:
        rig.arm()

        seen = []

        def cancel_at_20(p):
            seen.append(p)
            if len(seen) == 20:
                rig.cancel_sequence()

        with pytest.raises(SequenceIncomplete) as e:
            rig.sequence([(3.0, 30.0)], on_progress=cancel_at_20)
        assert e.value.code == grpc.StatusCode.CANCELLED, e.value
        assert "cancelled by its client" in e.value.details and len(e.value.run.progress) >= 20
    s = fresh_server.make()
    rig = Rig(s.addr).__enter__()
    try:
        rig.arm()

        seen2 = []

        def stop_server(p):
            seen2.append(p)
            if len(seen2) == 20:
                s.stop()

        with pytest.raises(SequenceIncomplete) as e:
            rig.sequence([(3.0, 30.0)], on_progress=stop_server, with_telemetry=False)
        assert len(e.value.run.progress) >= 20 and "of 1 steps" in e.value.details
        assert e.value.code == grpc.StatusCode.UNAVAILABLE, e.value
        assert "the server is shutting down" in e.value.details, e.value
    finally:
        rig.close()


def test_steps_under_one_degree_have_no_overshoot(fresh_server):
    with Rig(fresh_server.addr) as rig:
        rig.arm()
        run = rig.sequence([(3.0, 2.0), (3.55, 2.0)], with_telemetry=False)
    big, small = run.summaries
    assert big["to_deg"] == 3.0 and math.isfinite(big["overshoot_pct"])
    # 0.55 deg: above the server's 0.5 deg cutoff, so the core's metrics decide (NaN under 1 deg).
    assert small["from_deg"] == 3.0 and small["to_deg"] == 3.55 and math.isnan(small["overshoot_pct"])
    assert small["settling_time_s"] < 0  # its 2 % band holds no encoder level


def test_a_sequence_stream_ending_with_an_error_status_names_it(fresh_server, monkeypatch):
    # The server ends a cut sequence's stream with a status that says why: the client raises
    # SequenceIncomplete with that code and message, and keeps the rows received.
    from tworotor_client._pb.tworotor.v1 import attitude_pb2

    class Cut(grpc.RpcError):
        def code(self):
            return grpc.StatusCode.ABORTED

        def details(self):
            return "the sequence was aborted at step 0: emergency stop: from the test"

    class Call:
        def __iter__(self):
            for k in range(5):
                yield attitude_pb2.SequenceProgress(step=0, t_s=1.0 + k * 0.0243, theta_ref_deg=2.0)
            raise Cut()

        def cancel(self):
            pass

    with Rig(fresh_server.addr) as rig:
        monkeypatch.setattr(rig._attitude, "RunSequence", lambda req, metadata=None: Call())
        with pytest.raises(SequenceIncomplete) as e:
            rig.sequence([(2.0, 1.0)], with_telemetry=False)
        assert rig.has_lease and rig.lease_lost is None  # ABORTED here is the sequence's, not the lease's
    assert e.value.code == grpc.StatusCode.ABORTED
    assert "emergency stop: from the test" in e.value.details and "after 0 of 1 steps" in e.value.details
    assert len(e.value.run.frame()) == 5
