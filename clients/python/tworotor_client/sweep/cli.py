"""``tworotor-client sweep`` (and ``python -m tworotor_client.sweep``): the command line of a
sweep; bad arguments are one line on stderr and exit code 2, found before anything runs."""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from typing import Sequence

from .engines import ENGINES, plan
from .fmus import fmu_paths
from .grid import parse_param_spec
from .metrics import METRICS
from .plot import plot_sweep
from .run import sweep_results

PROG = "tworotor-client sweep"


def add_sweep_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Adds the options of ``tworotor-client sweep`` to ``parser``."""
    parser.add_argument("--fmu-dir", required=True,
                        help="directory with TwoRotorController.fmu and TwoRotorPlant.fmu "
                             "(FMI 2.0), e.g. target/fmu/fmi2")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=START:STOP:N",
                        help="a swept parameter (repeatable): N values from START to STOP, or "
                             "NAME=V1,V2,...; NAME as kp, or controller.kp / plant.viscous")
    parser.add_argument("--scenario", default="step:15",
                        help="step:X or paper-steps (metrics of its first step) "
                             "[default: step:15]")
    parser.add_argument("--metric", default="overshoot", choices=list(METRICS),
                        help="the metric plotted (the CSV has all) [default: overshoot]")
    parser.add_argument("--stop", type=float, default=None,
                        help="stop time (s) [default: the scenario's, 10 s for step:X, "
                             "50 s for paper-steps]")
    g = parser.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local Dask cluster [default: Dask's]; 1 (or a "
                        "sweep of a few seconds of work) runs in this process, without Dask")
    g.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                   help="run on this existing Dask cluster instead of a local one")
    parser.add_argument("--engine", default="native", choices=list(ENGINES),
                        help="native: the tworotor module's Rust master; fmpy: fmpy's FMU2Slave "
                             "from Python (same metrics, to 1e-9) [default: native]")
    parser.add_argument("--batch", type=int, default=None, metavar="N",
                        help="points per batch (one engine call, one Dask task) "
                             "[default: about 0.3 s of work each]")
    parser.add_argument("--out", required=True,
                        help="output CSV, one row per grid point; rows are appended as batches "
                             "finish and the file is put in grid order at the end")
    parser.add_argument("--resume", action="store_true",
                        help="keep the points already in --out (a killed sweep's) and run the rest")
    parser.add_argument("--plot", default=None,
                        help="plot of --metric: a line for 1 parameter, a heatmap for 2")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _fail(msg: str) -> int:
    print(f"{PROG}: error: {msg}", file=sys.stderr)
    return 2


def _checked_grid(args: argparse.Namespace) -> dict[str, list[float]] | str:
    """The grid of the ``--param`` options, or the message of the first bad argument."""
    if not args.param:
        return "give at least one --param NAME=START:STOP:N"
    grid: dict[str, list[float]] = {}
    for spec in args.param:
        try:
            name, values = parse_param_spec(spec)
        except ValueError as e:
            return str(e)
        if name in grid:
            return f"--param {name} given twice"
        grid[name] = values
    if args.workers is not None and args.workers < 1:
        return f"--workers {args.workers}: must be at least 1"
    if args.batch is not None and args.batch < 1:
        return f"--batch {args.batch}: must be at least 1"
    if args.stop is not None and not (math.isfinite(args.stop) and args.stop > 0):
        return f"--stop {args.stop}: must be positive"
    swept = [n for n, v in grid.items() if len(v) > 1]
    if args.plot and len(swept) > 2:
        return f"--plot needs 1 or 2 swept parameters, got {len(swept)} ({', '.join(swept)})"
    try:
        # Names, types, the scenario and the stop time, on the first point, before any run.
        p = plan(fmu_paths(os.path.abspath(args.fmu_dir)), list(grid))
        p.point(args.scenario, args.stop, [v[0] for v in grid.values()])
    except (OSError, ValueError, RuntimeError) as e:
        return str(e)
    return grid


def sweep_main(args: argparse.Namespace) -> int:
    """Runs ``tworotor-client sweep``; returns the exit code (2 for bad arguments)."""
    grid = _checked_grid(args)
    if isinstance(grid, str):
        return _fail(grid)
    n = math.prod(len(v) for v in grid.values())
    t0 = time.perf_counter()
    results = sweep_results(
        os.path.abspath(args.fmu_dir),
        grid,
        scenario=args.scenario,
        metrics=list(METRICS),
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.no_progress,
        stop=args.stop,
        engine=args.engine,
        out=args.out,
        resume=args.resume,
        batch=args.batch,
    )
    dt = time.perf_counter() - t0
    print(f"{n} points in {dt:.2f} s ({n / dt:.1f} points/s, {args.engine} engine) -> {args.out}",
          file=sys.stderr)
    if args.plot:
        swept = [k for k, v in grid.items() if len(v) > 1]
        plot_sweep(results.frame(), swept or list(grid)[:1], args.metric, args.plot,
                   title=f"{args.metric}, {args.scenario}")
        print(f"plot -> {args.plot}", file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m tworotor_client.sweep ...``: the sweep command on its own."""
    parser = argparse.ArgumentParser(prog=PROG, description="Parameter sweep of the two-rotor FMUs")
    add_sweep_arguments(parser)
    return sweep_main(parser.parse_args(argv))
