"""``run_sweep``: every point of a grid, in this process when that is quicker, else on Dask.

A sweep first runs a few points here: they check the parameters and time a point. Then it
runs the rest in this process when Dask cannot pay for itself (``workers=1``, one core, or
less than ``IN_PROCESS_SECONDS`` of work left: starting a LocalCluster and its worker
processes costs seconds), and on Dask otherwise (a LocalCluster, or the cluster at
``scheduler``). Either way the points go in batches of about ``batching.TASK_SECONDS`` of work, each one
call of the engine, and every finished batch is appended to the output file at once.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any, Iterable, Mapping, Sequence

from . import cluster
from .batching import batch_size
from .engines import check_engine, run_batch
from .fmus import fmu_paths
from .grid import grid_points
from .metrics import METRICS, check_metrics
from .progress import Progress
from .scenarios import parse_scenario
from .store import Results

#: Below this much work (s, estimated from the timed points) a sweep without a scheduler runs
#: in this process: a LocalCluster takes about 2 s to start its workers on two cores (more when
#: they are busy), and two workers save half the work at best (BENCHMARKS.md, sweeps).
IN_PROCESS_SECONDS = 5.0

#: Points timed here before the rest is placed (after a first one that loads the FMUs).
TIMED_POINTS = 8


def _use_dask(dask: bool | None, workers: int | None, scheduler: str | None, work: float) -> bool:
    if scheduler is not None:
        return True
    if dask is not None:
        return dask
    if (workers or os.cpu_count() or 1) == 1:
        return False
    return work >= IN_PROCESS_SECONDS


def _check(workers, scheduler, batch, dask) -> None:
    if workers is not None and scheduler is not None:
        raise ValueError("give workers or scheduler, not both")
    if workers is not None and int(workers) < 1:
        raise ValueError(f"workers = {workers}: must be at least 1")
    if batch is not None and int(batch) < 1:
        raise ValueError(f"batch = {batch}: must be at least 1")
    if dask is False and scheduler is not None:
        raise ValueError("dask=False runs in this process: give no scheduler")


def sweep_results(
    fmu_dir: str,
    grid: Mapping[str, Sequence[Any]],
    scenario: str = "step:15",
    metrics: Iterable[str] | str | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    stop: float | None = None,
    engine: str = "native",
    out: str | None = None,
    resume: bool = False,
    batch: int | None = None,
    dask: bool | None = None,
) -> Results:
    """``run_sweep`` without building the DataFrame (no pandas import): the finished ``Results``."""
    ms = check_metrics(metrics)
    check_engine(engine)
    parse_scenario(scenario)  # fail before starting anything
    _check(workers, scheduler, batch, dask)
    points = grid_points(grid)
    names = list(grid)
    paths = fmu_paths(os.path.abspath(fmu_dir))
    results = Results(out, names, ms, METRICS, points, resume)
    try:
        todo = [(i, [p[n] for n in names]) for i, p in enumerate(points) if i not in results.rows]
        if resume and out is not None:
            print(f"resuming {out}: {len(results.rows)} of {len(points)} points done, "
                  f"{len(todo)} to run", file=sys.stderr)
        bar = Progress(len(points), len(points) - len(todo), progress)

        def run_here(chunk):
            results.add(*run_batch(paths, engine, names, chunk, scenario, stop))
            bar.update(len(chunk))

        point_seconds = 0.0
        if todo:
            # The first point loads the FMUs and checks the parameters here, before any cluster.
            run_here(todo[:1])
            todo = todo[1:]
        if todo and (batch is None or not (scheduler is not None or dask)):
            # A few more time a point: the batch size and whether Dask pays depend on it.
            timed, todo = todo[:TIMED_POINTS], todo[TIMED_POINTS:]
            t0 = time.perf_counter()
            run_here(timed)
            point_seconds = (time.perf_counter() - t0) / len(timed)
        if todo and _use_dask(dask, workers, scheduler, point_seconds * len(todo)):
            cluster.run(paths, engine, names, todo, scenario, stop, workers, scheduler, batch,
                        point_seconds, results, bar)
        elif todo:
            size = int(batch) if batch is not None else batch_size(point_seconds, len(todo), 1)
            for k in range(0, len(todo), size):
                run_here(todo[k:k + size])
        bar.close()
        return results.finish()
    finally:
        results.close()


def run_sweep(
    fmu_dir: str,
    grid: Mapping[str, Sequence[Any]],
    scenario: str = "step:15",
    metrics: Iterable[str] | str | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    stop: float | None = None,
    engine: str = "native",
    out: str | None = None,
    resume: bool = False,
    batch: int | None = None,
    dask: bool | None = None,
):
    """Runs every point of the Cartesian ``grid`` and returns a DataFrame with one row per
    point, in grid order: the parameters, then the metrics (all of ``METRICS`` by default).

    Where: with ``scheduler="tcp://HOST:PORT"`` on that existing Dask cluster (only the client
    made here is closed; the FMUs go to the workers as bytes, so they need not be at this
    path there). Without it, in this process when Dask does not pay (``workers=1``, one core,
    or under ``IN_PROCESS_SECONDS`` of work), else on a ``LocalCluster(n_workers=workers,
    threads_per_worker=1, processes=True)`` (``workers=None``: Dask's default for this machine)
    started and closed here. ``dask=True`` always uses Dask, ``dask=False`` never.

    Points go out in batches of ``batch`` (default: about ``TASK_SECONDS`` of work, from the
    points timed first, and on Dask at least 4 tasks per worker). With ``out``, every finished
    batch is appended to that CSV at once, and the file is rewritten in grid order at the end;
    ``resume=True`` keeps the points an earlier (killed) run left in ``out`` and runs only the
    others. ``progress``: a progress bar on stderr (tqdm when installed).
    """
    return sweep_results(fmu_dir, grid, scenario, metrics, workers, scheduler, progress, stop, engine,
                         out, resume, batch, dask).frame()
