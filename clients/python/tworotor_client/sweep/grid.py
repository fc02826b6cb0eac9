"""The grid of a sweep: ``--param`` specifications and the Cartesian product of their values."""

from __future__ import annotations

import itertools
import math
from typing import Any, Mapping, Sequence

import numpy as np


class ParamSpecError(ValueError):
    """A malformed --param."""


def parse_param_spec(text: str) -> tuple[str, list[float]]:
    """``NAME=START:STOP:N`` (N evenly spaced values, ends included, rounded to 12 significant
    digits) or ``NAME=V1,V2,...``."""
    if "=" not in text:
        raise ParamSpecError(f"--param '{text}': expected NAME=START:STOP:N or NAME=V1,V2,...")
    name, spec = text.split("=", 1)
    name, spec = name.strip(), spec.strip()
    if not name or any(ch.isspace() for ch in name):
        raise ParamSpecError(f"--param '{text}': missing or malformed parameter name")
    try:
        if ":" in spec:
            parts = spec.split(":")
            if len(parts) != 3:
                raise ValueError
            a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
            if n < 1 or not (math.isfinite(a) and math.isfinite(b)) or (n == 1 and a != b):
                raise ValueError
            # 12 significant digits: 0.6, not linspace's 0.6000000000000001.
            values = [float(f"{v:.12g}") for v in np.linspace(a, b, n)]
        else:
            values = [float(v) for v in spec.split(",")]
            if not values or not all(math.isfinite(v) for v in values):
                raise ValueError
    except ValueError:
        raise ParamSpecError(
            f"--param '{text}': expected NAME=START:STOP:N (numbers, N >= 1 a whole number) "
            "or NAME=V1,V2,..."
        ) from None
    return name, values


def grid_points(grid: Mapping[str, Sequence[Any]]) -> list[dict[str, Any]]:
    """The Cartesian product of ``grid`` in order (the last parameter varies fastest)."""
    names = list(grid)
    values = []
    for n in names:
        vs = list(grid[n])
        if not vs:
            raise ValueError(f"parameter {n}: empty list of values")
        values.append([v.item() if isinstance(v, np.generic) else v for v in vs])
    return [dict(zip(names, combo)) for combo in itertools.product(*values)]
