"""What one core can do for a sweep: the native master's own cost per communication step (one
long `tworotor.cosim` run of the two FMUs, so that loading and instantiation are spread over
41,200 steps), and the points per second that cost allows for points of a given length.

Shared by scripts/bench/sweep_cli.py and scripts/bench/native_sweep.py, which measure a sweep
against this limit in the same run.
"""

from __future__ import annotations

import os
import time

import numpy as np
import tworotor

#: The steps of one step:15 point of 10 s at Ts = 24.3 ms.
STEPS_PER_POINT = round(10.0 / tworotor.TS_PAPER)


def fmu_paths(fmu_dir: str) -> tuple[str, str]:
    return (os.path.join(fmu_dir, "TwoRotorController.fmu"), os.path.join(fmu_dir, "TwoRotorPlant.fmu"))


def step_seconds(fmu_dir: str, points: int = 100) -> float:
    """Seconds per communication step of one `tworotor.cosim` run as long as ``points``
    points (the FMUs already loaded by a first, short run)."""
    c, p = fmu_paths(fmu_dir)
    tworotor.cosim(c, p, scenario="step:15", stop=1.0, frame=False)
    n = STEPS_PER_POINT * points
    t0 = time.perf_counter()
    tworotor.cosim(c, p, scenario="step:15", stop=n * tworotor.TS_PAPER, frame=False)
    return (time.perf_counter() - t0) / n


def limit_points_per_second(step_s: float) -> float:
    """Points per second on one core at ``step_s`` per step and nothing else."""
    return 1.0 / (STEPS_PER_POINT * step_s)


def square_grid(points: int) -> dict[str, list[float]]:
    """A kp x a_c grid of about ``points`` points (values as `--param NAME=A:B:N` gives them)."""
    side = round(points ** 0.5)
    return {"kp": [float(f"{v:.12g}") for v in np.linspace(0.2, 0.8, side)],
            "a_c": [float(f"{v:.12g}") for v in np.linspace(2.0, 8.0, points // side)]}
