"""The Dask part of a sweep: a LocalCluster or an existing scheduler, the FMUs sent to every
worker as bytes (so that no worker needs them at the client's path), one task per batch (the
last ones smaller, ``batching.task_sizes``), and each finished task's rows handed to the
results as it completes."""

from __future__ import annotations

import itertools
import math
import time

from .batching import task_sizes
from .engines import run_batch
from .fmus import FmuFiles


def run(paths, engine, names, todo, scenario, stop, workers, scheduler, batch, point_seconds,
        results, bar) -> None:
    """Runs the points ``todo`` (grid index, values) in batches on Dask."""
    from dask.distributed import Client, LocalCluster, as_completed

    local = None
    if scheduler is not None:
        client = Client(scheduler)
    else:
        local = LocalCluster(
            n_workers=None if workers is None else int(workers),
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # any free port: never clashes with a running cluster
        )
        client = Client(local)
    try:
        slots = max(1, sum(client.nthreads().values()))
        if batch is not None:
            sizes = [int(batch)] * math.ceil(len(todo) / int(batch))
        else:
            sizes = task_sizes(point_seconds, len(todo), slots)
        starts = list(itertools.accumulate(sizes, initial=0))
        chunks = [todo[a:b] for a, b in zip(starts, starts[1:])]
        # Once to every worker (and to later ones from there), not once per task.
        fmus = client.scatter(FmuFiles.read(paths), broadcast=True)
        stamp = time.monotonic_ns()
        futures = [
            client.submit(run_batch, fmus, engine, names, c, scenario, stop,
                          key=f"tworotor-sweep-{stamp}-{j}", pure=False)
            for j, c in enumerate(chunks)
        ]
        try:
            for fut in as_completed(futures):
                indices, metrics = fut.result()
                results.add(indices, metrics)
                bar.update(len(indices))
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        client.close()
        if local is not None:
            local.close()
