"""The metrics a sweep point reports, computed by the core through the ``tworotor`` module:

- ``overshoot``: overshoot beyond the target, percent of the step size (0 when there is none;
  NaN for a step under 1 deg, as the core reports it);
- ``settling``: 2 % settling time (s after the step): the time after which theta stays within
  2 % of the step size of the target until the end of the step's window; NaN if it is still
  outside at the window's last sample;
- ``iae``: integral of |target - theta| over the window (deg s, rectangle rule);
- ``P``: the estimation index of the paper's eq. (6), sum over all samples of the run of
  (theta_hat - theta)^2 (deg^2).

The step metrics are those of the scenario's FIRST step (for ``paper-steps`` 0 -> -15 deg at
t = 10 s), over its window: until the next step, or to the end of the run.
"""

from __future__ import annotations

from typing import Iterable

import numpy as np
import tworotor

#: The metrics a point reports, in column order.
METRICS: tuple[str, ...] = tuple(tworotor.METRICS)


def check_metrics(metrics: Iterable[str] | str | None) -> list[str]:
    """The requested metrics as a list (all of ``METRICS`` for None), each one checked."""
    if metrics is None:
        return list(METRICS)
    if isinstance(metrics, str):
        metrics = [metrics]
    ms = list(metrics)
    for m in ms:
        if m not in METRICS:
            raise ValueError(f"unknown metric '{m}': expected one of {', '.join(METRICS)}")
    return ms


def step_metrics(t, y, t_step: float, t_end: float, frm: float, to: float) -> dict[str, float]:
    """Overshoot (%), 2 % settling time (s, NaN if not settled) and IAE of the step
    ``frm -> to`` at ``t_step`` over the samples in [t_step, t_end) (the core's)."""
    return tworotor.step_metrics(t, y, t_step, t_end, frm, to)


def of_run(scenario: str, run) -> np.ndarray:
    """The metrics of one run (``t``, ``theta``, ``theta_hat`` arrays), in ``METRICS`` order."""
    m = tworotor.sweep_metrics(scenario, run["t"], run["theta"], run["theta_hat"])
    return np.array([m[k] for k in METRICS])
