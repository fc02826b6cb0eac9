"""A thin layer over fmpy's FMU2Slave and FMU3Slave so that every test drives FMI 2 and FMI 3 the
same way: variables by name, typed setters and getters picked from the model description, log
messages captured per instance."""

import itertools
import weakref
from ctypes import byref

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.fmi3 import FMU3Slave

__all__ = ["Unpacked", "Slave", "FMICallException", "FMI_ERROR", "FMI_OK"]

FMI_OK = 0
FMI_ERROR = 3

CTRL_IN = ("theta_ref", "y_a", "y_g")
CTRL_OUT = ("u", "u_R", "u_L", "theta_hat", "bias_hat")
PLANT_IN = ("u_R", "u_L")
PLANT_OUT = ("theta", "theta_dot", "y_a", "y_g")


class Unpacked:
    """An FMU read and extracted once."""

    def __init__(self, path):
        self.path = str(path)
        self.md = read_model_description(self.path, validate=False)
        self.dir = extract(self.path)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.fmi3 = self.md.fmiVersion.startswith("3")
        self.model_identifier = self.md.coSimulation.modelIdentifier

    def vr(self, name: str) -> int:
        return self.vars[name].valueReference

    def slave(self, name: str = "instance", guid: str | None = None) -> "Slave":
        return Slave(self, name, guid)

    def started(self, name: str = "instance", params: dict | None = None, start: float = 0.0):
        """A slave instantiated, parameterized and initialized (in step mode)."""
        s = self.slave(name)
        s.instantiate()
        s.initialize(start=start, params=params)
        return s


class Slave:
    """One FMU instance."""

    def __init__(self, unpacked: Unpacked, name: str, guid: str | None = None):
        self.u = unpacked
        self._id = next(_ids)  # unique per process: instance names and log routing
        cls = FMU3Slave if unpacked.fmi3 else FMU2Slave
        self.fmu = cls(
            guid=unpacked.md.guid if guid is None else guid,
            unzipDirectory=unpacked.dir,
            modelIdentifier=unpacked.model_identifier,
            instanceName=f"{name}_{self._id}",
        )
        self.log = []  # (status, category, message)
        self._cb = None
        self._freed = False

    # --- life cycle -------------------------------------------------------------------------

    def _logger3(self, env, status, category, message):
        self.log.append((status, _text(category), _text(message)))

    def instantiate(self, logging_on: bool = False):
        if self.u.fmi3:
            self.fmu.instantiate(loggingOn=logging_on, logMessage=self._logger3)
        else:
            # fmpy's native proxy (which formats the variadic message) keeps ONE Python logger
            # for the whole process, the last one registered; so all instances share one
            # logger that routes each message by componentEnvironment, else by instance name.
            cb = fmi2CallbackFunctions()
            cb.logger = _LOGGER2
            cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            cb.componentEnvironment = self._id
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(byref(cb))
            self._cb = cb  # keep alive
            _ROUTES[self._id] = self
            _ROUTES[self.fmu.instanceName] = self
            self.fmu.instantiate(callbacks=cb, loggingOn=logging_on)

    def initialize(self, start: float = 0.0, params: dict | None = None, stop: float | None = None):
        if self.u.fmi3:
            if params:
                self.set(**params)
            self.fmu.enterInitializationMode(startTime=start, stopTime=stop)
        else:
            self.fmu.setupExperiment(startTime=start, stopTime=stop)
            if params:
                self.set(**params)
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def reset(self):
        self.fmu.reset()

    def free(self):
        if not self._freed:
            self._freed = True
            self.fmu.freeInstance()

    # --- values ---------------------------------------------------------------------------

    def _kind(self, name):
        t = self.u.vars[name].type
        if t in ("Real", "Float64"):
            return "Float64" if self.u.fmi3 else "Real"
        if t == "Enumeration":
            return "Int64" if self.u.fmi3 else "Integer"
        return t

    def set(self, **values):
        for name, value in values.items():
            kind = self._kind(name)
            vr = [self.u.vr(name)]
            setter = getattr(self.fmu, "set" + kind)
            if kind == "Boolean":
                setter(vr, [bool(value)])
            elif kind in ("Real", "Float64", "Float32"):
                setter(vr, [float(value)])
            else:
                setter(vr, [int(value)])

    def get(self, *names):
        out = []
        for name in names:
            getter = getattr(self.fmu, "get" + self._kind(name))
            out.append(getter([self.u.vr(name)])[0])
        return out

    def set_reals(self, vrs, values):
        if self.u.fmi3:
            self.fmu.setFloat64(vrs, values)
        else:
            self.fmu.setReal(vrs, values)

    def get_reals(self, vrs):
        if self.u.fmi3:
            return self.fmu.getFloat64(vrs)
        return self.fmu.getReal(vrs)

    def vrs(self, names):
        return [self.u.vr(n) for n in names]

    # --- stepping -------------------------------------------------------------------------

    def step(self, t: float, h: float):
        if self.u.fmi3:
            event, terminate, early, _last = self.fmu.doStep(t, h)
            assert not terminate, f"doStep({t}, {h}) asked to terminate"
            assert not early, f"doStep({t}, {h}) returned early"
        else:
            self.fmu.doStep(t, h)

    # --- state ----------------------------------------------------------------------------

    def get_state(self):
        return self.fmu.getFMUstate() if not self.u.fmi3 else self.fmu.getFMUState()

    def set_state(self, state):
        if self.u.fmi3:
            self.fmu.setFMUState(state)
        else:
            self.fmu.setFMUstate(state)

    def free_state(self, state):
        if self.u.fmi3:
            self.fmu.freeFMUState(state)
        else:
            self.fmu.freeFMUstate(state)

    def serialize(self, state) -> bytes:
        return self.fmu.serializeFMUState(state)

    def deserialize(self, data: bytes):
        return self.fmu.deserializeFMUState(data)

    def errors_logged(self):
        return [m for m in self.log if m[0] >= FMI_ERROR]


_ids = itertools.count(1)

_ROUTES = weakref.WeakValueDictionary()
UNROUTED = []  # FMI 2 log messages that named no known instance


def _route2(env, instance_name, status, category, message):
    entry = (status, _text(category), _text(message))
    target = _ROUTES.get(env) if env else None
    if target is None:
        target = _ROUTES.get(_text(instance_name))
    (target.log if target is not None else UNROUTED).append(entry)


_LOGGER2 = fmi2CallbackLoggerTYPE(_route2)


def _text(b):
    if b is None:
        return ""
    return b.decode("utf-8", "replace") if isinstance(b, bytes) else str(b)


def run_controller(slave: Slave, t, theta_ref, y_a, y_g, ts: float) -> np.ndarray:
    """Feeds the inputs of row k at t_k, steps (t_k, ts), reads the outputs; one row per k with
    columns u, u_R, u_L, theta_hat, bias_hat."""
    vin = slave.vrs(CTRL_IN)
    vout = slave.vrs(CTRL_OUT)
    out = np.empty((len(t), len(CTRL_OUT)))
    for k in range(len(t)):
        slave.set_reals(vin, [theta_ref[k], y_a[k], y_g[k]])
        slave.step(float(t[k]), ts)
        out[k] = slave.get_reals(vout)
    return out


def closed_loop(ctrl: Slave, plant: Slave, t, theta_ref, ts: float, plant_y=("y_a", "y_g")):
    """Gauss-Seidel master: at t_k the controller reads the plant's outputs (at t_k), steps, the
    plant reads the controller's outputs and steps. Returns a dict of arrays: the plant outputs
    at t_k (before its step), the controller outputs computed at t_k."""
    c_in = ctrl.vrs(CTRL_IN)
    c_out = ctrl.vrs(("u", "u_R", "u_L", "theta_hat"))
    p_in = plant.vrs(PLANT_IN)
    p_out = plant.vrs(("theta", "theta_dot") + tuple(plant_y))
    n = len(t)
    rec = {k: np.empty(n) for k in ("theta", "theta_dot", "y_a", "y_g", "u", "u_R", "u_L", "theta_hat")}
    y = plant.get_reals(p_out)
    for k in range(n):
        tk = float(t[k])
        rec["theta"][k], rec["theta_dot"][k], rec["y_a"][k], rec["y_g"][k] = y
        ctrl.set_reals(c_in, [theta_ref[k], y[2], y[3]])
        ctrl.step(tk, ts)
        u, u_r, u_l, th = ctrl.get_reals(c_out)
        rec["u"][k], rec["u_R"][k], rec["u_L"][k], rec["theta_hat"][k] = u, u_r, u_l, th
        plant.set_reals(p_in, [u_r, u_l])
        plant.step(tk, ts)
        y = plant.get_reals(p_out)
    return rec
