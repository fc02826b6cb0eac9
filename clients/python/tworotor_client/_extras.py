"""Optional dependencies: a missing one raises an ImportError that names the extra to install."""
from __future__ import annotations

import importlib.util
from typing import Sequence

#: The top-level modules each extra of pyproject.toml brings (top-level: finding them imports
#: nothing, so the check costs no import time).
EXTRAS = {"sweep": ("dask", "distributed", "fmpy", "tworotor")}


class MissingExtra(ImportError):
    """An optional dependency is not installed; the message says which extra brings it."""


def missing(modules: Sequence[str]) -> list:
    out = []
    for m in modules:
        try:
            found = importlib.util.find_spec(m) is not None
        except (ImportError, ValueError):  # a parent package is missing (or blocked)
            found = False
        if not found:
            out.append(m.split(".")[0])
    return out


def require(extra: str, what: str) -> None:
    """Raises :class:`MissingExtra` unless every module of ``extra`` can be imported."""
    gone = missing(EXTRAS[extra])
    if gone:
        raise MissingExtra(
            f"{what} needs the [{extra}] extra (missing: {', '.join(gone)}): "
            f"pip install './clients/python[{extra}]' (or 'tworotor-client[{extra}]')"
        )
