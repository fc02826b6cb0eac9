"""The reference scenarios of a sweep: the core's (``step:X``, ``paper-steps``), read through
the ``tworotor`` module, so that the paper's step list is written once, in the core."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import tworotor


@dataclass(frozen=True)
class Scenario:
    """A reference scenario: its ``duration`` (natural length, s: a sweep's default stop time)
    and its ``steps``, each change of the reference as (time s, from deg, to deg)."""

    name: str
    duration: float
    steps: tuple[tuple[float, float, float], ...]

    def reference(self, t) -> np.ndarray:
        """theta_ref (deg) at the times ``t`` (s)."""
        return tworotor.reference(self.name, t)


def parse_scenario(text: str) -> Scenario:
    """``step:X`` or ``paper-steps``; a ``ValueError`` naming the problem otherwise."""
    d = tworotor.scenario(text)
    return Scenario(d["name"], float(d["duration"]), tuple(tuple(s) for s in d["steps"]))
