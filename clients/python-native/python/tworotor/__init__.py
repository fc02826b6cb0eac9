"""tworotor: the project's Rust core and native FMI master, natively from Python.

The names follow the ``tworotor`` command line: ``estimate`` (``tworotor estimate``),
``design``/``analyze`` (``tworotor design [--analyze]``), ``simulate`` (``tworotor simulate``),
``cosim`` (``tworotor cosim``). Every function runs the same Rust code as the CLI, with the GIL
released; a value the core refuses is a ``ValueError`` whose message names the parameter and
its limit (the CLI's message), an FMU that cannot be loaded or stepped is ``FmiError``.

For parameter sweeps (``tworotor_client.sweep`` builds on these): the core's reference
scenarios (``scenario``, ``reference``), its metrics (``step_metrics``, ``sweep_metrics``) and
``SweepPlan``, the native master over a batch of points in one call.
"""

from __future__ import annotations

import atexit
import os
from typing import Any, Mapping, Sequence

import numpy as np

from . import _native
from ._native import METRICS, TS_PAPER, FmiError, SweepPlan

__all__ = [
    "estimate", "design", "analyze", "simulate", "identify", "cosim", "variables", "scenario",
    "reference", "step_metrics", "sweep_metrics", "SweepPlan", "FmiError", "TS_PAPER", "METRICS",
]

#: The run columns of ``simulate`` (the CLI's ``--out`` CSV).
RUN_COLUMNS = tuple(_native.RUN_COLUMNS)

atexit.register(_native.clear_cache)


def _samples(name: str, x: Any) -> np.ndarray:
    """``x`` as a 1-D float64 array: the caller's own memory when it already is one."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D array of samples, got shape {a.shape}")
    return a


def estimate(y_a, y_g, filter: str = "cf", ts: float = TS_PAPER, **params: float) -> np.ndarray:
    """theta_hat (deg) of an estimator over accelerometer angles ``y_a`` (deg) and gyro rates
    ``y_g`` (deg/s) sampled every ``ts`` s, started from the first sample (as ``tworotor
    estimate``).

    ``filter``: ``cf`` (complementary), ``kf`` (Kalman), ``ikf`` (indirect Kalman), ``bkf``
    (bias Kalman). ``params``: ``a_c`` (rad/s), ``q`` ((deg/s^2)^2 s), ``r_a`` (deg^2), ``r_g``
    ((deg/s)^2), ``q_bias`` ((deg/s)^2/s); unset ones take the CLI's defaults. Inputs may be
    any float array-like; float64 arrays (strided or not) are read in place.
    """
    return _native.estimate(_samples("y_a", y_a), _samples("y_g", y_g), filter, ts, **params)


def _model(model: Any):
    """A rig model argument as the native module takes it: a path, or the model dict."""
    if model is None or isinstance(model, dict):
        return model
    return str(model)


def design(alpha1: float = 2.6, tau: float | None = None, model: Any = None) -> dict:
    """CRA gains for ``alpha1`` (eq. 17's ratios; with ``tau``, tau, alpha_1 and alpha_2
    imposed), with their analysis: the dict of ``tworotor design --json``. ``model``: a
    rig-model.toml path or an identification's ``model`` dict; the gains are then for its
    linear part and ``"nonlinear"`` says what its other terms do to a 15 deg step (as
    ``tworotor design --model``)."""
    return _native.design(alpha1, tau, _model(model))


def analyze(kd: float, kp: float, ki: float) -> dict:
    """The closed loop of gains kd, kp, ki: the dict of ``tworotor design --analyze kd,kp,ki
    --json``."""
    return _native.analyze(kd, kp, ki)


def simulate(scenario: str = "step:15", **settings: Any):
    """The closed loop of ``tworotor simulate`` as a pandas DataFrame with the CLI's run columns
    (``t, theta_ref, theta, theta_hat, y_a, y_g, u, u_R, u_L``); ``df.attrs`` holds the CLI's
    ``--json`` summary (``steps``, ``estimation``, ``max_abs_u``, ``n``, ``ts``).

    ``settings`` are the CLI's options in Python spelling: ``filter``, ``a_c``, ``q``, ``r_a``,
    ``r_g``, ``q_bias``, ``gains`` ("kd,kp,ki" or three numbers), ``structure`` (``pi-d`` or
    ``i-pd``), ``nonlinear``, ``gyro_bias``, ``gyro_bias_rw``, ``lever_arm``, ``noise`` (the
    CLI's ``--no-noise`` is ``noise=False``), ``ts``, ``duration``, ``seed``, and ``model``
    (``--model``: a rig-model.toml path or an identification's ``model`` dict).
    """
    import pandas as pd

    if "model" in settings:
        settings["model"] = _model(settings["model"])
    cols, summary = _native.simulate(scenario, **settings)
    df = pd.DataFrame({k: cols[k] for k in RUN_COLUMNS}, copy=False)
    df.attrs.update(summary)
    return df


def _flight(f: Any, i: int):
    """A flight argument: a path stays a path (the native reader names its lines), a DataFrame
    or a mapping of columns becomes (name, {column: list})."""
    if isinstance(f, (str, bytes)) or hasattr(f, "__fspath__"):
        return str(f)
    name = getattr(f, "attrs", {}).get("name", f"flight {i + 1}") if hasattr(f, "attrs") else f"flight {i + 1}"
    cols = {str(k): np.asarray(f[k], dtype=np.float64).tolist() for k in f.keys()
            if str(k) != "safety" and np.issubdtype(np.asarray(f[k]).dtype, np.number)}
    return (name, cols)


def identify(flights, validate=(), *, start: Any = None, window: float = 5.0, max_delay: int = 3,
             significance: float = 2.0, effects: Sequence[str] | None = None) -> dict:
    """The rig model fitted to closed-loop flights, as ``tworotor identify --log ... --json``.

    ``flights`` and ``validate`` (held out): run CSV or log-export paths, DataFrames or
    mappings with columns ``t, theta, y_g, u_R, u_L`` (optionally ``theta_ref``; the export's
    ``t_s, theta_deg, ...`` names work too; a DataFrame's ``attrs["name"]`` names it).
    ``start``: the start model (path or dict), default Table 2. ``effects``: the terms to try
    (default all).

    Returns a dict: ``model`` (the model dict, which ``simulate(model=...)`` and
    ``design(model=...)`` take), ``toml`` (the rig-model.toml text), the report's tables as
    DataFrames: ``parameters`` (name, value, se, unit, status, reason), ``flights`` (rms,
    explained_pct, rms_start, ... per flight), ``correlations`` (a, b, r), ``traces`` (one
    DataFrame per flight: t, theta, fitted, start), and ``log`` (the procedure's decisions).
    """
    import pandas as pd

    if isinstance(flights, (str, bytes)) or hasattr(flights, "__fspath__") or hasattr(flights, "keys"):
        flights = [flights]
    if isinstance(validate, (str, bytes)) or hasattr(validate, "__fspath__") or hasattr(validate, "keys"):
        validate = [validate]
    fl = [_flight(f, i) for i, f in enumerate(flights)]
    vl = [_flight(f, len(fl) + i) for i, f in enumerate(validate)]
    r = _native.identify(fl, vl, start=_model(start), window=window, max_delay=max_delay,
                         significance=significance, effects=None if effects is None else list(effects))
    r["parameters"] = pd.DataFrame(r["parameters"])
    r["flights"] = pd.DataFrame(r["flights"])
    r["correlations"] = pd.DataFrame(r["correlations"], columns=["a", "b", "r"])
    r["traces"] = {
        tr["name"]: pd.DataFrame({"t": tr["t"], "theta": tr["theta"], "fitted": tr["fitted"],
                                  "start": tr["start"]})
        for tr in r["traces"]
    }
    return r


def _reference(scenario: Any):
    """A scenario name or the path of a CSV table (read by the native master, as ``tworotor
    cosim --scenario`` reads it), or a table with column ``t`` (DataFrame or mapping of
    columns) as (input names, rows)."""
    if isinstance(scenario, (str, bytes)) or hasattr(scenario, "__fspath__"):
        return os.fsdecode(scenario)
    import pandas as pd

    table = pd.DataFrame(scenario)
    if len(table.columns) < 2 or table.columns[0] != "t":
        raise ValueError(
            f"scenario table: header must be t,<input>,...; got {','.join(map(str, table.columns))}"
        )
    rows = table.to_numpy(dtype=np.float64)
    return ([str(c) for c in table.columns[1:]], rows.tolist())


def _text(v: Any) -> str:
    if isinstance(v, (bool, np.bool_)):
        return "true" if v else "false"
    if isinstance(v, (float, np.floating)):
        return repr(float(v))
    return str(v)


def cosim(
    controller=None,
    plant=None,
    *,
    ssp=None,
    scenario: Any = "paper-steps",
    stop: float,
    step: float = TS_PAPER,
    connect: Sequence[str] | Mapping[str, str] = (),
    set: Mapping[str, Any] | None = None,
    frame: bool = True,
):
    """A co-simulation by the native master, as ``tworotor cosim``: ``controller=``/``plant=``
    FMUs (instances ``controller`` and ``plant``, outputs connected to the inputs of the same
    name unless ``connect`` is given), or ``ssp=`` a system. ``scenario``: ``step:X``,
    ``paper-steps``, or a table with column ``t`` (DataFrame, dict of columns, CSV path).
    ``connect``: ``"from=to"`` strings or a mapping; ``set``: ``{"plant.noise": True, ...}``.

    Returns a DataFrame with ``time`` and ``<instance>.<variable>`` for every Real (FMI 3
    Float64) output (outputs of the other types are not returned; ``tworotor cosim --out``
    writes them), one row at t = 0 and one after each communication point (``frame=False``: the
    column names and the 2-D array). An FMU that ends the simulation early stops the rows there
    with a ``RuntimeWarning`` naming it. Loaded FMUs are cached per process (keyed by path, time and size).
    """
    if isinstance(connect, Mapping):
        pairs = [f"{f}={t}" for f, t in connect.items()]
    else:
        pairs = [str(c) for c in connect]
    sets = [(str(k), _text(v)) for k, v in (set or {}).items()]
    names, data = _native.cosim(
        None if controller is None else str(controller),
        None if plant is None else str(plant),
        ssp=None if ssp is None else str(ssp),
        scenario=_reference(scenario),
        stop=stop,
        step=step,
        connect=pairs,
        set=sets,
    )
    if not frame:
        return names, data
    import pandas as pd

    return pd.DataFrame(data, columns=names, copy=False)


def variables(path) -> list[dict]:
    """The variables of an FMU: dicts of name, type, causality, variability, start."""
    keys = ("name", "type", "causality", "variability", "start")
    return [dict(zip(keys, v)) for v in _native.variables(str(path))]


def scenario(name: str) -> dict:
    """The core's reference scenario ``name`` (``step:X``: 0 until 1 s, then X deg;
    ``paper-steps``: the paper's sequence of Fig. 13): a dict of ``name``, ``duration`` (its
    natural length, s) and ``steps``, each change of the reference as (time s, from deg, to
    deg)."""
    return _native.scenario(name)


def reference(name: str, t) -> np.ndarray:
    """theta_ref (deg) of the scenario ``name`` at the times ``t`` (s)."""
    return _native.reference(name, _samples("t", t))


def step_metrics(t, y, t_step: float, t_end: float, frm: float, to: float) -> dict:
    """The core's metrics of the step ``frm -> to`` at ``t_step`` over the samples ``y`` at
    times ``t`` in [t_step, t_end): ``overshoot`` (%, NaN for a step under 1 deg), ``settling``
    (2 % settling time after the step, s; NaN if not settled) and ``iae`` (deg s); all NaN for
    a zero step or an empty window."""
    return _native.step_metrics(_samples("t", t), _samples("y", y), t_step, t_end, frm, to)


def sweep_metrics(scenario: str, t, theta, theta_hat) -> dict:
    """The metrics of one closed-loop run of ``scenario`` sampled at ``t``: those of
    ``step_metrics`` for the scenario's first step over its window (until the next step or
    the end of the run), and ``P`` (eq. 6, sum of (theta_hat - theta)^2 over the run)."""
    return _native.sweep_metrics(
        scenario, _samples("t", t), _samples("theta", theta), _samples("theta_hat", theta_hat)
    )
