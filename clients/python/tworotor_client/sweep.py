"""Parameter sweeps of the two-rotor closed loop over the project's FMUs, on Dask.

One grid point is one closed-loop co-simulation of ``TwoRotorController.fmu`` and
``TwoRotorPlant.fmu`` (FMI 2.0 co-simulation), stepped by one of two engines: ``native`` (the
default: the Rust master of the ``tworotor`` module, ``pip install ./clients/python-native``)
or ``fmpy`` (fmpy's ``FMU2Slave`` driven from Python). Both couple exactly like ``tworotor
cosim`` and ``tworotor simulate`` (Gauss-Seidel, controller first, communication step = the
controller's ``Ts``, 0.0243 s by default), and their metrics agree to 1e-9:

    at t_k = k * Ts, k = 0 .. round(stop / Ts) - 1:
        controller.theta_ref = reference(t_k)
        controller.y_a, controller.y_g = plant.y_a, plant.y_g   (the plant's outputs at t_k)
        controller.doStep(t_k, Ts)
        plant.u_R, plant.u_L = controller.u_R, controller.u_L
        plant.doStep(t_k, Ts)

Sample k records t_k, the reference, the plant's ``theta`` at t_k (before its step: the
unquantized encoder truth) and the controller's ``theta_hat`` computed at t_k, which is the
sampling of ``tworotor simulate`` (which records the quantized encoder angle instead).

Metrics (the definitions of the core's ``crates/tworotor-core/src/metrics.rs``, on the plant's ``theta``):

- ``overshoot``: overshoot beyond the target, percent of the step size (0 when there is none);
- ``settling``: 2 % settling time (s after the step): the time after which theta stays within
  2 % of the step size of the target until the end of the step's window; NaN if it is still
  outside at the window's last sample;
- ``iae``: integral of |target - theta| over the window (deg s, rectangle rule);
- ``P``: the estimation index of the paper's eq. (6), sum over all samples of the run of
  (theta_hat - theta)^2 (deg^2).

Scenarios: ``step:X`` (0 until t = 1 s, then X deg; default stop 10 s) and ``paper-steps``
(0, -15, 0, 15, 0 deg for 10 s each; default stop 50 s). For ``paper-steps`` the step metrics
(overshoot, settling, iae) are those of the FIRST step, 0 -> -15 deg at t = 10 s, over its
window [10 s, 20 s); ``P`` is always over the whole run.

Parameters are given by name. A bare name (``kp``, ``viscous``) is applied to every FMU that
has a parameter of that name (``r_a``, ``r_g`` and ``u_nom`` exist in both, and are set in
both); a prefixed name (``controller.kp``, ``plant.r_a``) is applied to that FMU only. Values
are converted to the variable's type: Real -> float, Integer -> int (must be integral),
Boolean -> bool (true/false, 1/0).

The FMUs are extracted once per process (cached by path in a module-level dict) and every
point gets fresh FMU instances, so a point's result depends only on its arguments: the same
point gives bit-identical metrics in-process and on any Dask worker.

On Dask, points go out in batches of about ``TASK_SECONDS`` of work per task, and with an output
file every finished batch is appended to it at once (``run_sweep(out=..., resume=...)``).
Running on an existing Dask cluster (``scheduler="tcp://HOST:8786"``) needs, on every worker,
this package, the ``tworotor`` module (or fmpy for ``engine="fmpy"``), numpy, and the FMU
directory at the same path (or a shared file system).
"""

from __future__ import annotations

import argparse
import atexit
import itertools
import math
import os
import shutil
import sys
import threading
import time as _time
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from . import _sweep_extra  # noqa: F401  (raises MissingExtra naming the [sweep] extra)

__all__ = [
    "METRICS",
    "ENGINES",
    "TASK_SECONDS",
    "batch_size",
    "Scenario",
    "parse_scenario",
    "parse_param_spec",
    "grid_points",
    "simulate",
    "run_point",
    "run_sweep",
    "plot_sweep",
    "add_sweep_arguments",
    "sweep_main",
    "main",
]

#: The metrics a point reports, in column order.
METRICS: tuple[str, ...] = ("overshoot", "settling", "iae", "P")

CONTROLLER_FILE = "TwoRotorController.fmu"
PLANT_FILE = "TwoRotorPlant.fmu"
INSTANCES = ("controller", "plant")
DEFAULT_TS = 0.0243


# --------------------------------------------------------------------------------------------
# Scenarios


@dataclass(frozen=True)
class Scenario:
    """A piecewise-constant reference: ``levels`` are (start time, value) pairs in time order."""

    name: str
    levels: tuple[tuple[float, float], ...]
    default_stop: float

    def reference(self, t: float) -> float:
        v = 0.0
        for t0, x in self.levels:
            if t >= t0 - 1e-12:
                v = x
            else:
                break
        return v

    def steps(self) -> list[tuple[float, float, float]]:
        """(time, from, to) of each change of the reference."""
        out = []
        for (_, a), (t1, b) in zip(self.levels, self.levels[1:]):
            if a != b:
                out.append((t1, a, b))
        return out


def parse_scenario(text: str) -> Scenario:
    """``step:X`` (0 until 1 s, then X deg) or ``paper-steps`` (0, -15, 0, 15, 0; 10 s each)."""
    s = text.strip()
    if s.startswith("step:"):
        x = s[len("step:"):].strip()
        try:
            a = float(x)
        except ValueError:
            raise ValueError(f"scenario '{text}': '{x}' is not a number of degrees") from None
        if not (math.isfinite(a) and abs(a) <= 90.0):
            raise ValueError(f"scenario '{text}': the step must satisfy |X| <= 90 deg")
        return Scenario(s, ((0.0, 0.0), (1.0, a)), 10.0)
    if s == "paper-steps":
        vals = (0.0, -15.0, 0.0, 15.0, 0.0)
        return Scenario(s, tuple((10.0 * i, v) for i, v in enumerate(vals)), 50.0)
    raise ValueError(f"unknown scenario '{text}': expected step:X or paper-steps")


# --------------------------------------------------------------------------------------------
# FMU cache (one extraction per process and path)


@dataclass
class _Var:
    vr: int
    type: str  # "Real", "Integer", "Boolean", "String", "Enumeration"
    causality: str
    variability: str


@dataclass
class _Model:
    path: str
    unzipdir: str
    guid: str
    model_identifier: str
    fmi_version: str
    variables: dict[str, _Var]
    start: dict[str, Any]
    slaves: dict[int, Any] = field(default_factory=dict)  # thread id -> FMU2Slave (dll loaded)


_CACHE: dict[str, _Model] = {}
_CACHE_LOCK = threading.Lock()


def _cleanup() -> None:
    for m in list(_CACHE.values()):
        shutil.rmtree(m.unzipdir, ignore_errors=True)
    _CACHE.clear()


atexit.register(_cleanup)


def _load(path: str) -> _Model:
    """The extracted FMU at ``path``, extracting it on first use in this process."""
    key = os.path.realpath(path)
    m = _CACHE.get(key)
    if m is not None:
        return m
    with _CACHE_LOCK:
        m = _CACHE.get(key)
        if m is not None:
            return m
        from fmpy import extract, read_model_description

        if not os.path.isfile(key):
            raise FileNotFoundError(f"no FMU at {path}")
        md = read_model_description(key)
        if md.fmiVersion != "2.0" or md.coSimulation is None:
            raise ValueError(
                f"{path}: FMI {md.fmiVersion} (co-simulation: {md.coSimulation is not None}); "
                "the sweep needs FMI 2.0 co-simulation FMUs (target/fmu/fmi2)"
            )
        variables: dict[str, _Var] = {}
        start: dict[str, Any] = {}
        for v in md.modelVariables:
            variables[v.name] = _Var(v.valueReference, v.type, v.causality, v.variability)
            if v.start is not None:
                start[v.name] = v.start
        unzipdir = extract(key)
        m = _Model(
            key,
            unzipdir,
            md.guid,
            md.coSimulation.modelIdentifier,
            md.fmiVersion,
            variables,
            start,
        )
        _CACHE[key] = m
        return m


def _slave(m: _Model):
    """This thread's FMU2Slave of model ``m``, its shared library loaded once."""
    tid = threading.get_ident()
    s = m.slaves.get(tid)
    if s is None:
        from fmpy.fmi2 import FMU2Slave

        s = FMU2Slave(
            guid=m.guid,
            unzipDirectory=m.unzipdir,
            modelIdentifier=m.model_identifier,
            instanceName=os.path.splitext(os.path.basename(m.path))[0],
        )
        m.slaves[tid] = s
    return s


def _fmu_paths(fmu_dir: str) -> tuple[str, str]:
    """The controller and plant FMUs of ``fmu_dir`` (or of its ``fmi2/`` subdirectory)."""
    for d in (fmu_dir, os.path.join(fmu_dir, "fmi2")):
        c, p = os.path.join(d, CONTROLLER_FILE), os.path.join(d, PLANT_FILE)
        if os.path.isfile(c) and os.path.isfile(p):
            return c, p
    raise FileNotFoundError(
        f"{fmu_dir}: expected {CONTROLLER_FILE} and {PLANT_FILE} (FMI 2.0) in it or in its fmi2/"
    )


# --------------------------------------------------------------------------------------------
# Parameters


def _convert(name: str, var: _Var, value: Any) -> Any:
    t = var.type
    if t == "Real":
        try:
            return float(value)
        except (TypeError, ValueError):
            raise ValueError(f"parameter {name}: {value!r} is not a number") from None
    if t in ("Integer", "Enumeration"):
        if isinstance(value, str):
            value = value.strip()
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"parameter {name} (Integer): {value!r} is not a number") from None
        if not (math.isfinite(f) and f == round(f)):
            raise ValueError(f"parameter {name} (Integer): {value!r} is not an integer")
        return int(round(f))
    if t == "Boolean":
        if isinstance(value, str):
            v = value.strip().lower()
            if v in ("true", "1", "yes", "on"):
                return True
            if v in ("false", "0", "no", "off"):
                return False
            raise ValueError(f"parameter {name} (Boolean): {value!r} is not true/false")
        if isinstance(value, (bool, np.bool_)):
            return bool(value)
        try:
            f = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"parameter {name} (Boolean): {value!r} is not true/false") from None
        if f in (0.0, 1.0):
            return f == 1.0
        raise ValueError(f"parameter {name} (Boolean): {value!r} is not 0/1")
    raise ValueError(f"parameter {name}: variables of type {t} are not supported")


def _resolve(models: Mapping[str, _Model], params: Mapping[str, Any]):
    """{instance: [(variable name, _Var, converted value)]} for ``params``."""
    out: dict[str, list[tuple[str, _Var, Any]]] = {k: [] for k in models}
    for name, value in params.items():
        if "." in name:
            inst, var = name.split(".", 1)
            if inst not in models:
                raise ValueError(
                    f"parameter {name}: unknown instance '{inst}' (expected controller or plant)"
                )
            targets = [inst] if var in models[inst].variables else []
        else:
            var = name
            targets = [i for i, m in models.items() if var in m.variables]
        if not targets:
            raise ValueError(f"unknown parameter '{name}'")
        for inst in targets:
            v = models[inst].variables[var]
            if v.causality != "parameter":
                raise ValueError(
                    f"{inst}.{var} is a {v.causality} variable, not a parameter"
                )
            out[inst].append((var, v, _convert(name, v, value)))
    return out


def _set(slave, items: Sequence[tuple[str, _Var, Any]]) -> None:
    for _, v, value in items:
        if v.type == "Real":
            slave.setReal([v.vr], [value])
        elif v.type in ("Integer", "Enumeration"):
            slave.setInteger([v.vr], [value])
        else:
            slave.setBoolean([v.vr], [value])


# --------------------------------------------------------------------------------------------
# Simulation


ENGINES: tuple[str, ...] = ("native", "fmpy")


def _check_engine(engine: str) -> str:
    if engine not in ENGINES:
        raise ValueError(f"unknown engine '{engine}': expected native or fmpy")
    return engine


_NATIVE: dict[str, _Model] = {}


def _describe_native(path: str) -> _Model:
    """The variables and start values of the FMU at ``path`` as the native module reads them
    (the module loads and caches the FMU itself)."""
    key = os.path.realpath(path)
    m = _NATIVE.get(key)
    if m is None:
        import tworotor

        if not os.path.isfile(key):
            raise FileNotFoundError(f"no FMU at {path}")
        variables, start = {}, {}
        for v in tworotor.variables(key):
            variables[v["name"]] = _Var(0, v["type"], v["causality"], v["variability"])
            if v["start"] is not None:
                start[v["name"]] = v["start"]
        m = _NATIVE[key] = _Model(key, "", "", "", "2.0", variables, start)
    return m


def simulate(
    fmu_dir: str,
    params: Mapping[str, Any] | None = None,
    scenario: str = "step:15",
    stop: float | None = None,
    engine: str = "native",
) -> dict[str, np.ndarray]:
    """One closed-loop run; returns arrays of the samples t_k (k = 0 .. n-1, n = round(stop/Ts)):

    ``t``, ``theta_ref``, ``theta`` (plant, at t_k), ``theta_hat``, ``u``, ``u_R``, ``u_L``
    (controller, computed at t_k), plus ``t_end`` and ``theta_end`` (the plant at t_n).

    ``engine``: ``native`` (the Rust master of the ``tworotor`` module) or ``fmpy`` (fmpy's
    ``FMU2Slave`` driven from Python); both follow the coupling above and agree to 1e-9.
    """
    params = dict(params or {})
    sc = parse_scenario(scenario)
    cpath, ppath = _fmu_paths(fmu_dir)
    describe = _describe_native if _check_engine(engine) == "native" else _load
    models = {"controller": describe(cpath), "plant": describe(ppath)}
    todo = _resolve(models, params)
    ts = float(models["controller"].start.get("Ts", DEFAULT_TS))
    for var, _, value in todo["controller"]:
        if var == "Ts":
            ts = float(value)
    if not (math.isfinite(ts) and ts > 0.0):
        raise ValueError(f"Ts = {ts}: must be positive")
    stop = sc.default_stop if stop is None else float(stop)
    if not (math.isfinite(stop) and stop > 0.0):
        raise ValueError(f"stop = {stop}: must be positive")
    n = int(round(stop / ts))
    if n < 1:
        raise ValueError(f"stop = {stop} s is shorter than one step of {ts} s")
    if engine == "native":
        return _run_native(cpath, ppath, todo, sc, ts, n)
    return _run_fmpy(models, todo, sc, ts, n)


def _text(value: Any) -> str:
    """A converted parameter value as the native master's ``set`` reads it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return repr(value)


def _run_native(cpath: str, ppath: str, todo, sc: Scenario, ts: float, n: int):
    import tworotor

    sets = {f"{inst}.{var}": _text(value) for inst, items in todo.items()
            for var, _, value in items}
    names, data = tworotor.cosim(cpath, ppath, scenario=sc.name, stop=n * ts, step=ts,
                                 set=sets, frame=False)
    col = {name: i for i, name in enumerate(names)}
    # Row k is the state after k communication steps: the plant at t_k, and the controller's
    # outputs computed at t_{k-1}.
    t = data[:n, 0]
    levels_t = np.array([t0 for t0, _ in sc.levels])
    levels_v = np.array([v for _, v in sc.levels])
    ref = levels_v[np.searchsorted(levels_t - 1e-12, t, side="right") - 1]
    return {
        "t": np.ascontiguousarray(t),
        "theta_ref": ref,
        "theta": data[:n, col["plant.theta"]].copy(),
        "theta_hat": data[1:, col["controller.theta_hat"]].copy(),
        "u": data[1:, col["controller.u"]].copy(),
        "u_R": data[1:, col["controller.u_R"]].copy(),
        "u_L": data[1:, col["controller.u_L"]].copy(),
        "t_end": np.float64(data[n, 0]),
        "theta_end": np.float64(data[n, col["plant.theta"]]),
    }


def _run_fmpy(models, todo, sc: Scenario, ts: float, n: int):
    from fmpy.fmi2 import fmi2Real, fmi2ValueReference

    cm, pm = models["controller"], models["plant"]
    c, p = _slave(cm), _slave(pm)
    cv, pv = cm.variables, pm.variables

    def vrs(m_vars, names):
        return (fmi2ValueReference * len(names))(*[m_vars[x].vr for x in names])

    c_in = vrs(cv, ["theta_ref", "y_a", "y_g"])
    c_out = vrs(cv, ["u", "u_R", "u_L", "theta_hat"])
    p_in = vrs(pm.variables, ["u_R", "u_L"])
    p_out = vrs(pv, ["theta", "y_a", "y_g"])
    cin_v = (fmi2Real * 3)()
    cout_v = (fmi2Real * 4)()
    pin_v = (fmi2Real * 2)()
    pout_v = (fmi2Real * 3)()

    t_arr = np.empty(n)
    ref = np.empty(n)
    theta = np.empty(n)
    theta_hat = np.empty(n)
    u = np.empty(n)
    u_r = np.empty(n)
    u_l = np.empty(n)

    c.instantiate()
    try:
        p.instantiate()
    except BaseException:
        c.fmi2FreeInstance(c.component)
        raise
    try:
        for s in (c, p):
            s.setupExperiment(startTime=0.0)
        _set(c, todo["controller"])
        _set(p, todo["plant"])
        for s in (c, p):
            s.enterInitializationMode()
        for s in (c, p):
            s.exitInitializationMode()
        cc, pc = c.component, p.component
        c_set, c_get, c_step = c.fmi2SetReal, c.fmi2GetReal, c.fmi2DoStep
        p_set, p_get, p_step = p.fmi2SetReal, p.fmi2GetReal, p.fmi2DoStep
        levels = sc.levels
        li = 0
        level = 0.0
        for k in range(n):
            t = k * ts
            while li < len(levels) and t >= levels[li][0] - 1e-12:
                level = levels[li][1]
                li += 1
            p_get(pc, p_out, 3, pout_v)
            cin_v[0] = level
            cin_v[1] = pout_v[1]
            cin_v[2] = pout_v[2]
            c_set(cc, c_in, 3, cin_v)
            c_step(cc, t, ts, 1)
            c_get(cc, c_out, 4, cout_v)
            pin_v[0] = cout_v[1]
            pin_v[1] = cout_v[2]
            p_set(pc, p_in, 2, pin_v)
            p_step(pc, t, ts, 1)
            t_arr[k] = t
            ref[k] = level
            theta[k] = pout_v[0]
            theta_hat[k] = cout_v[3]
            u[k] = cout_v[0]
            u_r[k] = cout_v[1]
            u_l[k] = cout_v[2]
        p_get(pc, p_out, 3, pout_v)
        theta_end = float(pout_v[0])
        for s in (c, p):
            s.terminate()
    finally:
        # Free the instances but keep the shared libraries loaded for the next point.
        c.fmi2FreeInstance(c.component)
        p.fmi2FreeInstance(p.component)
    return {
        "t": t_arr,
        "theta_ref": ref,
        "theta": theta,
        "theta_hat": theta_hat,
        "u": u,
        "u_R": u_r,
        "u_L": u_l,
        "t_end": np.float64(n * ts),
        "theta_end": np.float64(theta_end),
    }


def step_metrics(
    t: np.ndarray, y: np.ndarray, t_step: float, t_end: float, frm: float, to: float
) -> dict[str, float]:
    """Overshoot (%), 2 % settling time (s, NaN if not settled) and IAE of the step
    ``frm -> to`` at ``t_step`` over the samples in [t_step, t_end) (as ``metrics.rs``)."""
    nan = float("nan")
    d = to - frm
    idx = np.nonzero((t >= t_step - 1e-12) & (t < t_end - 1e-12))[0]
    if d == 0.0 or not math.isfinite(d) or idx.size == 0:
        return {"overshoot": nan, "settling": nan, "iae": nan}
    z = (y[idx] - frm) / d
    overshoot = max((float(np.max(z)) - 1.0) * 100.0, 0.0)
    out = np.nonzero(np.abs(z - 1.0) > 0.02)[0]
    if out.size == 0:
        settling = 0.0
    elif out[-1] + 1 < idx.size:
        settling = float(t[idx[out[-1] + 1]] - t_step)
    else:
        settling = nan
    # Rectangle rule over the window: each sample but the window's last weighs the step to
    # the next sample.
    head = idx[:-1]
    iae = float(np.sum(np.abs(to - y[head]) * (t[head + 1] - t[head]))) if head.size else 0.0
    return {"overshoot": overshoot, "settling": settling, "iae": iae}


def _metrics(run: Mapping[str, np.ndarray], sc: Scenario) -> dict[str, float]:
    t, y = run["t"], run["theta"]
    steps = sc.steps()
    t_last = float(t[-1]) + 1e-9
    if steps:
        # First step only (documented): its window ends at the next step or at the run's end.
        t0, a, b = steps[0]
        end = steps[1][0] if len(steps) > 1 else t_last
        m = step_metrics(t, y, t0, end, a, b)
    else:
        m = {"overshoot": float("nan"), "settling": float("nan"), "iae": float("nan")}
    m["P"] = float(np.sum((run["theta_hat"] - y) ** 2))
    return m


def _check_metrics(metrics: Iterable[str] | str | None) -> list[str]:
    if metrics is None:
        return list(METRICS)
    if isinstance(metrics, str):
        metrics = [metrics]
    ms = list(metrics)
    for m in ms:
        if m not in METRICS:
            raise ValueError(f"unknown metric '{m}': expected one of {', '.join(METRICS)}")
    return ms


def run_point(
    fmu_dir: str,
    params: Mapping[str, Any],
    scenario: str = "step:15",
    stop: float | None = None,
    metrics: Iterable[str] | str | None = None,
    engine: str = "native",
) -> dict[str, Any]:
    """Runs one closed-loop simulation; returns ``params`` plus the requested metrics (all of
    ``METRICS`` by default). ``stop`` defaults to the scenario's length (10 s for step:X,
    50 s for paper-steps)."""
    ms = _check_metrics(metrics)
    run = simulate(fmu_dir, params, scenario, stop, engine)
    m = _metrics(run, parse_scenario(scenario))
    row: dict[str, Any] = dict(params)
    for k in ms:
        row[k] = m[k]
    return row


# --------------------------------------------------------------------------------------------
# Sweeps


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


def _batch_task(fmu_dir, engine, batch, scenario, stop, metrics):
    """One Dask task: the points ``batch`` (pairs of grid index and parameters), in order."""
    return [(i, run_point(fmu_dir, p, scenario, stop, metrics, engine)) for i, p in batch]


#: Work per Dask task (s): large against Dask's per-task cost (a few ms), small enough that a
#: killed sweep loses little and the last tasks balance over the workers.
TASK_SECONDS = 0.3


def batch_size(point_seconds: float, todo: int, workers: int) -> int:
    """Points per task: about ``TASK_SECONDS`` of work, but at least 4 tasks per worker."""
    by_time = max(1, int(round(TASK_SECONDS / max(point_seconds, 1e-9))))
    by_balance = max(1, math.ceil(todo / (4 * max(workers, 1))))
    return min(by_time, by_balance)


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


class _Results:
    """The rows of a sweep, appended to the output CSV as they arrive (flushed per batch), so
    that a killed sweep keeps every finished point; ``finish`` rewrites it in grid order."""

    def __init__(self, path: str | None, params: list[str], metrics: list[str],
                 points: list[dict], resume: bool):
        self.path, self.columns, self.n_params = path, params + metrics, len(params)
        self.rows: dict[int, dict[str, Any]] = {}
        self._file = None
        if path is None:
            return
        if resume and os.path.exists(path):
            self._read(path, points)
        import csv

        # Start the file afresh with the rows kept (a line torn by a kill is dropped).
        tmp = f"{path}.tmp"
        with open(tmp, "w", newline="") as f:
            w = csv.writer(f, lineterminator="\n")
            w.writerow(self.columns)
            for i in sorted(self.rows):
                w.writerow([_cell(self.rows[i][c]) for c in self.columns])
        os.replace(tmp, path)
        self._file = open(path, "a", newline="")
        self._csv = csv.writer(self._file, lineterminator="\n")

    def _read(self, path: str, points: list[dict]) -> None:
        import csv

        names = self.columns[: self.n_params]
        index = {_key(p[n] for n in names): i for i, p in enumerate(points)}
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
                row = dict(points[i])
                row.update(zip(self.columns[len(names):], vals[len(names):]))
                self.rows[i] = row

    def add(self, items: list[tuple[int, dict[str, Any]]]) -> None:
        for i, row in items:
            self.rows[i] = row
        if self._file is not None:
            for _, row in items:
                self._csv.writerow([_cell(row[c]) for c in self.columns])
            self._file.flush()

    def finish(self):
        import pandas as pd

        if self._file is not None:
            self._file.close()
        df = pd.DataFrame([self.rows[i] for i in sorted(self.rows)], columns=self.columns)
        if self.path is not None:
            tmp = f"{self.path}.tmp"
            df.to_csv(tmp, index=False)
            os.replace(tmp, self.path)
        return df

    def close(self) -> None:
        if self._file is not None and not self._file.closed:
            self._file.close()


class _Progress:
    """tqdm on stderr when installed, else one status line at most once a second."""

    def __init__(self, total: int, done: int, enabled: bool):
        self.total, self.done, self.enabled, self._bar, self._last = total, done, enabled, None, 0.0
        if not enabled:
            return
        try:
            from tqdm import tqdm
        except ImportError:
            self._line()
        else:
            self._bar = tqdm(total=total, initial=done, desc="sweep", unit="pt", file=sys.stderr)

    def _line(self) -> None:
        print(f"\rsweep: {self.done}/{self.total} points", end="", file=sys.stderr, flush=True)
        self._last = _time.monotonic()

    def update(self, k: int) -> None:
        self.done += k
        if self._bar is not None:
            self._bar.update(k)
        elif self.enabled and (_time.monotonic() - self._last >= 1.0 or self.done == self.total):
            self._line()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        elif self.enabled:
            print(file=sys.stderr)


def run_sweep(
    fmu_dir: str,
    grid: Mapping[str, Sequence[Any]],
    scenario: str = "step:15",
    metrics: Iterable[str] | str | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    stop: float | None = None,
    engine: str = "native",
    out: str | None = None,
    resume: bool = False,
    batch: int | None = None,
):
    """Runs every point of the Cartesian ``grid`` on Dask and returns a DataFrame with one row
    per point, in grid order: the parameters, then the metrics.

    Without ``scheduler`` a ``LocalCluster(n_workers=workers, threads_per_worker=1,
    processes=True)`` is started (``workers=None``: Dask's default for this machine) and closed
    afterwards; with ``scheduler="tcp://HOST:PORT"`` the points run on that existing cluster
    (only the client made here is closed).

    Points go out in batches of ``batch`` per task (default: about ``TASK_SECONDS`` of work, from
    the first point timed here, and at least 4 tasks per worker). With ``out``, every finished
    batch is appended to that CSV at once, and the file is rewritten in grid order at the end;
    ``resume=True`` keeps the points an earlier (killed) run left in ``out`` and runs only the
    others. ``progress``: a progress bar on stderr (tqdm when installed).
    """
    ms = _check_metrics(metrics)
    _check_engine(engine)
    parse_scenario(scenario)  # fail before starting anything
    points = grid_points(grid)
    fmu_dir = os.path.abspath(fmu_dir)
    _fmu_paths(fmu_dir)
    if workers is not None and scheduler is not None:
        raise ValueError("give workers or scheduler, not both")
    if workers is not None and int(workers) < 1:
        raise ValueError(f"workers = {workers}: must be at least 1")
    if batch is not None and int(batch) < 1:
        raise ValueError(f"batch = {batch}: must be at least 1")

    results = _Results(out, list(grid), ms, points, resume)
    try:
        todo = [(i, p) for i, p in enumerate(points) if i not in results.rows]
        if resume and out is not None:
            print(f"resuming {out}: {len(results.rows)} of {len(points)} points done, "
                  f"{len(todo)} to run", file=sys.stderr)
        point_seconds = 0.0
        if todo and batch is None:
            # The first point runs here: it checks the parameters and times a point.
            t0 = _time.perf_counter()
            i0, p0 = todo[0]
            results.add([(i0, run_point(fmu_dir, p0, scenario, stop, ms, engine))])
            point_seconds = _time.perf_counter() - t0
            todo = todo[1:]
        bar = _Progress(len(points), len(points) - len(todo), progress)
        if todo:
            _dask_run(fmu_dir, engine, todo, scenario, stop, ms, workers, scheduler, batch,
                      point_seconds, results, bar)
        bar.close()
        return results.finish()
    finally:
        results.close()


def _dask_run(fmu_dir, engine, todo, scenario, stop, ms, workers, scheduler, batch,
              point_seconds, results, bar):
    """Runs the points ``todo`` in batches on Dask, handing each finished batch to ``results``."""
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler is not None:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(
            n_workers=None if workers is None else int(workers),
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",  # any free port: never clashes with a running cluster
        )
        client = Client(cluster)
    try:
        slots = max(1, sum(client.nthreads().values()))
        size = int(batch) if batch is not None else batch_size(point_seconds, len(todo), slots)
        chunks = [todo[k:k + size] for k in range(0, len(todo), size)]
        stamp = _time.monotonic_ns()
        futures = [
            client.submit(_batch_task, fmu_dir, engine, c, scenario, stop, ms,
                          key=f"tworotor-sweep-{stamp}-{j}", pure=False)
            for j, c in enumerate(chunks)
        ]
        try:
            for fut in as_completed(futures):
                items = fut.result()
                results.add(items)
                bar.update(len(items))
        except BaseException:
            client.cancel(futures)
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


# --------------------------------------------------------------------------------------------
# Plot

_LABELS = {
    "overshoot": "overshoot (%)",
    "settling": "2 % settling time (s)",
    "iae": "IAE (deg s)",
    "P": "P (deg$^2$)",
}


def plot_sweep(df, params: Sequence[str], metric: str, path: str, title: str | None = None):
    """Writes a line plot (one parameter) or a heatmap (two: the first on y, the second on x)
    of ``metric`` over the sweep ``df`` to ``path`` (format from the extension)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    import matplotlib as mpl

    fig = Figure(figsize=(6.4, 4.8), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    label = _LABELS.get(metric, metric)
    if len(params) == 1:
        x = params[0]
        d = df.sort_values(x)
        ax.plot(d[x].to_numpy(float), d[metric].to_numpy(float), "o-")
        ax.set_xlabel(x)
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    elif len(params) == 2:
        py, px = params
        table = df.pivot_table(index=py, columns=px, values=metric, aggfunc="first", dropna=False)
        table = table.sort_index().sort_index(axis=1)
        z = np.ma.masked_invalid(table.to_numpy(float))
        cmap = mpl.colormaps["viridis"].with_extremes(bad="0.75")
        xs, ys = table.columns.to_numpy(float), table.index.to_numpy(float)
        im = ax.imshow(z, origin="lower", aspect="auto", cmap=cmap, interpolation="nearest")
        ax.set_xticks(range(len(xs)), [f"{v:.4g}" for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:.4g}" for v in ys])
        if z.size <= 150:
            finite = z.compressed()
            mid = (finite.min() + finite.max()) / 2 if finite.size else 0.0
            for i in range(z.shape[0]):
                for j in range(z.shape[1]):
                    v = z[i, j]
                    txt = "-" if np.ma.is_masked(v) else f"{v:.3g}"
                    dark = (not np.ma.is_masked(v)) and v < mid
                    ax.text(j, i, txt, ha="center", va="center", fontsize=7,
                            color="w" if dark else "k")
        ax.set_xlabel(px)
        ax.set_ylabel(py)
        fig.colorbar(im, ax=ax, label=label)
    else:
        raise ValueError(f"a plot needs 1 or 2 swept parameters, got {len(params)}")
    if title:
        ax.set_title(title)
    fig.savefig(path, dpi=120)
    return path


# --------------------------------------------------------------------------------------------
# CLI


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


def add_sweep_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Adds the options of ``tworotor-client sweep`` to ``parser``."""
    parser.add_argument("--fmu-dir", required=True,
                        help="directory with TwoRotorController.fmu and TwoRotorPlant.fmu "
                             "(FMI 2.0), e.g. target/fmu/fmi2")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=START:STOP:N",
                        help="a swept parameter (repeatable): N values from START to STOP, or "
                             "NAME=V1,V2,...; NAME as kp, or controller.kp / plant.viscous")
    parser.add_argument("--scenario", default="step:15",
                        help="step:X or paper-steps (metrics of its first step) "
                             "[default: step:15]")
    parser.add_argument("--metric", default="overshoot", choices=list(METRICS),
                        help="the metric plotted (the CSV has all) [default: overshoot]")
    parser.add_argument("--stop", type=float, default=None,
                        help="stop time (s) [default: the scenario's, 10 s for step:X, "
                             "50 s for paper-steps]")
    g = parser.add_mutually_exclusive_group()
    g.add_argument("--workers", type=int, default=None,
                   help="worker processes of the local Dask cluster [default: Dask's]")
    g.add_argument("--scheduler", default=None, metavar="tcp://HOST:8786",
                   help="run on this existing Dask cluster instead of a local one")
    parser.add_argument("--engine", default="native", choices=list(ENGINES),
                        help="native: the tworotor module's Rust master; fmpy: fmpy's FMU2Slave "
                             "from Python (same metrics, to 1e-9) [default: native]")
    parser.add_argument("--batch", type=int, default=None, metavar="N",
                        help="points per Dask task [default: about 0.3 s of work each]")
    parser.add_argument("--out", required=True,
                        help="output CSV, one row per grid point; rows are appended as batches "
                             "finish and the file is put in grid order at the end")
    parser.add_argument("--resume", action="store_true",
                        help="keep the points already in --out (a killed sweep's) and run the rest")
    parser.add_argument("--plot", default=None,
                        help="plot of --metric: a line for 1 parameter, a heatmap for 2")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def sweep_main(args: argparse.Namespace) -> int:
    """Runs ``tworotor-client sweep``; returns the exit code (2 for bad arguments)."""
    prog = "tworotor-client sweep"

    def fail(msg: str, code: int = 2) -> int:
        print(f"{prog}: error: {msg}", file=sys.stderr)
        return code

    if not args.param:
        return fail("give at least one --param NAME=START:STOP:N")
    grid: dict[str, list[float]] = {}
    try:
        for spec in args.param:
            name, values = parse_param_spec(spec)
            if name in grid:
                return fail(f"--param {name} given twice")
            grid[name] = values
        parse_scenario(args.scenario)
    except ValueError as e:
        return fail(str(e))
    if args.workers is not None and args.workers < 1:
        return fail(f"--workers {args.workers}: must be at least 1")
    if args.batch is not None and args.batch < 1:
        return fail(f"--batch {args.batch}: must be at least 1")
    if args.stop is not None and not (math.isfinite(args.stop) and args.stop > 0):
        return fail(f"--stop {args.stop}: must be positive")
    swept = [n for n, v in grid.items() if len(v) > 1]
    if args.plot and len(swept) > 2:
        return fail(f"--plot needs 1 or 2 swept parameters, got {len(swept)} ({', '.join(swept)})")
    try:
        fmu_dir = os.path.abspath(args.fmu_dir)
        # Check names and types on one point here, before starting a cluster.
        cpath, ppath = _fmu_paths(fmu_dir)
        if args.engine == "native":
            try:
                import tworotor  # noqa: F401
            except ImportError as e:
                return fail(f"--engine native needs the tworotor module "
                            f"(pip install ./clients/python-native): {e}")
        describe = _describe_native if args.engine == "native" else _load
        _resolve({"controller": describe(cpath), "plant": describe(ppath)},
                 grid_points(grid)[0])
    except (OSError, ValueError, RuntimeError) as e:
        return fail(str(e))
    n = math.prod(len(v) for v in grid.values())
    t0 = _time.perf_counter()
    df = run_sweep(
        fmu_dir,
        grid,
        scenario=args.scenario,
        metrics=list(METRICS),
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.no_progress,
        stop=args.stop,
        engine=args.engine,
        out=args.out,
        resume=args.resume,
        batch=args.batch,
    )
    dt = _time.perf_counter() - t0
    print(f"{n} points in {dt:.2f} s ({n / dt:.1f} points/s, {args.engine} engine) -> {args.out}",
          file=sys.stderr)
    if args.plot:
        plot_params = swept or list(grid)[:1]
        plot_sweep(df, plot_params, args.metric, args.plot,
                   title=f"{args.metric}, {args.scenario}")
        print(f"plot -> {args.plot}", file=sys.stderr)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m tworotor_client.sweep ...``: the sweep command on its own."""
    parser = argparse.ArgumentParser(prog="tworotor-client sweep",
                                     description="Parameter sweep of the two-rotor FMUs on Dask")
    add_sweep_arguments(parser)
    return sweep_main(parser.parse_args(argv))


if __name__ == "__main__":
    # Run the importable module's main, so that the tasks sent to Dask workers refer to
    # tworotor_client.sweep functions by name rather than pickling this __main__ by value.
    from tworotor_client.sweep import main as _main

    sys.exit(_main())
