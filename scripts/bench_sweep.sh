#!/usr/bin/env bash
# Sweep throughput of the Python client (tworotor_client.sweep, fmpy engine; the native engine
# and a real scheduler are in scripts/bench/native_sweep.py): grid points per second with 1
# and 2 Dask worker processes on the same grid (default 40 points of step:15, stop 10 s, 412
# closed-loop steps each), plus the same points run one by one in-process (no Dask).
# The time of a sweep includes starting and closing its LocalCluster (run_sweep does both);
# the "points/s excl. startup" column runs the grid a second time on an already started
# cluster (scheduler= path), which is what a long sweep approaches.
#
# Needs the FMI 2.0 FMUs (target/fmu/fmi2; built by the project's FMU packaging, not here)
# and a venv with the client's sweep dependencies:
#   python3 -m venv .venv-sweep && .venv-sweep/bin/pip install "dask[distributed]" fmpy \
#       pandas numpy matplotlib tqdm
# Environment: PY (python, default .venv-sweep/bin/python), FMU_DIR, POINTS (kp values x 4 a_c
# values: POINTS/4 must be whole), RUNS (repetitions, the median is printed; default 3).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv-sweep/bin/python}
FMU_DIR=${FMU_DIR:-target/fmu/fmi2}
POINTS=${POINTS:-40}
RUNS=${RUNS:-3}
[ -f "$FMU_DIR/TwoRotorController.fmu" ] || { echo "no FMUs in $FMU_DIR" >&2; exit 1; }
# Dask spawns its workers, which re-import the main module: it must be a file, with a guard.
bench=$(mktemp --suffix=.py)
trap 'rm -f "$bench"' EXIT
cat > "$bench" <<'EOF'
import os, statistics, sys, time
import numpy as np
from dask.distributed import LocalCluster
from tworotor_client import sweep

def main():
    fmu_dir, points, runs = os.path.abspath(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    if points % 4:
        sys.exit("POINTS must be a multiple of 4")
    grid = {"kp": [float(f"{v:.12g}") for v in np.linspace(0.2, 0.8, points // 4)],
            "a_c": [2.0, 4.0, 6.0, 8.0]}
    n = points

    def timed(f):
        ts = []
        for _ in range(runs):
            t0 = time.perf_counter(); f(); ts.append(time.perf_counter() - t0)
        return statistics.median(ts)

    # In-process, one by one (FMUs extracted and loaded once, as a worker does after its first task).
    sweep.run_point(fmu_dir, {}, "step:15", 10.0, engine="fmpy")
    pts = sweep.grid_points(grid)
    t_inproc = timed(lambda: [sweep.run_point(fmu_dir, p, "step:15", 10.0, engine="fmpy") for p in pts])

    rows = [("in-process (no Dask)", "-", t_inproc, n / t_inproc, n / t_inproc)]
    ref = None
    for w in (1, 2):
        t_full = timed(lambda: sweep.run_sweep(fmu_dir, grid, "step:15", workers=w,
                                               progress=False, stop=10.0, engine="fmpy"))
        cl = LocalCluster(n_workers=w, threads_per_worker=1, processes=True, dashboard_address=":0")
        try:
            warm = lambda: sweep.run_sweep(fmu_dir, grid, "step:15", scheduler=cl.scheduler_address,
                                           progress=False, stop=10.0, engine="fmpy")
            df = warm()  # first run on the cluster: workers extract and load the FMUs
            t_warm = timed(warm)
        finally:
            cl.close()
        if ref is None:
            ref = df
        assert df.equals(ref), "results differ between worker counts"
        rows.append((f"Dask LocalCluster", str(w), t_full, n / t_full, n / t_warm))

    print(f"{n} points (kp x a_c), step:15, stop 10 s (412 steps), median of {runs} runs, "
          f"{os.cpu_count()} CPUs")
    print(f"{'runner':<22} {'workers':>7} {'wall s':>8} {'points/s':>9} {'points/s excl. startup':>23}")
    for name, w, t, r, rw in rows:
        print(f"{name:<22} {w:>7} {t:>8.2f} {r:>9.1f} {rw:>23.1f}")
    md = os.environ.get("BENCH_MD")
    if md:
        with open(md, "w") as f:
            f.write(f"Command: `bash scripts/bench_sweep.sh` ({n} points (kp x a_c) of step:15, stop 10 s, "
                    f"412 closed-loop steps each, the FMI 2 FMUs under fmpy; median of {runs} runs; "
                    f"{os.cpu_count()} CPUs).\n\n| runner | workers | wall | points/s | points/s excl. startup |\n|---|---|---|---|---|\n")
            for name, w, t, r, rw in rows:
                f.write(f"| {name} | {w} | {t:.2f} s | {r:.1f} | {rw:.1f} |\n")


if __name__ == "__main__":
    main()
EOF
PYTHONPATH="clients/python${PYTHONPATH:+:$PYTHONPATH}" "$PY" "$bench" "$FMU_DIR" "$POINTS" "$RUNS"
