"""Fault timing as a Markdown fragment: runs the fault tests RUNS times (release build, one test
at a time) and reports the median and worst of each figure they print, next to its bound.

    python3 scripts/bench/faults.py --out FRAGMENT.md [--runs 3]
"""

import argparse
import re
import statistics
import subprocess
import sys

# (test binary, name filters): the fault modules of the one server binary, and the serial rig.
TESTS = [("server", ["faults::", "serial::", "load::"]), ("serial_rig", [])]
UNITS = {"ns": 1e-6, "µs": 1e-3, "us": 1e-3, "ms": 1.0, "s": 1e3}

# (label, regex on a printed line, group with the figure, unit group or fixed unit, bound)
FIGURES = [
    ("controlling client SIGKILL → motors safe", r"^-KILL: motors safe ([\d.]+) ms", "ms",
     "lease 300 ms + 2 periods = 348.6 ms"),
    ("controlling client SIGSTOP → motors safe", r"^-STOP: motors safe ([\d.]+) ms", "ms",
     "348.6 ms"),
    ("EmergencyStop RPC → latched (reply)", r"^e-stop: latched ([\d.]+) ms", "ms",
     "no period after the latch drives"),
    ("EmergencyStop RPC → first safe period", r"first safe period ([\d.]+) ms after it", "ms",
     "≤ 1 period (24.3 ms) after the call's period"),
    ("serial: corrupt MCU frame → reported", r"^Corrupt\(1\): .* after ([\d.]+)(ns|µs|us|ms|s);", None,
     "at once (next read)"),
    ("serial: dropped frame → reported", r"^Drop\(1\): .* after ([\d.]+)(ns|µs|us|ms|s);", None,
     "reply timeout (200 ms in the test)"),
    ("serial: delayed answers → reported", r"^Delay\(.*\): .* after ([\d.]+)(ns|µs|us|ms|s);", None,
     "reply timeout (200 ms in the test)"),
    ("serial: MCU silent → reported", r"^Silence\(.*\): .* after ([\d.]+)(ns|µs|us|ms|s);", None,
     "reply timeout (200 ms in the test)"),
    ("serial: stuck gyro → reported", r"^Stuck\(Gyro\): .* after ([\d.]+)(ns|µs|us|ms|s);", None,
     "25 frames at the test's 5 ms period + work"),
    ("serial: halt → emulator motors safe", r"motors safe ([\d.]+)(ns|µs|us|ms|s) after the halt", None,
     "one frame over the pty"),
    ("serial via server: corrupt frame → emulator motors safe", r"^corrupt frame: emulator motors safe ([\d.]+) ms", "ms",
     "control-file poll 20 ms + 1 period"),
    ("host `tworotor serve` SIGKILL → emulator watchdog cuts motors", r"^host SIGKILL: emulator watchdog cut the motors ([\d.]+) ms", "ms",
     "watchdog 100 ms (+ ≤ 1 period)"),
    ("1,000 hostile requests/s: loop lateness p50 under load", r"^hostile load: .*lateness p50/p99 ([\d.]+)/", "us",
     "idle p50 + 2 ms"),
]
COUNTS = [
    ("server SIGKILL mid-recording: samples intact", r"^server SIGKILL mid-recording: (\d+) samples"),
    ("SIGTERM: samples in the completed recording", r"^SIGTERM: graceful stop, recording complete with (\d+) samples"),
    ("hostile load: requests per second", r"^hostile load: \d+ requests \((\d+)/s\)"),
]


def run_once() -> str:
    out = ""
    for test, filters in TESTS:
        cmd = ["cargo", "test", "--release", "-q", "--test", test, "--", "--nocapture",
               "--test-threads=1", *filters]
        p = subprocess.run(cmd, check=False, capture_output=True, text=True)
        if p.returncode != 0:
            sys.stderr.write(p.stdout[-4000:] + p.stderr[-4000:])
            sys.exit(f"faults: the fault tests failed (exit {p.returncode})")
        out += p.stdout + "\n" + p.stderr + "\n"
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args()
    vals = {f[0]: [] for f in FIGURES}
    counts = {c[0]: [] for c in COUNTS}
    for _ in range(a.runs):
        out = run_once()
        for line in out.splitlines():
            line = line.strip()
            for label, rx, unit, _bound in FIGURES:
                m = re.search(rx, line)
                if m:
                    u = unit or m.group(2)
                    vals[label].append(float(m.group(1)) * (UNITS[u] if u != "us" or unit is None else 1.0))
            for label, rx in COUNTS:
                m = re.search(rx, line)
                if m:
                    counts[label].append(int(m.group(1)))
    cmd = "` and `".join(f"cargo test --release --test {t} -- --nocapture --test-threads=1"
                         + "".join(" " + f for f in fs) for t, fs in TESTS)
    lines = [f"Command: `python3 scripts/bench/faults.py --runs {a.runs}` (runs `{cmd}` {a.runs} times; "
             "every test asserts its bound, so a figure here is from a passing run).", "",
             "| fault | median | worst | runs | bound the test asserts |", "|---|---|---|---|---|"]
    for label, _rx, unit, bound in FIGURES:
        v = vals[label]
        if not v:
            lines.append(f"| {label} | not printed | | 0 | {bound} |")
            continue
        u = "us" if unit == "us" else "ms"
        lines.append(f"| {label} | {statistics.median(v):.1f} {u} | {max(v):.1f} {u} | {len(v)} | {bound} |")
    for label, _rx in COUNTS:
        v = counts[label]
        if v:
            lines.append(f"| {label} | {statistics.median(v):.0f} | min {min(v)} | {len(v)} | |")
    md = "\n".join(lines) + "\n"
    with open(a.out, "w") as f:
        f.write(md)
    print(md)


if __name__ == "__main__":
    main()
