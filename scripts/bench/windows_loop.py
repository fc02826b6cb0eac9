"""The control loop's lateness on Windows (tworotor.exe under Wine) beside the Linux binary, in
the same run: `tworotor serve` on the simulated rig in real time (time scale 1) at Ts = 24.3 ms
and at Ts = 1 ms, every loop sample's lateness (the start of a period's work after its absolute
deadline) read from telemetry by a Linux grpcio client for SECONDS, and the loop's own count of
late periods (a whole period or more) from GetStatus.

Usage: .venv/bin/python scripts/bench/windows_loop.py --out target/bench/windows.md [--seconds 20]
(needs target/release/tworotor and target/x86_64-pc-windows-gnu/release/tworotor.exe)."""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tests" / "windows"))

from tworotor_client import Rig  # noqa: E402
from wine import Wine, linux_cmd, start_server, stop  # noqa: E402


def pct(xs: list[float], q: float) -> float:
    s = sorted(xs)
    return s[min(len(s) - 1, int(q * len(s)))]


def measure(cmd: list[str], env, seconds: float) -> dict:
    proc, addr = start_server(cmd, env=env, timeout_s=120)
    try:
        with Rig(addr, control=False, connect_timeout_s=30) as obs:
            obs.wait_until(lambda s: s["seq"] > 20, timeout_s=30)
            before = obs.status()
            late = [s["loop_late_us"] for s in obs.telemetry(0.0, seconds=seconds, max_lag_s=None)]
            after = obs.status()
    finally:
        stop(proc)
    return {
        "n": len(late),
        "p50": statistics.median(late),
        "p99": pct(late, 0.99),
        "max": max(late),
        "late_periods": after["late_periods"] - before["late_periods"],
        "periods": after["seq"] - before["seq"],
        "realtime": after["realtime"],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--seconds", type=float, default=20.0)
    a = ap.parse_args()
    load0 = Path("/proc/loadavg").read_text().split()[0]
    with tempfile.TemporaryDirectory() as d:
        wine = Wine(Path(d))
        rows = []
        try:
            for ts in ("0.0243", "0.001"):
                args = ("serve", "--listen", "127.0.0.1:0", "--ts", ts)
                for name, cmd, env in (("Linux", linux_cmd(*args), None),
                                       ("Windows (Wine 8)", wine.cmd(*args), wine.env)):
                    m = measure(cmd, env, a.seconds)
                    rows.append((ts, name, m))
                    print(ts, name, m, file=sys.stderr)
        finally:
            wine.close()
    lines = [
        f"Command: `.venv/bin/python scripts/bench/windows_loop.py --out target/bench/windows.md "
        f"--seconds {a.seconds:g}` (`tworotor serve` on the simulated rig at time scale 1, the "
        f"Linux binary and tworotor.exe under Wine one after the other; every loop sample's "
        f"lateness from telemetry over {a.seconds:g} s; 1-minute load average {load0} at the "
        f"start, {Path('/proc/loadavg').read_text().split()[0]} at the end).",
        "",
        "| Ts | binary | lateness p50 / p99 / max | late periods (of) | real-time priority |",
        "|---|---|---|---|---|",
    ]
    for ts, name, m in rows:
        lines.append(
            f"| {float(ts) * 1e3:g} ms | {name} | {m['p50']:.0f} / {m['p99']:.0f} / {m['max']:.0f} us "
            f"({m['n']} samples) | {m['late_periods']} ({m['periods']}) | "
            f"{'yes' if m['realtime'] else 'no'} |")
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
