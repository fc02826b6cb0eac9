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

import numpy as np
import pytest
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


def test_serve_answers_a_linux_client_and_stops_on_ctrl_c(wine):
    args = ("serve", "--listen", "127.0.0.1:0", "--time-scale", str(TIME_SCALE), *LOADED)
    lin, lin_addr = start_server(linux_cmd(*args))
    try:
        baseline, lin_st = fly_paper(lin_addr)
    finally:
        assert stop(lin) == 0
    win, addr = start_server(wine.cmd(*args), env=wine.env, timeout_s=120)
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


def emulator_and_serve(emu_cmd, serve_cmd, env=None) -> tuple[list[dict], dict]:
    """The emulator on a free loopback port, `serve --rig serial:tcp:...` on it, the paper."""
    emu, endpoint = start_emulator(emu_cmd("firmware-emulator", "--link", "tcp:127.0.0.1:0"),
                                   env=env, timeout_s=120)
    try:
        srv, addr = start_server(serve_cmd("serve", "--listen", "127.0.0.1:0", "--rig",
                                           f"serial:{endpoint}", "--time-scale",
                                           str(LINK_TIME_SCALE), *LINK_LOADED),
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


def test_the_emulators_tcp_link_carries_the_paper_steps(wine):
    baseline, _ = emulator_and_serve(linux_cmd, linux_cmd)
    summaries, st = emulator_and_serve(wine.cmd, wine.cmd, env=wine.env)
    assert_flew_the_paper_steps(summaries, baseline, "windows emulator and serve over TCP")
    link = st["link"]
    assert link["frames_lost"] == 0 and link["corrupt_frames"] == 0, link
    print(f"\nwindows over TCP: rtt p50 {link['rtt_p50_us']:.0f} us, {link['frames_rx']} frames, "
          f"{link['timeouts']} timeouts, {st['late_periods']} late periods")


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
