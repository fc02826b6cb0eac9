"""How many points go into one batch (one call of the engine, one Dask task)."""

from __future__ import annotations

import math

#: Work per batch (s): large against Dask's per-task cost (a few ms), small enough that a
#: killed sweep loses little and the last tasks balance over the workers.
TASK_SECONDS = 0.3


def batch_size(point_seconds: float, todo: int, workers: int) -> int:
    """Points per task: about ``TASK_SECONDS`` of work, but at least 4 tasks per worker."""
    by_time = max(1, int(round(TASK_SECONDS / max(point_seconds, 1e-9))))
    by_balance = max(1, math.ceil(todo / (4 * max(workers, 1))))
    return min(by_time, by_balance)
