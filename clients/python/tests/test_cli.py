"""The tworotor-client command line (in-process through main(), and as a real process)."""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import types

import pandas as pd
import pytest

from tworotor_client import Rig, cli


@pytest.fixture(autouse=True)
def _keep_sigterm():
    old = signal.getsignal(signal.SIGTERM)
    yield
    signal.signal(signal.SIGTERM, old)


def run(capsys, addr, *args):
    rc = cli.main(["--addr", addr, *args])
    out, err = capsys.readouterr()
    return rc, out, err


def error_line(err):
    lines = [ln for ln in err.splitlines() if ln.startswith("tworotor-client: error:")]
    assert len(lines) == 1, err
    return lines[0]


def test_status(capsys, server):
    rc, out, _ = run(capsys, server.addr, "status")
    assert rc == 0 and "safety" in out and "envelope_deg" in out
    rc, out, _ = run(capsys, server.addr, "--json", "status")
    assert rc == 0 and json.loads(out)["rig"] == "sim"


def test_errors_are_one_line(capsys, server, fresh_server, tmp_path):
    rc, _, err = run(capsys, fresh_server.addr, "setpoint", "100", "--hold-s", "0")
    assert rc == 1
    line = error_line(err)
    assert line.startswith("tworotor-client: error: INVALID_ARGUMENT: ") and "envelope" in line
    with Rig(server.addr, client_name="someone else"):
        rc, _, err = run(capsys, server.addr, "filter", "kf")
        assert rc == 1 and error_line(err).startswith("tworotor-client: error: FAILED_PRECONDITION: ")
    rc, _, err = run(capsys, server.addr, "--token-file", str(tmp_path / "missing"), "status")
    assert rc == 1 and "--token-file" in error_line(err)
    bad = tmp_path / "bad.csv"
    bad.write_text("theta_ref_deg,hold_s\n5,abc\n")
    rc, _, err = run(capsys, server.addr, "sequence", str(bad), "--out", str(tmp_path / "x.csv"))
    assert rc == 1 and "line 2" in error_line(err) and "INVALID_ARGUMENT" in err


def test_auth(capsys, auth_server, tmp_path):
    wrong = tmp_path / "wrong.txt"
    wrong.write_text("nope\n")
    rc, _, err = run(capsys, auth_server.addr, "--token-file", str(wrong), "status")
    assert rc == 1 and error_line(err).startswith("tworotor-client: error: UNAUTHENTICATED: ")
    rc, out, _ = run(capsys, auth_server.addr, "--token-file", auth_server.token_file, "--json", "status")
    assert rc == 0 and json.loads(out)["rig"] == "sim"


def test_arm_disarm_estop(capsys, fresh_server):
    a = fresh_server.addr
    rc, _, err = run(capsys, a, "arm", "--hold-s", "0.3")
    assert rc == 0 and "armed" in err and "disarmed" in err
    with Rig(a, control=False) as obs:
        st = obs.status()
        assert st["safety"] == "DISARMED" and st["lease_holder"] == ""
    rc, out, _ = run(capsys, a, "--json", "estop", "cli test")
    assert rc == 0 and json.loads(out)["safety"] == "ESTOP"
    rc, _, err = run(capsys, a, "arm", "--hold-s", "0")
    assert rc == 1 and "FAILED_PRECONDITION" in error_line(err)
    rc, out, _ = run(capsys, a, "--json", "clear-estop")
    assert rc == 0 and json.loads(out)["safety"] == "DISARMED"
    # disarm takes the lease over from another holder
    with Rig(a, client_name="other") as other:
        other.arm()
        rc, out, _ = run(capsys, a, "--json", "disarm")
        assert rc == 0 and json.loads(out)["safety"] == "DISARMED"
        end = time.monotonic() + 2
        while other.lease_lost is None and time.monotonic() < end:
            time.sleep(0.02)
        assert other.lease_lost is not None  # its heartbeat was refused after the takeover


def test_setpoint(capsys, fresh_server):
    rc, out, err = run(capsys, fresh_server.addr, "--json", "setpoint", "6", "--hold-s", "0.6")
    assert rc == 0, err
    r = json.loads(out)
    assert r["theta_ref_deg"] == 6.0 and abs(r["error_deg"]) < 3.0 and r["safety_after"] == "DISARMED"
    assert "setpoint 6 deg" in err
    with Rig(fresh_server.addr, control=False) as obs:
        assert obs.status()["safety"] == "DISARMED"


def test_sequence_file_csv_and_plot(capsys, fresh_server, tmp_path):
    steps = tmp_path / "steps.csv"
    steps.write_text("theta_ref_deg,hold_s\n0,0.5\n10,4\n")
    out, png = tmp_path / "run.csv", tmp_path / "run.png"
    rc, stdout, err = run(capsys, fresh_server.addr, "sequence", str(steps), "--out", str(out), "--plot", str(png))
    assert rc == 0, err
    assert "step 2/2" in err  # progress on stderr
    assert "overshoot" in stdout
    df = pd.read_csv(out)
    assert list(df.columns[:6]) == ["t", "theta_ref", "theta", "theta_hat", "u_R", "u_L"]
    last = df.iloc[-1]
    assert last["theta_ref"] == 10.0 and abs(last["theta"] - 10.0) < 5.0
    assert df["u_R"].notna().mean() > 0.8
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
    with Rig(fresh_server.addr, control=False) as obs:
        assert obs.status()["safety"] == "DISARMED"


def test_sequence_paper(capsys, fresh_server, tmp_path):
    s = fresh_server.make(time_scale=20.0)  # 50 s of rig time in 2.5 s (at 50x a 0.5 ms period is too
    # close to this shared machine's scheduling stalls, and five overruns in a row disarm)
    out = tmp_path / "paper.csv"
    rc, stdout, err = run(capsys, s.addr, "--json", "sequence", "paper", "--out", str(out))
    assert rc == 0, err
    summaries = json.loads(stdout)
    assert [x["to_deg"] for x in summaries] == [0.0, -15.0, 0.0, 15.0, 0.0]
    df = pd.read_csv(out)
    assert df["t"].iloc[-1] - df["t"].iloc[0] == pytest.approx(50.0, abs=0.2)
    assert sorted(set(df["theta_ref"])) == [-15.0, 0.0, 15.0]


def test_filter_gains_design(capsys, fresh_server):
    a = fresh_server.addr
    rc, out, _ = run(capsys, a, "--json", "filter")
    assert rc == 0 and json.loads(out)["kind"] == "COMPLEMENTARY"
    rc, out, _ = run(capsys, a, "--json", "filter", "kf", "--q", "2000", "--r-a", "3", "--r-g", "1.1")
    f = json.loads(out)
    assert rc == 0 and f["kind"] == "KALMAN" and f["q"] == 2000 and f["r_a"] == 3 and f["r_g"] == 1.1
    rc, out, _ = run(capsys, a, "--json", "filter", "bkf", "--q-bias", "0.05")
    assert rc == 0 and json.loads(out)["q_bias"] == 0.05
    rc, out, _ = run(capsys, a, "--json", "filter", "cf", "--a-c", "4.0")
    assert rc == 0 and json.loads(out)["a_c"] == 4.0
    rc, out, _ = run(capsys, a, "filter", "ikf")
    assert rc == 0 and "INDIRECT_KALMAN" in out
    rc, _, err = run(capsys, a, "filter", "--q", "3")
    assert rc == 1 and "kind" in error_line(err)
    rc, out, _ = run(capsys, a, "--json", "gains")
    g0 = json.loads(out)
    assert rc == 0 and g0["structure"] == "PI_D"
    rc, out, _ = run(capsys, a, "--json", "gains", "--kp", "0.6", "--structure", "i-pd")
    g = json.loads(out)
    assert rc == 0 and g["kp"] == 0.6 and g["ki"] == g0["ki"] and g["structure"] == "I_PD"
    rc, out, _ = run(capsys, a, "--json", "design", "--alpha1", "2.6")
    d = json.loads(out)
    assert rc == 0 and d["stable"] and not d["applied"]
    rc, out, _ = run(capsys, a, "--json", "design", "--alpha1", "2.6", "--tau", "1.1", "--apply")
    d = json.loads(out)
    assert rc == 0 and d["applied"] and d["tau"] == pytest.approx(1.1)
    rc, out, _ = run(capsys, a, "--json", "gains")
    assert json.loads(out)["kp"] == pytest.approx(d["gains"]["kp"])


def test_pwm(capsys, fresh_server):
    a = fresh_server.addr
    rc, out, _ = run(capsys, a, "--json", "pwm")
    assert rc == 0 and json.loads(out)["safety"] == "DISARMED"
    rc, out, err = run(capsys, a, "--json", "pwm", "--motor", "right", "--value", "55", "--ttl-ms", "300")
    assert rc == 0, err
    assert json.loads(out)["safety"] == "DISARMED"  # test mode left at the end
    assert "MOTOR_TEST" in err and "right" in err  # the watch line
    rc, out, _ = run(capsys, a, "--json", "pwm", "--test-mode", "enter", "--hold-s", "0.1")
    assert rc == 0 and json.loads(out)["safety"] == "DISARMED"
    rc, _, err = run(capsys, a, "pwm", "--motor", "left", "--value", "500", "--ttl-ms", "100")
    assert rc == 1 and "INVALID_ARGUMENT" in error_line(err)
    rc, _, err = run(capsys, a, "pwm", "--test-mode", "exit")
    assert rc == 1 and "FAILED_PRECONDITION" in error_line(err)


def test_telemetry_and_watch(capsys, server, tmp_path):
    out = tmp_path / "tel.csv"
    rc, _, err = run(capsys, server.addr, "telemetry", "--rate", "100", "--seconds", "1.5", "--out", str(out))
    assert rc == 0 and "wrote" in err
    df = pd.read_csv(out)
    assert len(df) > 10 and {"t_s", "theta_deg", "theta_hat_deg", "u_r", "u_l"} <= set(df.columns)
    rc, stdout, _ = run(capsys, server.addr, "telemetry", "--rate", "50", "--seconds", "1.5")
    lines = stdout.splitlines()
    assert rc == 0 and lines[0].startswith("t_s,seq,") and len(lines) > 5
    rc, stdout, _ = run(capsys, server.addr, "watch", "--seconds", "0.5", "--refresh", "10")
    assert rc == 0 and "theta_hat" in stdout and "u_R" in stdout and stdout.count("theta_ref") >= 2


def test_study_command_is_delegated(capsys, server, monkeypatch):
    seen = {}
    fake = types.ModuleType("tworotor_client.sweep")

    def add_sweep_arguments(p):
        p.add_argument("--grid", default="x")

    def sweep_main(args):
        seen["args"] = args
        return 3

    fake.add_sweep_arguments = add_sweep_arguments
    fake.sweep_main = sweep_main
    monkeypatch.setitem(sys.modules, "tworotor_client.sweep", fake)
    import tworotor_client

    monkeypatch.setattr(tworotor_client, "sweep", fake, raising=False)
    rc = cli.main(["--addr", server.addr, "sweep", "--grid", "kp=1:2:3"])
    assert rc == 3 and seen["args"].grid == "kp=1:2:3" and seen["args"].addr == server.addr


def test_help_documents_the_lease():
    p = cli.build_parser()
    text = p.format_help()
    assert "lease" in text and "--keep-armed" in text
    for c in ("status", "arm", "disarm", "estop", "setpoint", "sequence", "filter", "gains", "design", "pwm", "telemetry", "watch", "sweep"):
        assert c in text


def _exe():
    exe = shutil.which("tworotor-client", path=os.path.dirname(sys.executable))
    return [exe] if exe else [sys.executable, "-m", "tworotor_client.cli"]


def test_console_script_and_sigterm(fresh_server):
    a = fresh_server.addr
    r = subprocess.run(_exe() + ["--addr", a, "--json", "status"], capture_output=True, text=True, timeout=30)
    assert r.returncode == 0 and json.loads(r.stdout)["rig"] == "sim"
    p = subprocess.Popen(_exe() + ["--addr", a, "setpoint", "5", "--keep-armed"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        with Rig(a, control=False) as obs:
            end = time.monotonic() + 10
            while obs.status()["safety"] != "ARMED" and time.monotonic() < end:
                time.sleep(0.05)
            assert obs.status()["safety"] == "ARMED"
            p.send_signal(signal.SIGTERM)
            _, err = p.communicate(timeout=10)
            assert p.returncode == 130, err
            st = obs.status()
            assert st["safety"] == "DISARMED" and st["lease_holder"] == "" and st["latched_cause"] == ""
    finally:
        if p.poll() is None:
            p.kill()


# ---------------------------------------------------------------- issue 15


def run_cut_sequence(capsys, server, tmp_path, cut_it):
    """Runs `sequence` (0 deg for 0.5 s, then 8 deg for 30 s) and calls `cut_it()` 0.3 s into the
    second step, from another thread; returns (rc, stdout, stderr, the CSV, rig time of the cut)."""
    a = server.addr
    steps = tmp_path / "steps.csv"
    steps.write_text("theta_ref_deg,hold_s\n0,0.5\n8,30\n")
    out = tmp_path / "cut.csv"
    cut = {}

    def midway():
        with Rig(a, control=False) as obs:
            end = time.monotonic() + 20
            while time.monotonic() < end:
                st = obs.status()
                if st["sequence_running"] and st["theta_ref_deg"] == 8.0:
                    break
                time.sleep(0.02)
            time.sleep(0.3)  # some rows of the second step
            cut["t"] = obs.status()["time_s"]
        cut_it()

    th = threading.Thread(target=midway)
    th.start()
    rc, stdout, err = run(capsys, a, "sequence", str(steps), "--out", str(out))
    th.join()
    return rc, stdout, err, pd.read_csv(out), cut["t"]


def assert_partial(df, t_cut):
    assert len(df) > 20 and df["t"].diff().dropna().max() < 1.5 * 0.0243  # every loop sample
    assert set(df["theta_ref"]) == {0.0, 8.0}
    assert abs(df["t"].iloc[-1] - t_cut) < 10 * 0.0243  # up to the cut


def test_sequence_cut_by_an_estop_exits_1_naming_it_and_keeps_the_csv(capsys, fresh_server, tmp_path):
    def estop():
        with Rig(fresh_server.addr, control=False) as obs:
            obs.estop("cut by the cli test")

    rc, stdout, err, df, t = run_cut_sequence(capsys, fresh_server, tmp_path, estop)
    assert rc == 1, err
    line = error_line(err)
    assert "ABORTED" in line and "cut by the cli test" in line and "ESTOP" in line, line
    assert "partial" in err
    assert_partial(df, t)
    assert "step 0:" in stdout  # the finished step's summary is printed too


def test_sequence_cut_by_another_clients_takeover_and_disarm_names_it(capsys, fresh_server, tmp_path):
    def take_and_disarm():
        with Rig(fresh_server.addr, client_name="bench", takeover=True) as other:
            other.disarm()

    rc, stdout, err, df, t = run_cut_sequence(capsys, fresh_server, tmp_path, take_and_disarm)
    assert rc == 1, err
    line = error_line(err)
    assert "ABORTED" in line and "taken over by 'bench'" in line, line
    assert "partial" in err
    assert_partial(df, t)
    assert "step 0:" in stdout


def test_sequence_cut_by_a_server_shutdown_says_so(capsys, fresh_server, tmp_path):
    rc, stdout, err, df, t = run_cut_sequence(capsys, fresh_server, tmp_path, fresh_server.stop)
    assert rc == 1, err
    line = error_line(err)
    assert "UNAVAILABLE" in line and "the server is shutting down" in line, line
    assert "partial" in err
    assert_partial(df, t)
    assert "step 0:" in stdout


def test_options_after_the_command(capsys, fresh_server):
    a = fresh_server.addr
    with Rig(a, client_name="holder") as holder:
        rc, _, err = run(capsys, a, "setpoint", "5", "--hold-s", "0")
        line = error_line(err)
        assert rc == 1 and "--takeover" in line and "set takeover" not in line, line
        rc, out, err = run(capsys, a, "setpoint", "5", "--hold-s", "0.3", "--takeover", "--json")
        assert rc == 0, err
        assert json.loads(out)["theta_ref_deg"] == 5.0
        assert wait_lost(holder)
    rc, out, _ = run(capsys, "127.0.0.1:1", "status", "--addr", a, "--json")
    assert rc == 0 and json.loads(out)["rig"] == "sim"  # after the command it wins


def test_lease_held_is_worded_from_the_trailer_not_the_message(capsys, fresh_server):
    from tworotor_client import LeaseHeld

    a = fresh_server.addr
    name = "bench ü; set takeover"  # the hint must come from the trailer, not from the text
    with Rig(a, client_name=name):
        with pytest.raises(LeaseHeld) as e:
            with Rig(a, client_name="me"):
                pass
        assert e.value.holder == name
        assert e.value.details == f"another client holds the control lease ('{name}'); acquire it with takeover = true to take it"
        rc, _, err = run(capsys, a, "setpoint", "5", "--hold-s", "0")
        assert rc == 1
        assert error_line(err) == (
            f"tworotor-client: error: FAILED_PRECONDITION: another client holds the control lease ('{name}'); "
            "run again with --takeover to take it"
        )


def wait_lost(rig, timeout=2.0):
    end = time.monotonic() + timeout
    while rig.lease_lost is None and time.monotonic() < end:
        time.sleep(0.02)
    return rig.lease_lost is not None


def test_refused_connection_is_reported_at_once(capsys):
    import socket

    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    t = time.monotonic()
    rc, _, err = run(capsys, f"127.0.0.1:{port}", "--timeout", "5", "status")
    assert time.monotonic() - t < 1.0
    line = error_line(err)
    assert rc == 1 and "UNAVAILABLE" in line and "refused" in line.lower(), line


def test_small_and_unsettled_steps_are_printed_as_such(capsys, fresh_server, tmp_path):
    steps = tmp_path / "steps.csv"
    # 3 -> 3.55 deg: a step of 0.55 deg (the core gives no percentage under 1 deg) whose 2 %
    # band, 3.539 to 3.561 deg, holds no level of the 4096-count encoder (3.516, 3.604 deg):
    # it cannot settle.
    steps.write_text("theta_ref_deg,hold_s\n3,2\n3.55,1\n")
    rc, stdout, err = run(capsys, fresh_server.addr, "sequence", str(steps), "--out", str(tmp_path / "r.csv"))
    assert rc == 0, err
    lines = [ln for ln in stdout.splitlines() if ln.startswith("step ")]
    assert len(lines) == 2
    assert "overshoot n/a (step < 1 deg)" in lines[1] and "%" not in lines[1].split("overshoot")[1].split("settling")[0]
    assert "-1.000" not in stdout and "settling -" not in stdout
    for ln in lines:
        assert "not settled" in ln or " s  e_ss" in ln
    assert "not settled" in lines[1]


def test_summary_texts():
    from tworotor_client.sequence import overshoot_text, settling_text

    s = {"from_deg": 0.0, "to_deg": 15.0, "overshoot_pct": 12.345, "settling_time_s": 1.5}
    assert overshoot_text(s) == "12.3 %" and settling_text(s) == "1.50 s"
    assert settling_text({**s, "settling_time_s": -1.0}) == "not settled"
    assert overshoot_text({**s, "to_deg": 0.9}) == "n/a (step < 1 deg)"  # even if a number came
    assert overshoot_text({**s, "overshoot_pct": float("nan")}).startswith("n/a")
    tiny = {**s, "to_deg": 0.2, "overshoot_pct": float("nan"), "settling_time_s": -1.0}
    assert settling_text(tiny) == "n/a (step < 0.5 deg)"
    assert cli.summary_json(tiny)["settling_time_s"] is None and cli.summary_json(tiny)["overshoot_pct"] is None
    assert cli.summary_json(s) == s


def test_the_telemetry_csv_has_every_sample_field():
    from tworotor_client._pb.tworotor.v1 import telemetry_pb2

    fields = [f.name for f in telemetry_pb2.TelemetrySample.DESCRIPTOR.fields]
    assert sorted(cli.TELEMETRY_COLUMNS) == sorted(fields)
    assert len(set(cli.TELEMETRY_COLUMNS)) == len(cli.TELEMETRY_COLUMNS)


def test_csv_values_are_written_as_the_export_writes_them():
    # The forms of crates/tworotor-server/src/record.rs (Rust's Display for f64 and bool).
    cases = [
        (0.0, "0"), (-0.0, "-0"), (1.5, "1.5"), (5.0, "5"), (0.1, "0.1"), (1e-7, "0.0000001"),
        (1e16, "10000000000000000"), (-3.25e-5, "-0.0000325"), (float("nan"), "NaN"),
        (float("inf"), "inf"), (float("-inf"), "-inf"), (True, "true"), (False, "false"),
        (12, "12"), ("ARMED", "ARMED"),
    ]
    for v, want in cases:
        assert cli.csv_value(v) == want, (v, want)
    assert float(cli.csv_value(0.1 + 0.2)) == 0.1 + 0.2  # round trip


def test_client_csv_and_log_export_have_one_set_of_columns_and_values(capsys, fresh_server, tmp_path):
    from conftest import SERVER_BIN

    rec = tmp_path / "rec"
    rec.mkdir()
    s = fresh_server.make("--record", str(rec))
    live = tmp_path / "live.csv"
    with Rig(s.addr, client_name="csv") as rig:
        rig.arm(wait_settled_s=10)
        rig.setpoint(3.0)  # non-zero floats, an ARMED state
        rc, _, err = run(capsys, s.addr, "telemetry", "--seconds", "1.0", "--out", str(live))
        assert rc == 0, err
        rig.disarm()
    s.stop()
    mcap = next(rec.glob("*.mcap"))
    exported = tmp_path / "export.csv"
    p = subprocess.run([str(SERVER_BIN), "log", "export", str(mcap), "--csv", str(exported)], capture_output=True, text=True, timeout=30)
    assert p.returncode == 0, p.stderr
    live_lines = live.read_text().splitlines()
    exp_lines = exported.read_text().splitlines()
    assert live_lines[0] == exp_lines[0] == ",".join(cli.TELEMETRY_COLUMNS)  # the same list, order too
    cols = live_lines[0].split(",")
    by_seq = {ln.split(",")[cols.index("seq")]: ln.split(",") for ln in exp_lines[1:]}
    compared = 0
    for ln in live_lines[1:]:
        row = ln.split(",")
        other = by_seq.get(row[cols.index("seq")])
        if other is None:
            continue
        for c, a, b in zip(cols, row, other):
            if c != "dropped":  # the live stream's own count; the recording has its own
                assert a == b, (c, a, b)
        compared += 1
    assert compared > 20, compared
    assert "ARMED" in exported.read_text() and ",true," in exported.read_text()
