"""The fmpy engine: a sweep's closed loop stepped from Python through fmpy's ``FMU2Slave``,
on the FMUs that the ``tworotor`` module unpacked, with the plan's parameter values and step.

It is the reference the native engine is checked against (same metrics to 1e-9), and it
follows the coupling of ``tworotor cosim`` literally:

    at t_k = k * Ts, k = 0 .. n - 1:
        controller.theta_ref = reference(t_k)
        controller.y_a, controller.y_g = plant.y_a, plant.y_g   (the plant's outputs at t_k)
        controller.doStep(t_k, Ts)
        plant.u_R, plant.u_L = controller.u_R, controller.u_L
        plant.doStep(t_k, Ts)
"""

from __future__ import annotations

import threading
from typing import Any, Sequence

import numpy as np
import tworotor

from .metrics import of_run

_SLAVES: dict[tuple[int, str], Any] = {}  # (thread, unpacked directory) -> FMU2Slave


def _slave(model):
    """This thread's FMU2Slave of ``model`` (a row of ``SweepPlan.models``), loaded once."""
    inst, unzipdir, guid, identifier, version, _ = model
    if version != "2.0":
        raise ValueError(f"{inst}: FMI {version}; the fmpy engine needs FMI 2.0 co-simulation "
                         "FMUs (target/fmu/fmi2)")
    key = (threading.get_ident(), str(unzipdir))
    s = _SLAVES.get(key)
    if s is None:
        from fmpy.fmi2 import FMU2Slave

        s = _SLAVES[key] = FMU2Slave(guid=guid, unzipDirectory=str(unzipdir),
                                     modelIdentifier=identifier, instanceName=inst)
    return s


def _set(slave, sets) -> None:
    for _, var, vr, ty, value in sets:
        if ty == "Real":
            slave.setReal([vr], [value])
        elif ty in ("Integer", "Enumeration"):
            slave.setInteger([vr], [value])
        elif ty == "Boolean":
            slave.setBoolean([vr], [value])
        else:
            raise ValueError(f"parameter {var}: the fmpy engine sets no {ty} variables")


def trajectory(plan, scenario: str, stop: float | None, point: Sequence[Any]) -> dict[str, Any]:
    """One point, as ``SweepPlan.trajectory`` returns it."""
    from fmpy.fmi2 import fmi2Real, fmi2ValueReference

    info = plan.point(scenario, stop, list(point))
    ts, n = info["ts"], info["n"]
    (cm, pm) = plan.models
    c, p = _slave(cm), _slave(pm)

    def vrs(model, names):
        return (fmi2ValueReference * len(names))(*[model[5][x] for x in names])

    c_in = vrs(cm, ["theta_ref", "y_a", "y_g"])
    c_out = vrs(cm, ["u", "u_R", "u_L", "theta_hat"])
    p_in = vrs(pm, ["u_R", "u_L"])
    p_out = vrs(pm, ["theta", "y_a", "y_g"])
    cin_v, cout_v, pin_v, pout_v = (fmi2Real * 3)(), (fmi2Real * 4)(), (fmi2Real * 2)(), (fmi2Real * 3)()
    t_arr = np.arange(n) * ts
    ref = tworotor.reference(scenario, t_arr)
    theta, theta_hat, u, u_r, u_l = (np.empty(n) for _ in range(5))

    c.instantiate()
    try:
        p.instantiate()
    except BaseException:
        c.fmi2FreeInstance(c.component)
        raise
    try:
        for s in (c, p):
            s.setupExperiment(startTime=0.0)
        _set(c, [x for x in info["sets"] if x[0] == "controller"])
        _set(p, [x for x in info["sets"] if x[0] == "plant"])
        for s in (c, p):
            s.enterInitializationMode()
        for s in (c, p):
            s.exitInitializationMode()
        cc, pc = c.component, p.component
        c_set, c_get, c_step = c.fmi2SetReal, c.fmi2GetReal, c.fmi2DoStep
        p_set, p_get, p_step = p.fmi2SetReal, p.fmi2GetReal, p.fmi2DoStep
        for k in range(n):
            t = float(t_arr[k])
            p_get(pc, p_out, 3, pout_v)
            cin_v[0] = ref[k]
            cin_v[1] = pout_v[1]
            cin_v[2] = pout_v[2]
            c_set(cc, c_in, 3, cin_v)
            c_step(cc, t, ts, 1)
            c_get(cc, c_out, 4, cout_v)
            pin_v[0] = cout_v[1]
            pin_v[1] = cout_v[2]
            p_set(pc, p_in, 2, pin_v)
            p_step(pc, t, ts, 1)
            theta[k] = pout_v[0]
            u[k], u_r[k], u_l[k], theta_hat[k] = cout_v[0], cout_v[1], cout_v[2], cout_v[3]
        p_get(pc, p_out, 3, pout_v)
        theta_end = float(pout_v[0])
        for s in (c, p):
            s.terminate()
    finally:
        # Free the instances but keep the shared libraries loaded for the next point.
        c.fmi2FreeInstance(c.component)
        p.fmi2FreeInstance(p.component)
    return {"t": t_arr, "theta_ref": ref, "theta": theta, "theta_hat": theta_hat, "u": u,
            "u_R": u_r, "u_L": u_l, "t_end": n * ts, "theta_end": theta_end}


def metrics(plan, scenario: str, stop: float | None, points: Sequence[Sequence[Any]]) -> np.ndarray:
    """The metrics of each point, as ``SweepPlan.run`` returns them."""
    return np.array([of_run(scenario, trajectory(plan, scenario, stop, p)) for p in points]).reshape(len(points), -1)
