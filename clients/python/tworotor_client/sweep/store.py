"""The rows of a sweep and its output CSV: rows are appended as batches finish (flushed each
time), so a killed sweep keeps every finished point; ``resume`` reads them back (a line torn by
the kill is dropped), and ``finish`` rewrites the file in grid order.

The CSV is written as pandas' ``to_csv`` writes the same table (floats in full precision, NaN
empty), without pandas: a small sweep does not pay its import.
"""

from __future__ import annotations

import csv
import math
import os
from typing import Any, Iterable, Sequence

import numpy as np


def _key(values: Iterable[Any]) -> tuple:
    """A grid point as a hashable key that a CSV round trip keeps (0 == 0.0 == False)."""
    out = []
    for v in values:
        try:
            out.append(float(v))
        except (TypeError, ValueError):
            out.append(str(v))
    return tuple(out)


def _cell(v: Any) -> str:
    """A value as pandas' ``to_csv`` writes it: floats in full precision, NaN empty."""
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return "" if math.isnan(f) else repr(f)
    return str(v)


class Results:
    """The rows of a sweep (``columns``: the parameters, then the metrics), kept in memory and,
    with a ``path``, appended to that CSV as they arrive."""

    def __init__(self, path: str | None, params: list[str], metrics: list[str],
                 all_metrics: Sequence[str], points: list[dict], resume: bool):
        self.path, self.columns, self.n_params = path, params + metrics, len(params)
        self.points = points
        # Where each requested metric is in a row of all the metrics.
        self._pick = [list(all_metrics).index(m) for m in metrics]
        self.rows: dict[int, list[Any]] = {}
        self._file = None
        if path is None:
            return
        if resume and os.path.exists(path):
            self._read(path)
        # Start the file afresh with the rows kept (a line torn by a kill is dropped).
        self._rewrite()
        self._file = open(path, "a", newline="")
        self._csv = csv.writer(self._file, lineterminator="\n")

    def _rewrite(self) -> None:
        tmp = f"{self.path}.tmp"
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(self.columns)
            for i in sorted(self.rows):
                w.writerow([_cell(v) for v in self.rows[i]])
        os.replace(tmp, self.path)

    def _read(self, path: str) -> None:
        names = self.columns[: self.n_params]
        index = {_key(p[n] for n in names): i for i, p in enumerate(self.points)}
        with open(path, newline="") as f:
            lines = f.read().split("\n")
        complete = lines[:-1] if lines and lines[-1] != "" else lines  # last line torn?
        r = list(csv.reader(complete))
        if not r:
            return
        if r[0] != self.columns:
            raise ValueError(
                f"--resume: {path} has columns {','.join(r[0])}; this sweep writes "
                f"{','.join(self.columns)}"
            )
        for fields in r[1:]:
            if len(fields) != len(self.columns):
                continue
            try:
                vals = [float(x) if x != "" else float("nan") for x in fields]
            except ValueError:
                continue
            i = index.get(_key(vals[: len(names)]))
            if i is not None:
                self.rows[i] = [self.points[i][n] for n in names] + vals[len(names):]

    def add(self, indices: Sequence[int], metrics) -> None:
        """The points ``indices`` with their rows of all the metrics (in ``all_metrics`` order)."""
        names = self.columns[: self.n_params]
        new = []
        for i, m in zip(indices, np.asarray(metrics, dtype=float).tolist()):
            row = [self.points[i][n] for n in names] + [m[k] for k in self._pick]
            self.rows[i] = row
            new.append(row)
        if self._file is not None:
            self._csv.writerows([_cell(v) for v in row] for row in new)
            self._file.flush()

    def finish(self) -> Results:
        """Closes the file and rewrites it in grid order."""
        if self._file is not None:
            self._file.close()
            self._rewrite()
        return self

    def frame(self):
        """The rows in grid order as a pandas DataFrame."""
        import pandas as pd

        return pd.DataFrame([self.rows[i] for i in sorted(self.rows)], columns=self.columns)

    def close(self) -> None:
        if self._file is not None and not self._file.closed:
            self._file.close()
