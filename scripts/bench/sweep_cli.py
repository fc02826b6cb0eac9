"""`tworotor-client sweep` as a user runs it, against what the machine allows, in one run;
written as a Markdown fragment for BENCHMARKS.md (section `sweeps`).

Usage (from the repository root, in a venv with `./clients/python[sweep]` installed):

    .venv/bin/python scripts/bench/sweep_cli.py --fmu-dir target/fmu/fmi2 --out FRAGMENT.md [--runs 5]

Each of the --runs rounds measures, back to back so that the load of the moment falls on both
sides of each ratio:

- the per-core limit: the native master's cost per step in one long `tworotor.cosim` run
  (sweep_limit.py), as points/s of 412 steps;
- `tworotor-client sweep --workers 1` over a 10,000-point kp x a_c grid of step:15 (its own
  "points/s" line: the sweep without the interpreter's start and imports), and the same
  process's wall time;
- the client's import: `python -c "import tworotor_client"`, whole process;
- `tworotor-client sweep` over 200 points with the default workers (it runs in-process),
  whole process.

Once, for contrast: the same 200 points on a LocalCluster of 2 workers (`run_sweep(...,
dask=True)`), which every sweep started before.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import sweep_limit


def wall(argv: list[str]) -> tuple[float, str]:
    t0 = time.perf_counter()
    r = subprocess.run(argv, capture_output=True, text=True, check=True)
    return time.perf_counter() - t0, r.stderr


def sweep_cmd(fmu_dir: str, out: str, kp: int, a_c: int, *extra: str) -> list[str]:
    cli = str(Path(sys.executable).with_name("tworotor-client"))
    return [cli, "sweep", "--fmu-dir", fmu_dir, "--param", f"kp=0.2:0.8:{kp}", "--param",
            f"a_c=2:8:{a_c}", "--out", out, "--no-progress", *extra]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args()
    invocation = " ".join(shlex.quote(x) for x in [os.path.relpath(sys.executable), *sys.argv])
    fmu_dir = os.path.abspath(a.fmu_dir)
    rows: dict[str, list[float]] = {k: [] for k in
                                    ("step", "limit", "large_rate", "large_wall", "import", "small")}
    with tempfile.TemporaryDirectory() as tmp:
        large, small = os.path.join(tmp, "large.csv"), os.path.join(tmp, "small.csv")
        for _ in range(a.runs):
            step = sweep_limit.step_seconds(fmu_dir)
            rows["step"].append(step)
            rows["limit"].append(sweep_limit.limit_points_per_second(step))
            t, err = wall(sweep_cmd(fmu_dir, large, 100, 100, "--workers", "1"))
            rows["large_wall"].append(t)
            rows["large_rate"].append(float(re.search(r"\(([\d.]+) points/s", err).group(1)))
            rows["import"].append(wall([sys.executable, "-c", "import tworotor_client"])[0])
            rows["small"].append(wall(sweep_cmd(fmu_dir, small, 10, 20))[0])
        from tworotor_client import sweep

        t0 = time.perf_counter()
        sweep.run_sweep(fmu_dir, sweep_limit.square_grid(200), workers=2, progress=False, dask=True)
        cluster_200 = time.perf_counter() - t0
    med = {k: statistics.median(v) for k, v in rows.items()}
    rate_ratio = statistics.median(r / lim for r, lim in zip(rows["large_rate"], rows["limit"]))
    small_ratio = statistics.median(s / i for s, i in zip(rows["small"], rows["import"]))
    n_large = 100 * 100
    out = [
        f"Command: `{invocation}` ({a.runs} rounds, each measuring the limit and the sweeps "
        f"back to back; medians; ratios are medians of the per-round ratios). Machine: "
        f"{os.cpu_count()} cores, shared with other jobs.",
        "",
        "| what | figure | against | ratio | target |",
        "|---|---|---|---|---|",
        f"| per-core limit: the native master alone, one `tworotor.cosim` run of "
        f"{100 * sweep_limit.STEPS_PER_POINT:,} steps | {med['step'] * 1e9:.0f} ns a step = "
        f"{med['limit']:,.0f} points/s of {sweep_limit.STEPS_PER_POINT} steps | | | |",
        f"| `tworotor-client sweep --workers 1`, {n_large:,} points (step:15, 10 s) | "
        f"{med['large_rate']:,.0f} points/s (its own line; whole process {med['large_wall']:.2f} s, "
        f"{n_large / med['large_wall']:,.0f} points/s) | the limit | **{rate_ratio:.2f}** | >= 0.80 |",
        f"| `tworotor-client sweep`, 200 points, default workers (runs in-process), whole process | "
        f"{med['small']:.2f} s | `python -c \"import tworotor_client\"`, {med['import']:.2f} s | "
        f"**{small_ratio:.1f}x** | <= 4x |",
        f"| the same 200 points on a LocalCluster of 2 workers (`run_sweep(..., dask=True)`, in a "
        f"running interpreter; once) | {cluster_200:.2f} s | | | |",
    ]
    with open(a.out, "w") as f:
        f.write("\n".join(out) + "\n")
    print("\n".join(out))


if __name__ == "__main__":
    main()
