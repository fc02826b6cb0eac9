"""A step sequence's record (progress, step summaries, telemetry joined by rig time), the rule
that says whether the sequence ran to its end, and what one that did not says."""
from __future__ import annotations

import dataclasses
import math
import os
from typing import Any, Dict, List, Optional, Union

import grpc

from .errors import RigError, SequenceIncomplete

#: The statuses a running sequence's stream ends with when it is cut (RunSequence's contract in
#: proto/tworotor/v1/attitude.proto): ABORTED, CANCELLED, UNAVAILABLE (server shutting down).
CUT_CODES = (grpc.StatusCode.ABORTED, grpc.StatusCode.CANCELLED, grpc.StatusCode.UNAVAILABLE)


def completed(progress: List[Dict[str, Any]], n_steps: int) -> bool:
    """True when the stream ended with the final message of the sequence: done, with the
    summary of its last step (index n_steps - 1)."""
    if not progress:
        return False
    last = progress[-1]
    s = last["summary"]
    return bool(last["done"]) and s is not None and s["step"] == n_steps - 1


def incomplete(run: "SequenceRun", n_steps: int, cut: Optional[RigError], st: Optional[Dict[str, Any]]) -> SequenceIncomplete:
    """The error of a sequence that did not run to its end, naming why: the stream's error
    status if it ended with one (``cut``), and the rig's state and latched cause (``st``, the
    status after the end, None if it could not be read)."""
    rows = run.progress
    where = f"after {len(run.summaries)} of {n_steps} steps"
    if rows:
        where += f", rig time {rows[-1]['t_s']:.3f} s"
    cause = st["latched_cause"] if st else ""
    if cut is not None:
        extra = [where]
        if st is not None:
            extra.append(f"rig {st['safety']}")
        if cause and cause not in cut.details:
            extra.append(f"cause: {cause}")
        return SequenceIncomplete(f"{cut.details} ({'; '.join(extra)})", cut.code, run=run)
    why = "the stream ended without the final step's summary"
    if st is not None:
        why = f"the rig is {st['safety']}"
        if cause:
            why += f", cause: {cause}"
        elif st["safety"] == "ARMED":
            why += " (cancelled)"
    return SequenceIncomplete(f"the sequence was cut ({where}): {why}", run=run)


@dataclasses.dataclass
class SequenceRun:
    """Everything a sequence produced (see :meth:`~tworotor_client.Rig.sequence`); for a cut
    sequence, everything received up to the cut."""

    progress: List[Dict[str, Any]]
    summaries: List[Dict[str, Any]]
    telemetry: List[Dict[str, Any]]

    def frame(self):
        """The run as a DataFrame: one row per loop sample with columns t, step, theta_ref,
        theta, theta_hat, tracking_error and, joined from the telemetry by rig time, u, u_R,
        u_L, y_a, y_g, bias_hat (NaN where the telemetry lost the sample)."""
        import pandas as pd

        rows = self.progress
        prog = pd.DataFrame(
            {
                "t": [p["t_s"] for p in rows],
                "step": [p["step"] for p in rows],
                "theta_ref": [p["theta_ref_deg"] for p in rows],
                "theta": [p["theta_deg"] for p in rows],
                "theta_hat": [p["theta_hat_deg"] for p in rows],
                "tracking_error": [p["tracking_error_deg"] for p in rows],
            }
        )
        # A step's summary comes with the first sample of the next step, which is then sent
        # again as progress: keep one row per instant (the later, which has the new step).
        prog = prog.drop_duplicates(subset="t", keep="last").sort_values("t").reset_index(drop=True)
        cols = ["u", "u_R", "u_L", "y_a", "y_g", "bias_hat"]
        if not self.telemetry:
            for c in cols:
                prog[c] = float("nan")
            return prog
        tel = pd.DataFrame(
            {
                "t": [s["t_s"] for s in self.telemetry],
                "u": [s["u"] for s in self.telemetry],
                "u_R": [s["u_r"] for s in self.telemetry],
                "u_L": [s["u_l"] for s in self.telemetry],
                "y_a": [s["y_a_deg"] for s in self.telemetry],
                "y_g": [s["y_g_dps"] for s in self.telemetry],
                "bias_hat": [s["bias_hat_dps"] for s in self.telemetry],
            }
        )
        tel = tel.drop_duplicates(subset="t").sort_values("t").reset_index(drop=True)
        if len(tel) > 1:
            tol = float(tel["t"].diff().median()) / 2.0
        else:
            tol = 1e-6
        return pd.merge_asof(prog, tel, on="t", direction="nearest", tolerance=max(tol, 1e-9))

    def to_csv(self, path: Union[str, os.PathLike]):
        df = self.frame()
        df.to_csv(path, index=False)
        return df


#: Steps smaller than this (deg) get no overshoot figure in the client's output: the core's
#: metrics leave it NaN there (crates/tworotor-core/src/metrics.rs, MIN_PERCENT_STEP).
MIN_OVERSHOOT_STEP_DEG = 1.0


def overshoot_text(s: Dict[str, Any], digits: int = 1) -> str:
    """A step summary's overshoot for people: "12.3 %", or "n/a (step < 1 deg)"."""
    v: Optional[float] = s.get("overshoot_pct")
    if v is None or not math.isfinite(v) or abs(s["to_deg"] - s["from_deg"]) < MIN_OVERSHOOT_STEP_DEG:
        return f"n/a (step < {MIN_OVERSHOOT_STEP_DEG:g} deg)"
    return f"{v:.{digits}f} %"


#: Steps smaller than this (deg) get no settling time from the server (StepSummary's contract).
MIN_SETTLING_STEP_DEG = 0.5


def settling_text(s: Dict[str, Any], digits: int = 2) -> str:
    """A step summary's settling time for people: "1.23 s", "not settled" (the server sends a
    negative time when the response never stayed within 2 % before the step ended), or "n/a"
    for a step under 0.5 deg, which gets no settling time."""
    v: Optional[float] = s.get("settling_time_s")
    if abs(s["to_deg"] - s["from_deg"]) < MIN_SETTLING_STEP_DEG:
        return f"n/a (step < {MIN_SETTLING_STEP_DEG:g} deg)"
    if v is None or not math.isfinite(v) or v < 0:
        return "not settled"
    return f"{v:.{digits}f} s"
