"""Sweep throughput of the engines, and on a real Dask cluster, written as a Markdown fragment
for BENCHMARKS.md (section `native_sweep`).

Usage (from the repository root, in .venv with `./clients/python[sweep]` installed):

    .venv/bin/python scripts/bench/native_sweep.py --fmu-dir target/fmu/fmi2 --out FRAGMENT.md \
        [--points 10000] [--runs 5]

Over a kp x a_c grid of --points step:15 points (10 s, 412 closed-loop steps each):

1. The module's batch call, `tworotor.SweepPlan.run` over all the points in this process,
   against the per-core limit (the native master's own cost per step, sweep_limit.py), the two
   measured back to back in each of --runs rounds.
2. A `dask scheduler` and W single-threaded `dask worker` processes on 127.0.0.1 (W = 1 and 2,
   both up at once), started here and stopped after their runs; on each, `sweep.run_sweep(...,
   scheduler=ADDRESS)` with the native engine, batched as the sweep batches by default. In
   each round, right before the two sweeps, what the machine gives two plain processes at that
   moment: the same points run as batches of the batch call in 1 process, then in 2 processes
   at once, without Dask (the ceiling of the Dask speed-up). Points/s is points over the wall
   time of run_sweep (the cluster already up); medians; ratios are medians of the per-round
   ratios.
3. The fmpy engine on both clusters (one run each), and the largest metric difference between
   the two engines over all the points.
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
import sweep_limit
import tworotor
from tworotor_client import sweep


def _batches(args) -> float:
    """Seconds for ``points`` points run as a sweep worker runs them (batches of ``size``)."""
    fmu_dir, points, size = args
    plan = tworotor.SweepPlan(*sweep_limit.fmu_paths(fmu_dir), ["kp", "a_c"])
    t0 = time.perf_counter()
    for k in range(0, len(points), size):
        plan.run("step:15", 10.0, points[k:k + size])
    return time.perf_counter() - t0


def plain_processes(pools, fmu_dir: str, points, size: int) -> float:
    """Throughput of 2 processes running ``points`` each at once over 1 process alone."""
    a, b = pools
    one = a.apply(_batches, ((fmu_dir, points, size),))
    ra, rb = (p.apply_async(_batches, ((fmu_dir, points, size),)) for p in (a, b))
    return 2 * one / max(ra.get(), rb.get())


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
    import multiprocessing as mp

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--fmu-dir", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--points", type=int, default=10_000)
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--batch-only", action="store_true",
                    help="only part 1 (the batch call against the per-core limit), printed")
    a = ap.parse_args()
    invocation = " ".join(shlex.quote(x) for x in [os.path.relpath(sys.executable), *sys.argv])
    grid = sweep_limit.square_grid(a.points)
    n = len(grid["kp"]) * len(grid["a_c"])
    values = [[p["kp"], p["a_c"]] for p in sweep.grid_points(grid)]
    fmu_dir = os.path.abspath(a.fmu_dir)

    # 1. The batch call against the per-core limit.
    plan = tworotor.SweepPlan(*sweep_limit.fmu_paths(fmu_dir), ["kp", "a_c"])
    plan.run("step:15", 10.0, values[:50])
    limits, batch = [], []
    for _ in range(a.runs):
        limits.append(sweep_limit.limit_points_per_second(sweep_limit.step_seconds(fmu_dir)))
        t0 = time.perf_counter()
        plan.run("step:15", 10.0, values)
        batch.append(n / (time.perf_counter() - t0))
    batch_ratio = statistics.median(b / lim for b, lim in zip(batch, limits))
    if a.batch_only:
        print(f"{invocation}: {n:,} points, {a.runs} rounds: batch / limit median "
              f"**{batch_ratio:.3f}** (rounds: "
              + ", ".join(f"{b / lim:.2f} = {b:,.0f} / {lim:,.0f} points/s"
                          for b, lim in zip(batch, limits)) + ")")
        return
    # Per point in-process, for the engines' table (the batch call; fmpy one point at a time).
    per_point = {"native": n / statistics.median(batch) * 1.0, "fmpy": 0.0}
    sweep.run_point(fmu_dir, {}, "step:15", 10.0, engine="fmpy")
    t0 = time.perf_counter()
    for v in values[:50]:
        sweep.run_point(fmu_dir, {"kp": v[0], "a_c": v[1]}, "step:15", 10.0, engine="fmpy")
    per_point["fmpy"] = (time.perf_counter() - t0) / 50
    per_point["native"] = 1.0 / statistics.median(batch)

    # 2. and 3. Real clusters, with the plain-process ceiling in each round.
    size = sweep.batch_size(per_point["native"], n, 2)
    times: dict[tuple[str, int], list[float]] = {(e, w): [] for e in sweep.ENGINES for w in (1, 2)}
    plain, dask_ratio, frames = [], [], {}
    ctx = mp.get_context("spawn")
    with tempfile.TemporaryDirectory() as tmp, ctx.Pool(1) as pa, ctx.Pool(1) as pb:
        for p in (pa, pb):  # each process imports and loads the FMUs once, outside the timing
            p.apply(_batches, ((fmu_dir, values[:20], 20),))
        clusters = {}
        try:
            for w in (1, 2):
                clusters[w] = Cluster(w, tmp)
            for engine in sweep.ENGINES:
                for _ in range(a.runs if engine == "native" else 1):
                    if engine == "native":
                        plain.append(plain_processes((pa, pb), fmu_dir, values[: n // 2], size))
                    for w in (1, 2):
                        t0 = time.perf_counter()
                        frames[(engine, w)] = sweep.run_sweep(
                            fmu_dir, grid, "step:15", scheduler=clusters[w].address,
                            progress=False, stop=10.0, engine=engine)
                        times[(engine, w)].append(time.perf_counter() - t0)
                    if engine == "native":
                        dask_ratio.append(times[(engine, 1)][-1] / times[(engine, 2)][-1])
        finally:
            for c in clusters.values():
                c.close()
    rate = {k: n / statistics.median(v) for k, v in times.items()}
    of_plain = statistics.median(d / p for d, p in zip(dask_ratio, plain))
    worst = max(float(np.nanmax(np.abs(frames[("native", 2)][m].to_numpy()
                                       - frames[("fmpy", 2)][m].to_numpy())))
                for m in sweep.METRICS)
    out = [
        f"Command: `{invocation}`: {n:,} points (kp x a_c, step:15, 10 s = "
        f"{sweep_limit.STEPS_PER_POINT} steps each); {a.runs} rounds (fmpy: 1), medians, ratios "
        f"the medians of the per-round ratios. Machine: {os.cpu_count()} cores, shared with "
        f"other jobs.",
        "",
        "| what | points/s | against | ratio | target |",
        "|---|---|---|---|---|",
        f"| the per-core limit: the native master alone, one `tworotor.cosim` run of "
        f"{100 * sweep_limit.STEPS_PER_POINT:,} steps | {statistics.median(limits):,.0f} | | | |",
        f"| `tworotor.SweepPlan.run`, all {n:,} points in one call | {statistics.median(batch):,.0f} "
        f"| the limit | **{batch_ratio:.2f}** | >= 0.80 |",
        f"| `run_sweep` on a `dask scheduler` with 1 `dask worker` | {rate[('native', 1)]:,.0f} | | | |",
        f"| the same with 2 workers | {rate[('native', 2)]:,.0f} | 1 worker | "
        f"{statistics.median(dask_ratio):.2f}x ({', '.join(f'{x:.2f}' for x in dask_ratio)}) | |",
        f"| two plain processes running batches at once, without Dask | | one process | "
        f"{statistics.median(plain):.2f}x ({', '.join(f'{x:.2f}' for x in plain)}) | |",
        f"| Dask's 2-worker speed-up over the plain processes' | | | **{of_plain:.2f}** | >= 0.95 |",
        "",
        "| engine | one point in-process (ms) | 1 worker (points/s) | 2 workers (points/s) |",
        "|---|---|---|---|",
    ]
    for engine in sweep.ENGINES:
        out.append(f"| {engine} | {per_point[engine] * 1e3:.3f} | {rate[(engine, 1)]:,.0f} | "
                   f"{rate[(engine, 2)]:,.0f} |")
    out += ["", f"Native over fmpy on 2 workers: {rate[('native', 2)] / rate[('fmpy', 2)]:.1f}x "
            f"the points/s; largest metric difference between the two engines over the "
            f"{n:,} points: {worst:.1e}. Batches of {size} points on Dask (about "
            f"{sweep.TASK_SECONDS} s of work each)."]
    with open(a.out, "w") as f:
        f.write("\n".join(out) + "\n")
    print("\n".join(out))


if __name__ == "__main__":
    main()
