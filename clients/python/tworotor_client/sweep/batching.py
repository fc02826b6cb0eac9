"""How many points go into one batch (one call of the engine, one Dask task)."""

from __future__ import annotations

import math

#: Work per batch (s): large against Dask's per-task cost (a few ms), small enough that a
#: killed sweep loses little and the last tasks balance over the workers.
TASK_SECONDS = 0.3

#: The smallest Dask task (s of work) that the last tasks of a sweep shrink to: a few ms of
#: Dask's per-task cost stay under a tenth of it.
LAST_TASK_SECONDS = 0.03


def batch_size(point_seconds: float, todo: int, workers: int) -> int:
    """Points per task: about ``TASK_SECONDS`` of work, but at least 4 tasks per worker."""
    by_time = max(1, int(round(TASK_SECONDS / max(point_seconds, 1e-9))))
    by_balance = max(1, math.ceil(todo / (4 * max(workers, 1))))
    return min(by_time, by_balance)


def task_sizes(point_seconds: float, todo: int, workers: int) -> list[int]:
    """The sizes of a sweep's Dask tasks, in the order they go out: ``batch_size`` while much
    work is left, then shrinking with what is left (half of it per worker, down to about
    ``LAST_TASK_SECONDS``), so that the workers run out of work at about the same time."""
    workers = max(workers, 1)
    big = batch_size(point_seconds, todo, workers)
    small = min(big, max(1, int(round(LAST_TASK_SECONDS / max(point_seconds, 1e-9)))))
    sizes, left = [], todo
    while left > 0:
        k = min(left, max(small, min(big, math.ceil(left / (2 * workers)))))
        sizes.append(k)
        left -= k
    return sizes
