"""tworotor.exe, the x86_64-pc-windows-gnu build of the same sources, run for real under Wine
beside the Linux binary: the design and the simulation print what Linux prints, the native
master on the FMUs' Windows DLLs runs the Linux trajectory to 1e-9, the service answers a Linux
grpcio client (status, the paper's sequence through tworotor-client, an e-stop) and stops on
Ctrl-C, and the firmware emulator's Windows link (TCP) and a COM port (Wine's COM3, mapped to
the Linux emulator's pty) each carry the paper's steps.

Every process is bounded in time: a Wine start that hangs fails naming what it was waiting for."""

from __future__ import annotations

import csv
import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
import tomllib
from tworotor_client import FailedPrecondition, Rig
from wine import linux_cmd, read_line, start_emulator, start_server, stop, win_path

PAPER_TARGETS = [0.0, -15.0, 0.0, 15.0, 0.0]
TOL = 1e-9
# Faster than real time so that the paper's 50 s sequence takes 50 / K s of wall clock: K = 5
# on the simulated rig; K = 2 over the emulator's link, whose round trip (a few ms under Wine on
# a loaded machine) must fit a period five times in a row or the loop's overrun rule disarms.
# The lease and the stall limit are loosened: a stall of a loaded machine is not what is tested.
TIME_SCALE = 5.0
LINK_TIME_SCALE = 2.0
LOADED = ("--lease-timeout-ms", "2000", "--max-stall-periods", "200")
# And for a serial rig, more room for the MCU's answer than the defaults' 50 ms (as
# tests/server/serial.rs gives it), so that a descheduled Wine process does not fake a link fault.
LINK_LOADED = (*LOADED, "--reply-timeout-ms", "200", "--watchdog-ms", "400")


def both(wine, *args: str, timeout: float = 120) -> tuple[subprocess.CompletedProcess, ...]:
    """The same command from the Linux binary and from tworotor.exe; both must succeed."""
    lin = subprocess.run(linux_cmd(*args), capture_output=True, text=True, timeout=timeout)
    win = wine.run(*args, timeout=timeout)
    for name, p in (("linux", lin), ("windows", win)):
        assert p.returncode == 0, f"{name} {args}: exit {p.returncode}\n{p.stderr}"
    return lin, win


@pytest.mark.parametrize("args", [
    ("design", "--alpha1", "2.6", "--json"),
    ("design", "--analyze", "0.86,0.38,0.3", "--json"),
    ("simulate", "--scenario", "paper-steps", "--json"),
])
def test_cli_json_equals_the_linux_binary(wine, args):
    lin, win = both(wine, *args)
    # Byte for byte: the same numbers, printed the same way (Windows' CRLF aside).
    assert win.stdout.replace("\r\n", "\n") == lin.stdout
    assert json.loads(lin.stdout)  # and it is the JSON the command promises


def test_dataset_and_estimate_equal_the_linux_binary(wine, tmp_path):
    # The same synthetic log from both, then each binary's estimate of the same file.
    args = ("dataset", "--scenario", "handshake", "--seed", "1", "--duration", "30", "--out")
    both(wine, *args, str(tmp_path / "linux.csv"))
    wine.run(*args, win_path(tmp_path / "windows.csv"))
    assert (tmp_path / "windows.csv").read_bytes() == (tmp_path / "linux.csv").read_bytes()
    for f in ("kf", "bkf"):
        lin = subprocess.run(linux_cmd("estimate", "--input", str(tmp_path / "linux.csv"),
                                       "--filter", f, "--json"),
                             capture_output=True, text=True, timeout=60)
        win = wine.run("estimate", "--input", win_path(tmp_path / "linux.csv"), "--filter", f,
                       "--json")
        assert lin.returncode == 0 and win.returncode == 0, (lin.stderr, win.stderr)
        assert win.stdout.replace("\r\n", "\n") == lin.stdout, f


def test_reproduce_writes_the_linux_report_and_tables(wine, tmp_path):
    lin = subprocess.run(linux_cmd("reproduce", "--out", str(tmp_path / "linux"), "--seed", "1",
                                   "--quiet"), capture_output=True, text=True, timeout=120)
    assert lin.returncode == 0, lin.stderr
    win = wine.run("reproduce", "--out", win_path(tmp_path / "windows"), "--seed", "1", "--quiet",
                   timeout=300)
    assert win.returncode == 0, win.stderr
    files = sorted(p.relative_to(tmp_path / "linux") for p in (tmp_path / "linux").rglob("*")
                   if p.is_file())
    assert any(f.suffix == ".csv" for f in files) and any(f.suffix == ".svg" for f in files)
    assert files == sorted(p.relative_to(tmp_path / "windows")
                           for p in (tmp_path / "windows").rglob("*") if p.is_file())
    for f in files:
        lin_f, win_f = tmp_path / "linux" / f, tmp_path / "windows" / f
        if f.suffix != ".csv":
            # report.md and the figures: every printed number and every plotted point the same
            assert win_f.read_bytes() == lin_f.read_bytes(), f
            continue
        # The tables print shortest round-trip floats, so the last bit of a value shows: the C
        # runtime's exp, pow and sin (glibc's here, Wine's msvcrt there) may round differently
        # in it. Equal to 1e-12, relative (absolute for values that are round-off about zero).
        with open(lin_f, newline="") as fl, open(win_f, newline="") as fw:
            rows_l, rows_w = list(csv.reader(fl)), list(csv.reader(fw))
        assert rows_w[0] == rows_l[0] and len(rows_w) == len(rows_l), f
        for k, (rl, rw) in enumerate(zip(rows_l[1:], rows_w[1:]), start=1):
            for name, x, y in zip(rows_l[0], rl, rw, strict=True):
                if x != y:  # a number then (a label must be the same text)
                    d = abs(float(x) - float(y))
                    assert d <= 1e-12 * max(abs(float(x)), 1.0), f"{f} row {k} {name}: {x} vs {y}"


def test_identify_fits_a_recorded_thrust_test_as_on_linux(wine, tmp_path):
    # A thrust test recorded from the Linux service by the client, fitted by both binaries.
    from tworotor_client.cli import write_thrust_csv

    srv, addr = start_server(linux_cmd("serve", "--listen", "127.0.0.1:0", "--time-scale", "10",
                                       *LOADED))
    try:
        with Rig(addr, client_name="wine-test") as rig:
            rig.enter_test_mode()
            samples = rig.thrust_test("right", 50.0, 8.0, 1.5)
            rig.exit_test_mode()
    finally:
        assert stop(srv) == 0
    csv_path = tmp_path / "thrust.csv"
    with open(csv_path, "w", newline="", encoding="utf-8") as f:
        assert write_thrust_csv(f, samples) > 80
    lin = subprocess.run(linux_cmd("identify", "--input", str(csv_path), "--json"),
                         capture_output=True, text=True, timeout=60)
    win = wine.run("identify", "--input", win_path(csv_path), "--json")
    assert lin.returncode == 0 and win.returncode == 0, (lin.stderr, win.stderr)
    fit_l, fit_w = json.loads(lin.stdout), json.loads(win.stdout)
    # The fit minimizes over the motor pole where the cost is flat to the last bits, which the
    # C runtimes' exp rounds differently: the optimum moves by about 1e-7, relative. Equal to
    # 1e-5 relative, and a and b to a thousandth of their standard errors.
    for key in ("a", "b"):
        assert abs(fit_w[key] - fit_l[key]) < 1e-3 * fit_l[f"se_{key}"], (key, fit_w, fit_l)

    def same(x, y, where):
        if isinstance(x, dict):
            assert x.keys() == y.keys(), where
            for k in x:
                if k != "input":  # the CSV's path, as each platform writes it
                    same(x[k], y[k], f"{where}.{k}")
        elif isinstance(x, float):
            assert abs(x - y) <= 1e-5 * max(abs(x), 1e-9), (where, x, y)
        else:
            assert x == y, (where, x, y)

    same(fit_w, fit_l, "identify")
    assert fit_l["method"] == fit_w["method"] and fit_l["a"] > 0 and fit_l["b"] > 0, fit_l


def test_a_device_link_is_refused_on_windows_naming_tcp(wine):
    # Windows has no pseudo-terminals: the emulator says which link it has instead.
    p = wine.run("firmware-emulator", "--link", "C:\\ttyRIG", "--duration", "1")
    assert p.returncode == 1, (p.returncode, p.stderr)
    assert "needs a pseudo-terminal" in p.stderr and "--link tcp:127.0.0.1:PORT" in p.stderr, p.stderr


def read_csv(path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array(rows[1:], dtype=np.float64)


@pytest.mark.parametrize("version", ["fmi2", "fmi3"])
def test_cosim_on_the_windows_dlls_equals_linux(wine, fmus, tmp_path, version):
    c, p = fmus[version]["TwoRotorController"], fmus[version]["TwoRotorPlant"]
    common = ("--scenario", "paper-steps", "--stop", "50", "--quiet")
    lin = subprocess.run(linux_cmd("cosim", "--controller", str(c), "--plant", str(p), *common,
                                   "--out", str(tmp_path / "linux.csv")),
                         capture_output=True, text=True, timeout=120)
    assert lin.returncode == 0, lin.stderr
    unpacked = set(wine.temp_dir().glob("tworotor-fmu-*"))
    win = wine.run("cosim", "--controller", win_path(c), "--plant", win_path(p), *common,
                   "--out", win_path(tmp_path / "windows.csv"), timeout=300)
    assert win.returncode == 0, f"windows cosim: exit {win.returncode}\n{win.stderr}"
    # The unpacked FMUs are gone (each DLL unloaded before its directory is removed).
    assert set(wine.temp_dir().glob("tworotor-fmu-*")) == unpacked
    head_l, lin_rows = read_csv(tmp_path / "linux.csv")
    head_w, win_rows = read_csv(tmp_path / "windows.csv")
    assert head_w == head_l
    assert win_rows.shape == lin_rows.shape == (2059, len(head_l)), win_rows.shape
    for j, name in enumerate(head_l):
        err = np.abs(win_rows[:, j] - lin_rows[:, j])
        k = int(np.argmax(err))
        assert err[k] <= TOL, f"{name} differs by {err[k]:.3e} at row {k}"
    # and the run is the paper's steps, not a rest state: the bar went to both sides
    theta = lin_rows[:, head_l.index("plant.theta")]
    assert theta.max() > 15.0 and theta.min() < -15.0


def fly_paper(addr: str) -> tuple[list[dict], dict]:
    """Status, arm, the paper's sequence through tworotor-client, then an e-stop (which
    latches: arming is refused after it). Returns the step summaries and the final status."""
    with Rig(addr, client_name="wine-test", connect_timeout_s=30) as rig:
        st = rig.status()
        assert st["safety"] == "DISARMED", st
        rig.arm(wait_settled_s=30)
        run = rig.sequence(paper=True, with_telemetry=False)
        rig.estop("from the Windows test")
        st = rig.status()
        assert st["safety"] == "ESTOP" and "from the Windows test" in st["latched_cause"], st
        with pytest.raises(FailedPrecondition):
            rig.arm(wait_settled_s=None)
        return run.summaries, st


def assert_flew_the_paper_steps(summaries: list[dict], baseline: list[dict], what: str):
    assert_steps_match(summaries, baseline, PAPER_TARGETS, what)


def assert_steps_match(summaries: list[dict], baseline: list[dict], targets: list[float],
                       what: str):
    """Each step went to its target as the paper's loop does (about 40 % overshoot on a 15 deg
    step, within 3 deg of the target after its 10 s), and as in the Linux run: the two differ
    only by the period each sequence started in."""
    assert [s["to_deg"] for s in summaries] == targets, (what, summaries)
    assert [b["to_deg"] for b in baseline] == targets, ("baseline", baseline)
    for s, b in zip(summaries, baseline):
        print(f"{what}: step {s['step']}: overshoot {s['overshoot_pct']:.2f} % "
              f"(linux {b['overshoot_pct']:.2f}), final error {s['steady_state_error_deg']:.3f} "
              f"deg (linux {b['steady_state_error_deg']:.3f}), IAE {s['iae']:.3f} (linux {b['iae']:.3f})")
        assert abs(s["steady_state_error_deg"]) < 3.0, (what, s)
        assert abs(s["steady_state_error_deg"] - b["steady_state_error_deg"]) < 0.5, (what, s, b)
        assert abs(s["iae"] - b["iae"]) <= 0.1 * b["iae"] + 0.5, (what, s, b)
        if abs(s["to_deg"] - s["from_deg"]) > 1:
            assert 20 < s["overshoot_pct"] < 70, (what, s)
            assert abs(s["overshoot_pct"] - b["overshoot_pct"]) < 5, (what, s, b)


def test_serve_answers_a_linux_client_and_stops_on_ctrl_c(wine, tmp_path):
    args = ("serve", "--listen", "127.0.0.1:0", "--time-scale", str(TIME_SCALE), *LOADED)
    lin, lin_addr = start_server(linux_cmd(*args))
    try:
        baseline, lin_st = fly_paper(lin_addr)
    finally:
        assert stop(lin) == 0
    rec = tmp_path / "rec"
    win, addr = start_server(wine.cmd(*args, "--record", win_path(rec)), env=wine.env,
                             timeout_s=120)
    try:
        summaries, st = fly_paper(addr)
        assert st["rig"] == "sim"
    finally:
        code = stop(win)  # SIGINT: Wine delivers it to the console as Ctrl-C
    err = win.stderr.read()
    assert code == 0, f"tworotor.exe serve did not stop cleanly on Ctrl-C (exit {code})\n{err}"
    assert "stopping on Ctrl-C" in err, err
    assert_flew_the_paper_steps(summaries, baseline, "windows serve")
    print(f"\nlate periods at time scale {TIME_SCALE:g}: linux {lin_st['late_periods']} "
          f"(realtime {lin_st['realtime']}), windows {st['late_periods']} "
          f"(realtime {st['realtime']}) of {st['seq']} periods")
    # The recording, flushed on the way out, exported by both binaries to the same CSV, with a
    # row for every period the loop ran.
    [mcap] = rec.glob("tworotor-*.mcap")
    lin_x = subprocess.run(linux_cmd("log", "export", str(mcap), "--csv", str(tmp_path / "l.csv")),
                           capture_output=True, text=True, timeout=60)
    win_x = wine.run("log", "export", win_path(mcap), "--csv", win_path(tmp_path / "w.csv"))
    assert lin_x.returncode == 0 and win_x.returncode == 0, (lin_x.stderr, win_x.stderr)
    assert (tmp_path / "w.csv").read_bytes() == (tmp_path / "l.csv").read_bytes()
    rows = (tmp_path / "l.csv").read_text().count("\n") - 1
    assert st["seq"] <= rows <= st["seq"] + 100, (rows, st["seq"])


def emulator_and_serve(cmd, cal: Path, cal_arg: str, env=None) -> tuple[list[dict], dict]:
    """The emulator on a free loopback port; a standstill calibration over the link into `cal`
    (named `cal_arg` to the binary); `serve --rig serial:tcp:...` on it with that calibration;
    the paper's steps."""
    emu, endpoint = start_emulator(cmd("firmware-emulator", "--link", "tcp:127.0.0.1:0"),
                                   env=env, timeout_s=120)
    try:
        c = subprocess.run(cmd("calibrate", "--device", endpoint, "--calibration", cal_arg,
                               "--init", "--write", "--seconds", "1", "--reply-timeout-ms", "200",
                               "--watchdog-ms", "400"),
                           capture_output=True, text=True, env=env, timeout=120)
        assert c.returncode == 0, f"calibrate over {endpoint}: exit {c.returncode}\n{c.stderr}"
        assert "calibrated from 42 frames" in c.stdout and cal.is_file(), c.stdout
        srv, addr = start_server(cmd("serve", "--listen", "127.0.0.1:0", "--rig",
                                     f"serial:{endpoint}", "--calibration", cal_arg,
                                     "--time-scale", str(LINK_TIME_SCALE), *LINK_LOADED),
                                 env=env, timeout_s=120)
        try:
            with Rig(addr, control=False, connect_timeout_s=30) as obs:
                st = obs.wait_until(lambda s: s["link"]["connected"] and s["rig_healthy"],
                                    timeout_s=30)
            assert st["rig"] == f"serial:{endpoint}", st
            assert st["link"]["firmware"] == "tworotor-fw-core (emulator)", st
            return fly_paper(addr)
        finally:
            assert stop(srv) == 0
    finally:
        assert stop(emu) == 0


def test_the_emulators_tcp_link_carries_the_paper_steps(wine, tmp_path):
    lin_cal, win_cal = tmp_path / "linux.toml", tmp_path / "windows.toml"
    baseline, _ = emulator_and_serve(linux_cmd, lin_cal, str(lin_cal))
    summaries, st = emulator_and_serve(wine.cmd, win_cal, win_path(win_cal), env=wine.env)
    assert_flew_the_paper_steps(summaries, baseline, "windows emulator and serve over TCP")
    link = st["link"]
    assert link["frames_lost"] == 0 and link["corrupt_frames"] == 0, link
    print(f"\nwindows over TCP: rtt p50 {link['rtt_p50_us']:.0f} us, {link['frames_rx']} frames, "
          f"{link['timeouts']} timeouts, {st['late_periods']} late periods")
    # The two calibrations averaged the same 42 standstill frames of the same emulated MCU (a
    # seeded plant, one step per frame), so they wrote the same file; and the nominal hardware's
    # offsets are 0 up to the mean noise (1 sigma: 22 gyro counts / sqrt(42) = 3.4, 32
    # accelerometer counts / sqrt(42) = 4.9; bounds of 3 sigma).
    assert win_cal.read_text() == lin_cal.read_text()
    cal = tomllib.loads(lin_cal.read_text())
    assert abs(cal["gyro"]["offset"]) < 10.5, cal
    assert abs(cal["accelerometer"]["offset_x"]) < 15 and abs(cal["accelerometer"]["offset_z"]) < 15, cal


def test_the_windows_emulator_comes_back_after_a_disconnect(wine):
    # Its listener and the host's connection close, and after 500 ms it binds the same port
    # again (std sets no SO_REUSEADDR on Windows); the host, here the Linux service, reconnects
    # by itself and says Hello.
    emu, endpoint = start_emulator(wine.cmd("firmware-emulator", "--link", "tcp:127.0.0.1:0",
                                            "--inject", "disconnect 500@3"),
                                   env=wine.env, timeout_s=120)
    try:
        srv, addr = start_server(linux_cmd("serve", "--listen", "127.0.0.1:0", "--rig",
                                           f"serial:{endpoint}", *LINK_LOADED))
        try:
            with Rig(addr, control=False, connect_timeout_s=30) as obs:
                st = obs.wait_until(lambda s: s["link"]["reconnects"] == 1
                                    and s["link"]["connected"] and s["rig_healthy"],
                                    timeout_s=30)
        finally:
            assert stop(srv) == 0
    finally:
        assert stop(emu) == 0
    events = [json.loads(line)["event"] for line in emu.stdout.read().splitlines() if line]
    assert f"reconnected: listening on {endpoint}" in events, events
    assert st["link"]["frames_lost"] == 0, st["link"]


def fly_step(addr: str) -> tuple[dict, dict]:
    """Arm and one 15 deg step of the paper's through tworotor-client; its summary and the
    status after."""
    with Rig(addr, client_name="wine-test", connect_timeout_s=30) as rig:
        rig.wait_until(lambda s: s["link"]["connected"] and s["rig_healthy"], timeout_s=30)
        rig.arm(wait_settled_s=30)
        run = rig.sequence([(0.0, 1.0), (15.0, 10.0)], with_telemetry=False)
        return run.summaries[-1], rig.status()


def emulator_on_a_pty(tty) -> subprocess.Popen:
    emu = subprocess.Popen(linux_cmd("firmware-emulator", "--link", str(tty)),
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    read_line(emu, lambda s: "linked" in s, 30, "firmware-emulator on a pty")
    return emu


def test_serve_on_com3_flies_a_step_of_the_paper(wine, tmp_path):
    # The Linux emulator on a pty, which Wine's COM3 opens: tworotor.exe's serial port code
    # (tokio-serial's COM port: CreateFile, the DCB, the comm timeouts) is what talks to it.
    # In real time: Wine answers a COM port read only at its 20 ms timeout (Windows returns at
    # the first byte), too slow for a faster loop. Each run gets a fresh emulator (same seed):
    # Wine cannot open a pty that Linux's serial code has set up before.
    tty = tmp_path / "ttyRIG"
    emu = emulator_on_a_pty(tty)
    try:
        lin, addr = start_server(linux_cmd("serve", "--listen", "127.0.0.1:0", "--rig",
                                           f"serial:{tty}", *LINK_LOADED))
        try:
            baseline, _ = fly_step(addr)
        finally:
            assert stop(lin) == 0
    finally:
        assert stop(emu) == 0
    emu = emulator_on_a_pty(tty)
    com3 = wine.map_com_port("COM3", tty)
    try:
        srv, addr = start_server(wine.cmd("serve", "--listen", "127.0.0.1:0", "--rig",
                                          "serial:COM3", *LINK_LOADED),
                                 env=wine.env, timeout_s=120)
        try:
            step, st = fly_step(addr)
        finally:
            assert stop(srv) == 0
    finally:
        com3.unlink()
        assert stop(emu) == 0
    assert st["rig"] == "serial:COM3", st
    assert st["link"]["firmware"] == "tworotor-fw-core (emulator)", st
    assert st["link"]["frames_lost"] == 0 and st["link"]["corrupt_frames"] == 0, st["link"]
    print(f"\nCOM3: rtt p50 {st['link']['rtt_p50_us']:.0f} us, max {st['link']['rtt_max_us']:.0f} "
          f"us, {st['link']['timeouts']} timeouts, {st['late_periods']} late periods")
    assert_steps_match([step], [baseline], [15.0], "windows serve on COM3")
