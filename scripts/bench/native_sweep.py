"""Sweep throughput on a real Dask cluster, written as a Markdown fragment for BENCHMARKS.md.

Usage (from the repository root, in .venv with the client and the tworotor module installed):

    .venv/bin/python scripts/bench/native_sweep.py --fmu-dir target/fmu/fmi2 --out FRAGMENT.md \
        [--points 10000] [--runs 3]

A `dask scheduler` and W single-threaded `dask worker` processes on 127.0.0.1 (W = 1 and 2, both
up at once, runs alternating between them), started here and stopped after their runs; on each, `sweep.run_sweep(..., scheduler=ADDRESS)`
over a kp x a_c grid of --points step:15 points (10 s, 412 closed-loop steps each), with the
native engine and with the fmpy engine, batched as the sweep batches by default. Points/s is
points over the wall time of run_sweep (the cluster already up), median of --runs runs (fmpy:
one run). The speedup of 2 workers over 1 is measured in the same invocation, beside what the
machine gives two processes at that moment: the same native points run one by one in 1 process,
then in 2 processes at once, without Dask (the ceiling of the Dask speedup).
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from tworotor_client import sweep


def _burn(args) -> float:
    fmu_dir, k = args
    t0 = time.perf_counter()
    for _ in range(k):
        sweep.run_point(fmu_dir, {"kp": 0.5}, "step:15", 10.0, engine="native")
    return time.perf_counter() - t0


def machine_parallelism(fmu_dir: str, k: int = 1000, runs: int = 3) -> float:
    """Throughput of 2 processes running points at once over 1 process alone (2.0: two free
    cores), median over ``runs`` alternations of the two."""
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    ratios = []
    # Two single-process pools: each process imports and loads the FMUs once, outside the timing.
    with ctx.Pool(1) as a, ctx.Pool(1) as b:
        a.apply(_burn, ((fmu_dir, 20),))
        b.apply(_burn, ((fmu_dir, 20),))
        for _ in range(runs):
            one = a.apply(_burn, ((fmu_dir, k),))
            ra, rb = a.apply_async(_burn, ((fmu_dir, k),)), b.apply_async(_burn, ((fmu_dir, k),))
            ratios.append(2 * one / max(ra.get(), rb.get()))
    return statistics.median(ratios)


class Cluster:
    """`dask scheduler` + `workers` `dask worker` processes on loopback."""

    def __init__(self, workers: int, tmp: str):
        dask = str(Path(sys.executable).with_name("dask"))
        info = Path(tmp) / f"scheduler-{workers}.json"
        quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "cwd": tmp}
        self.procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                                        "--no-dashboard", "--scheduler-file", str(info)], **quiet)]
        for _ in range(workers):
            self.procs.append(subprocess.Popen(
                [dask, "worker", "--scheduler-file", str(info), "--nworkers", "1", "--nthreads",
                 "1", "--host", "127.0.0.1", "--no-dashboard", "--death-timeout", "60"], **quiet))
        deadline = time.monotonic() + 120
        while not info.is_file():
            if time.monotonic() > deadline:
                self.close()
                raise RuntimeError("dask scheduler did not start")
            time.sleep(0.1)
        self.address = json.loads(info.read_text())["address"]
        from dask.distributed import Client

        with Client(self.address, timeout=60) as c:
            c.wait_for_workers(workers, timeout=120)

    def close(self) -> None:
        for p in reversed(self.procs):
            p.terminate()
        for p in self.procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--points", type=int, default=10_000)
    ap.add_argument("--runs", type=int, default=3)
    a = ap.parse_args()
    invocation = " ".join(shlex.quote(x) for x in [os.path.relpath(sys.executable), *sys.argv])
    side = int(round(a.points ** 0.5))
    grid = {"kp": [float(f"{v:.12g}") for v in np.linspace(0.2, 0.8, side)],
            "a_c": [float(f"{v:.12g}") for v in np.linspace(2.0, 8.0, a.points // side)]}
    n = len(grid["kp"]) * len(grid["a_c"])
    fmu_dir = os.path.abspath(a.fmu_dir)
    # One point in-process per engine: the per-point cost without Dask.
    per_point = {}
    for engine in sweep.ENGINES:
        sweep.run_point(fmu_dir, {}, "step:15", 10.0, engine=engine)
        t0 = time.perf_counter()
        for _ in range(50):
            sweep.run_point(fmu_dir, {"kp": 0.5}, "step:15", 10.0, engine=engine)
        per_point[engine] = (time.perf_counter() - t0) / 50
    par = machine_parallelism(fmu_dir)
    res: dict[tuple[str, int], float] = {}
    ratios: dict[str, list[float]] = {e: [] for e in sweep.ENGINES}
    frames = {}
    with tempfile.TemporaryDirectory() as tmp:
        # Both clusters up at once (idle workers cost nothing), the runs alternating between
        # them, so that the load of the moment falls on both sides of each ratio alike.
        clusters = {}
        try:
            for w in (1, 2):
                clusters[w] = Cluster(w, tmp)
            for engine in sweep.ENGINES:
                times: dict[int, list[float]] = {1: [], 2: []}
                for _ in range(a.runs if engine == "native" else 1):
                    for w in (1, 2):
                        t0 = time.perf_counter()
                        frames[(engine, w)] = sweep.run_sweep(
                            fmu_dir, grid, "step:15", scheduler=clusters[w].address,
                            progress=False, stop=10.0, engine=engine)
                        times[w].append(time.perf_counter() - t0)
                    ratios[engine].append(times[1][-1] / times[2][-1])
                for w in (1, 2):
                    res[(engine, w)] = n / statistics.median(times[w])
        finally:
            for c in clusters.values():
                c.close()
    worst = max(float(np.nanmax(np.abs(frames[("native", 2)][m].to_numpy()
                                       - frames[("fmpy", 2)][m].to_numpy())))
                for m in sweep.METRICS)
    out = [
        f"Command: `{invocation}`: {n:,} points (kp x a_c, step:15, 10 s = 412 steps each) on a "
        f"`dask scheduler` with 1 and 2 `dask worker` processes (1 thread each) on 127.0.0.1, "
        f"started by the script, both up at once and the runs alternating between them; points/s "
        f"over the wall time of `run_sweep` on the running cluster (batches of about "
        f"{sweep.TASK_SECONDS} s of work), median of {a.runs} runs (fmpy: 1 run). Machine: {os.cpu_count()} cores, shared with other jobs.",
        "",
        "| engine | one point in-process (ms) | 1 worker (points/s) | 2 workers (points/s) "
        "| 2 workers / 1 worker (median of the pairs; each pair) |",
        "|---|---|---|---|---|",
    ]
    for engine in sweep.ENGINES:
        r1, r2 = res[(engine, 1)], res[(engine, 2)]
        each = ", ".join(f"{x:.2f}" for x in ratios[engine])
        out.append(f"| {engine} | {per_point[engine] * 1e3:.3f} | {r1:,.0f} | {r2:,.0f} | "
                   f"{statistics.median(ratios[engine]):.2f}x ({each}) |")
    out += ["", f"Two processes running points at once without Dask got {par:.2f}x the "
            f"throughput of one in this run (the machine's share for us at that moment; 2.00x "
            f"on two free cores).", "", f"Native over fmpy on 2 workers: {res[('native', 2)] / res[('fmpy', 2)]:.1f}x "
            f"the points/s; largest metric difference between the two engines over the "
            f"{n:,} points: {worst:.1e}."]
    with open(a.out, "w") as f:
        f.write("\n".join(out) + "\n")
    print("\n".join(out))


if __name__ == "__main__":
    main()
