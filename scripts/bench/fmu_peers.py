"""The controller FMU's doStep against two peer FMUs doing the same arithmetic, as a Markdown
fragment (one command line, one table).

    .venv-bench/bin/python scripts/bench/fmu_peers.py --out FRAGMENT.md [--steps 10000] [--repeats 5]

FMUs: ours (target/fmu/fmi2/TwoRotorController.fmu, `cargo fmu` builds it if missing), a minimal
C FMU (scripts/bench/fmu/c_controller, built by its build.sh into target/bench/CController.fmu)
and a pythonfmu FMU (scripts/bench/fmu/py_controller/controller.py, built into
target/bench/PyController.fmu). The peers are rebuilt when missing or older than their sources.

Hosts:
- fmpy FMU2Slave, the protocol of tests/fmu/bench_dostep.py: per repeat instantiate, set up at
  t = 0, initialize, time STEPS steps of setReal(theta_ref, y_a, y_g) + doStep(k Ts, Ts) +
  getReal(u, u_R, u_L, theta_hat) with the inputs [10, 0.001 (k mod 100), 0.1], then STEPS steps
  of doStep alone, free. Median over the repeats; the repeats interleave the FMUs, after one
  short untimed warm-up each.
- the native C driver scripts/bench/fmu/c_controller/bench_native.c (ours and the C FMU, same
  process, interleaved), median of --native-repeats x --native-steps steps;
- criterion's estimate for ours (target/criterion/fmi2DoStep_controller*/new/estimates.json), if
  present (--run-criterion runs the short bench first).

Agreement: each FMU under fmpy runs STEPS steps of a varied input (square-wave reference, sine
plus ripple sensors, one saturating stretch); the table gives max |u - u_ours| over that run.
"""

import argparse
import json
import math
import os
import shlex
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

import fmpy
import pythonfmu
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent / "fmu"
BENCH = ROOT / "target/bench"
OURS = ROOT / "target/fmu/fmi2/TwoRotorController.fmu"
C_FMU = BENCH / "CController.fmu"
PY_FMU = BENCH / "PyController.fmu"
DRIVER = BENCH / "bench_native"
TS = 0.0243
IN_NAMES = ("theta_ref", "y_a", "y_g")
OUT_NAMES = ("u", "u_R", "u_L", "theta_hat")
CRITERION_CMD = ["cargo", "bench", "-p", "tworotor-fmu", "--features", "fmi2", "--bench", "dostep",
                 "--", "--warm-up-time", "1", "--measurement-time", "2", "fmi2DoStep/controller"]


def run(cmd, **kw):
    print("+", shlex.join(str(c) for c in cmd), file=sys.stderr)
    subprocess.run([str(c) for c in cmd], check=True, **kw)


def stale(target: Path, *sources: Path) -> bool:
    return not target.is_file() or any(s.stat().st_mtime > target.stat().st_mtime for s in sources)


def ensure_built(rebuild: bool) -> None:
    if not OURS.is_file():
        run(["nice", "-n", "10", "cargo", "fmu"], cwd=ROOT)
    c_dir = HERE / "c_controller"
    c_src = [c_dir / n for n in ("controller.c", "modelDescription.xml", "bench_native.c", "build.sh")]
    if rebuild or stale(C_FMU, *c_src) or stale(DRIVER, *c_src):
        run(["nice", "-n", "10", c_dir / "build.sh"], env={**os.environ, "PYTHON": sys.executable})
    py_src = HERE / "py_controller/controller.py"
    if rebuild or stale(PY_FMU, py_src):
        BENCH.mkdir(parents=True, exist_ok=True)
        run(["nice", "-n", "10", sys.executable, "-m", "pythonfmu", "build", "-f", py_src.name,
             "-d", BENCH], cwd=py_src.parent)


class Fmu:
    """One FMU extracted and loaded once under fmpy."""

    def __init__(self, label: str, path: Path):
        self.label, self.path = label, path
        self.md = read_model_description(str(path))
        self.id = self.md.coSimulation.modelIdentifier
        self.dir = extract(str(path))
        vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.vin = [vr[n] for n in IN_NAMES]
        self.vout = [vr[n] for n in OUT_NAMES]
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir,
                               modelIdentifier=self.id, instanceName="bench")
        self.full, self.bare = [], []

    @property
    def so(self) -> Path:
        return Path(self.dir) / "binaries/linux64" / f"{self.id}.so"

    def start(self):
        f = self.slave
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        return f

    def stop(self):
        self.slave.fmi2FreeInstance(self.slave.component)

    def timed(self, steps: int, record: bool = True):
        """One repeat of the bench_dostep.py protocol."""
        fmu, vin, vout = self.start(), self.vin, self.vout
        t0 = time.perf_counter()
        for k in range(steps):
            fmu.setReal(vin, [10.0, 0.001 * (k % 100), 0.1])
            fmu.doStep(k * TS, TS)
            fmu.getReal(vout)
        full = (time.perf_counter() - t0) / steps
        t0 = time.perf_counter()
        for k in range(steps, 2 * steps):
            fmu.doStep(k * TS, TS)
        bare = (time.perf_counter() - t0) / steps
        self.stop()
        if record:
            self.full.append(full)
            self.bare.append(bare)

    def trace(self, inputs):
        """Outputs (u, u_R, u_L, theta_hat) after each step of `inputs`."""
        fmu = self.start()
        out = []
        for k, x in enumerate(inputs):
            fmu.setReal(self.vin, x)
            fmu.doStep(k * TS, TS)
            out.append(fmu.getReal(self.vout))
        self.stop()
        return out

    def close(self):
        self.slave.freeLibrary()
        shutil.rmtree(self.dir, ignore_errors=True)


def check_inputs(n: int):
    """Square-wave reference +-10 deg (period 800 samples), sine-plus-ripple sensors roughly
    consistent with each other, and a reference of 200 deg from n/2 for 150 samples (saturation
    and the anti-windup path)."""
    xs = []
    for k in range(n):
        ref = 10.0 if (k // 400) % 2 == 0 else -10.0
        if n // 2 <= k < n // 2 + 150:
            ref = 200.0
        ya = 8.0 * math.sin(0.02 * k) + 0.5 * math.sin(1.3 * k)
        yg = 8.0 * 0.02 / TS * math.cos(0.02 * k) + 0.3 * math.sin(2.1 * k + 1.0)
        xs.append([ref, ya, yg])
    return xs


def native(fmus, steps: int, repeats: int):
    args = [DRIVER, steps, repeats]
    for f in fmus:
        args += [f.label, f.so, f.md.guid, (Path(f.dir) / "resources").as_uri()]
    print("+", shlex.join(str(a) for a in args), file=sys.stderr)
    p = subprocess.run([str(a) for a in args], check=True, capture_output=True, text=True)
    if p.stderr.strip():
        print(p.stderr, file=sys.stderr)
    res = {}
    for line in p.stdout.splitlines():
        if line.startswith("RESULT "):
            _, label, full, bare, last_u, status, *per = line.split()
            res[label] = dict(full=float(full) / 1e3, bare=float(bare) / 1e3, last_u=float(last_u),
                              status=int(status), per=per)
    return res


def criterion():
    hits = sorted(ROOT.glob("target/criterion/fmi2DoStep_controller*/new/estimates.json"))
    if not hits:
        return None
    e = json.loads(hits[0].read_text())
    return dict(median=e["median"]["point_estimate"] / 1e3, slope=e["slope"]["point_estimate"] / 1e3,
                path=hits[0], mtime=datetime.fromtimestamp(hits[0].stat().st_mtime))


def us(x: float) -> str:
    return f"{x:.3f}" if x < 1 else f"{x:.2f}"


def ratio(x: float, ref: float) -> str:
    return f"{x / ref:.2f}"


def du(d) -> str:
    if d is None:
        return "—"
    return "0 (bit-identical)" if d == 0 else f"{d:.1e}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path, help="Markdown fragment to write")
    ap.add_argument("--steps", type=int, default=10_000, help="steps per repeat under fmpy")
    ap.add_argument("--repeats", type=int, default=5, help="repeats under fmpy")
    ap.add_argument("--native-steps", type=int, default=1_000_000, help="steps per repeat natively")
    ap.add_argument("--native-repeats", type=int, default=5, help="repeats natively")
    ap.add_argument("--rebuild", action="store_true", help="rebuild the peer FMUs")
    ap.add_argument("--run-criterion", action="store_true",
                    help="run the short criterion dostep bench for ours first")
    a = ap.parse_args()

    ensure_built(a.rebuild)
    if a.run_criterion:
        run(["nice", "-n", "10", *CRITERION_CMD], cwd=ROOT)

    fmus = [Fmu("TwoRotorController", OURS), Fmu("CController", C_FMU), Fmu("PyController", PY_FMU)]
    try:
        # Agreement on a varied input.
        xs = check_inputs(a.steps)
        traces = [f.trace(xs) for f in fmus]
        ref = traces[0]
        lo_hi = 50.0
        sat = sum(abs(o[0]) >= lo_hi for o in ref) / len(ref)
        max_du, max_all = {}, {}
        for f, tr in zip(fmus, traces):
            max_du[f.label] = max(abs(o[0] - r[0]) for o, r in zip(tr, ref))
            max_all[f.label] = max(abs(x - y) for o, r in zip(tr, ref) for x, y in zip(o, r))

        # fmpy timing, repeats interleaved.
        for f in fmus:
            f.timed(max(a.steps // 10, 100), record=False)
        for _ in range(a.repeats):
            for f in fmus:
                f.timed(a.steps)

        nat = native(fmus[:2], a.native_steps, a.native_repeats)
    finally:
        for f in fmus:
            f.close()
    crit = criterion()

    gcc = subprocess.run(["gcc", "-dumpfullversion"], capture_output=True, text=True).stdout.strip()
    py = os.path.relpath(sys.executable, ROOT) if sys.executable.startswith(str(ROOT)) else sys.executable
    script = os.path.relpath(__file__, ROOT)
    nice = os.nice(0)
    cmd = ("nice -n %d " % nice if nice else "") + shlex.join([py, script, *sys.argv[1:]])
    head = (f"`{cmd}` — fmpy {fmpy.__version__}, pythonfmu {pythonfmu.__version__}, gcc {gcc}; "
            f"fmpy: median of {a.repeats} × {a.steps:,} steps; native C driver: median of "
            f"{a.native_repeats} × {a.native_steps:,} steps")
    if crit:
        head += f"; criterion: {crit['path'].relative_to(ROOT).parent.parent.name}, {crit['mtime']:%Y-%m-%d %H:%M}"
    head += f"; |Δu| over {a.steps:,} steps of a varied input ({sat:.0%} saturated)."

    rows = []
    names = {"TwoRotorController": "TwoRotorController (ours, Rust)",
             "CController": "CController (minimal C)", "PyController": "PyController (pythonfmu)"}
    o = nat["TwoRotorController"]
    for label in ("TwoRotorController", "CController"):
        n = nat[label]
        rows.append([names[label], "native C driver", us(n["full"]), us(n["bare"]),
                     ratio(n["full"], o["full"]), du(max_du[label]) if label != "TwoRotorController" else "—"])
    if crit:
        rows.append([names["TwoRotorController"], "criterion (Rust, C ABI)", us(crit["median"]), "—",
                     "—", "—"])
    ours_full = statistics.median(fmus[0].full) * 1e6
    for f in fmus:
        full, bare = statistics.median(f.full) * 1e6, statistics.median(f.bare) * 1e6
        rows.append([names[f.label], "fmpy FMU2Slave", us(full), us(bare), ratio(full, ours_full),
                     du(max_du[f.label]) if f is not fmus[0] else "—"])
    table = ["| FMU | host | set+step+get, µs/step (median) | doStep alone, µs/step | ratio to ours (same host) | max \\|Δu\\| vs ours |",
             "|---|---|---|---|---|---|"]
    table += ["| " + " | ".join(r) + " |" for r in rows]
    frag = head + "\n\n" + "\n".join(table) + "\n"
    a.out.write_text(frag)
    print(frag)

    # Details that do not go into the fragment.
    print("max |Δ| over all four outputs vs ours:",
          ", ".join(f"{k} {v:.1e}" for k, v in max_all.items()))
    for label, n in nat.items():
        print(f"native {label}: status {n['status']}, last u {n['last_u']!r}, "
              f"per repeat (ns set+step+get/doStep) {' '.join(n['per'])}")
    if crit:
        print(f"criterion: median {crit['median'] * 1e3:.1f} ns, slope {crit['slope'] * 1e3:.1f} ns ({crit['path']})")
    else:
        print("criterion: no estimates.json; run", shlex.join(CRITERION_CMD))
    for f in fmus:
        print(f"fmpy {f.label}: set+step+get " + " ".join(f"{x * 1e6:.2f}" for x in f.full)
              + " | doStep " + " ".join(f"{x * 1e6:.2f}" for x in f.bare))


if __name__ == "__main__":
    main()
