"""The engines that run a sweep's points, and one point as a trajectory or a row of metrics.

``native`` (the default) is the ``tworotor`` module's ``SweepPlan``: the Rust master over a
whole batch of points in one call, the GIL released, each loop's instances reset between
points rather than instantiated anew. ``fmpy`` steps the same loop from Python through fmpy's
``FMU2Slave`` (``fmpy_engine``). Both couple like ``tworotor cosim`` and take their parameter
typing, scenarios and metrics from the module, so their metrics agree to 1e-9.

A plan (the FMUs loaded, the parameter names resolved) is made once per process and kept, so
a worker loads each FMU once however many batches it runs.
"""

from __future__ import annotations

import atexit
import os
import threading
from typing import Any, Mapping, Sequence

import numpy as np
import tworotor

from . import fmpy_engine
from .fmus import FmuFiles, fmu_paths, local_paths
from .metrics import METRICS, check_metrics, of_run

#: The engines, the default first.
ENGINES: tuple[str, ...] = ("native", "fmpy")

#: The controller FMU's default sample period (s), the communication step of a point.
DEFAULT_TS: float = tworotor.TS_PAPER

_PLANS: dict[tuple, Any] = {}
_PLANS_LOCK = threading.Lock()


def _clear_plans() -> None:
    _PLANS.clear()


# Registered after the module's own exit handler, so it runs before it: the plans' loops are
# freed before the module unloads the FMUs.
atexit.register(_clear_plans)


def check_engine(engine: str) -> str:
    if engine not in ENGINES:
        raise ValueError(f"unknown engine '{engine}': expected {' or '.join(ENGINES)}")
    return engine


def plan(paths: tuple[str, str], names: Sequence[str]):
    """The ``tworotor.SweepPlan`` of the FMUs at ``paths`` over the parameters ``names``, made
    on first use in this process (a bad name fails here)."""
    key = (os.path.realpath(paths[0]), os.path.realpath(paths[1]), tuple(names))
    p = _PLANS.get(key)
    if p is None:
        with _PLANS_LOCK:
            p = _PLANS.get(key)
            if p is None:
                p = _PLANS[key] = tworotor.SweepPlan(key[0], key[1], list(names))
    return p


def run_batch(fmus: FmuFiles | tuple[str, str], engine: str, names: Sequence[str],
              batch: Sequence[tuple[int, Sequence[Any]]], scenario: str, stop: float | None):
    """One batch (a Dask task, or a chunk of an in-process sweep): the points ``batch`` (grid
    index, values in the order of ``names``); returns (the indices, their metrics as an array
    of shape (points, len(METRICS)))."""
    p = plan(local_paths(fmus), names)
    indices = [i for i, _ in batch]
    values = [list(v) for _, v in batch]
    if check_engine(engine) == "native":
        return indices, p.run(scenario, stop, values)
    return indices, fmpy_engine.metrics(p, scenario, stop, values)


def simulate(
    fmu_dir: str,
    params: Mapping[str, Any] | None = None,
    scenario: str = "step:15",
    stop: float | None = None,
    engine: str = "native",
) -> dict[str, np.ndarray]:
    """One closed-loop run; returns arrays of the samples t_k (k = 0 .. n-1, n = round(stop/Ts)):

    ``t``, ``theta_ref``, ``theta`` (plant, at t_k), ``theta_hat``, ``u``, ``u_R``, ``u_L``
    (controller, computed at t_k), plus ``t_end`` and ``theta_end`` (the plant at t_n).
    ``stop`` defaults to the scenario's length (10 s for step:X, 50 s for paper-steps).
    """
    check_engine(engine)
    params = dict(params or {})
    p = plan(fmu_paths(fmu_dir), list(params))
    point = list(params.values())
    if engine == "native":
        return p.trajectory(scenario, stop, point)
    return fmpy_engine.trajectory(p, scenario, stop, point)


def run_point(
    fmu_dir: str,
    params: Mapping[str, Any],
    scenario: str = "step:15",
    stop: float | None = None,
    metrics: Sequence[str] | str | None = None,
    engine: str = "native",
) -> dict[str, Any]:
    """Runs one closed-loop simulation; returns ``params`` plus the requested metrics (all of
    ``METRICS`` by default)."""
    ms = check_metrics(metrics)
    m = dict(zip(METRICS, of_run(scenario, simulate(fmu_dir, params, scenario, stop, engine))))
    row: dict[str, Any] = dict(params)
    for k in ms:
        row[k] = float(m[k])
    return row
