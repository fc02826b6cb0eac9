"""Closed loop of the controller and plant FMUs against `tworotor simulate --no-noise`, the plant
FMU alone against the analytic step response of eq. (4), and the SSP through fmpy.ssp."""

import math
from types import SimpleNamespace

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.ssp.simulation import simulate_ssp
from fmpy.ssp.ssd import find_components, read_ssd

from conftest import TS, VERSIONS
from fmuhelpers import closed_loop

TOL = 1e-9
QUANTUM = 360.0 / 4096.0  # the core's encoder
# Table 2 and the operating point
A, B, L, J = 0.3129, 10.0, 0.25, 0.0219


def _close(name, got, want, tol, t):
    err = np.abs(np.asarray(got) - np.asarray(want))
    k = int(np.argmax(err))
    assert err[k] <= tol, (
        f"{name}: max |FMU - core| = {err[k]:.3e} > {tol:g} at row {k} (t={t[k]}): "
        f"FMU {got[k]!r}, core {want[k]!r}; first row off {int(np.argmax(err > tol))}"
    )


@pytest.mark.parametrize("version", VERSIONS)
def test_closed_loop_matches_core(unpack, core_run, version):
    core = core_run("--scenario", "paper-steps", "--no-noise")
    ctrl = unpack(version, "TwoRotorController").started("controller")
    plant = unpack(version, "TwoRotorPlant").started("plant")
    try:
        rec = closed_loop(ctrl, plant, core["t"], core["theta_ref"], TS)
    finally:
        ctrl.free()
        plant.free()
    t = core["t"]
    # What the controller saw: the unquantized sensor readings, same maths, so 1e-9.
    _close("y_a", rec["y_a"], core["y_a"], TOL, t)
    _close("y_g", rec["y_g"], core["y_g"], TOL, t)
    for name in ("u", "u_R", "u_L", "theta_hat"):
        _close(name, rec[name], core[name], TOL, t)
    # The core's theta column is the encoder (quantized to 360/4096 deg); the FMU's is not.
    _close("theta (vs encoder)", rec["theta"], core["theta"], QUANTUM / 2 + 1e-9, t)
    # Noise off: y_g is theta_dot and y_a is asin(sin(theta)).
    assert np.array_equal(rec["y_g"], rec["theta_dot"])
    incl = np.degrees(np.arcsin(np.sin(np.radians(rec["theta"]))))
    _close("y_a vs asin(sin(theta))", rec["y_a"], incl, 1e-12, t)
    # and the run is not trivial: the paper-steps excursions are there
    assert rec["theta"].min() < -15.0 and rec["theta"].max() > 15.0


def _analytic(t, du):
    """theta, omega of eq. (4) from rest for a constant PWM difference du = u_R - u_L."""
    m, k = A / J, L / J
    c = B * du
    e = -math.expm1(-m * t)  # 1 - exp(-m t)
    omega = k * c / m * (t - e / m)
    theta = k * c / m * (t * t / 2 - t / m + e / (m * m))
    return theta, omega


@pytest.mark.parametrize("version", VERSIONS)
def test_plant_open_loop_step_is_eq4_with_variable_steps(unpack, version):
    plant = unpack(version, "TwoRotorPlant").started("plant_open")
    try:
        assert plant.get("theta", "theta_dot", "y_a", "y_g") == [0.0, 0.0, 0.0, 0.0]
        # At rest at u_nom: both thrusts in steady state, nothing moves.
        plant.set(u_R=50.0, u_L=50.0)
        plant.step(0.0, 0.5)
        assert plant.get("theta", "theta_dot") == [0.0, 0.0]
        plant.set(u_R=51.0, u_L=49.0)
        t, t0 = 0.5, 0.5
        for h in [0.001, 0.0243, 0.1, 0.0371, 0.25, 0.0005, 0.3, 0.2871]:
            plant.step(t, h)
            t += h
            theta, omega = plant.get("theta", "theta_dot")
            th_want, om_want = _analytic(t - t0, 2.0)
            assert abs(theta - th_want) <= 1e-9 * max(1.0, abs(th_want)), (t, theta, th_want)
            assert abs(omega - om_want) <= 1e-9 * max(1.0, abs(om_want)), (t, omega, om_want)
        assert theta > 1.0  # it moved
    finally:
        plant.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_plant_starts_at_theta0(unpack, version):
    plant = unpack(version, "TwoRotorPlant").started("plant_theta0", params={"theta0": 7.5})
    try:
        assert plant.get("theta", "theta_dot", "y_g") == [7.5, 0.0, 0.0]
        (y_a,) = plant.get("y_a")
        assert abs(y_a - 7.5) < 1e-12
        plant.step(0.0, 1.0)  # u_R = u_L = u_nom (start values): stays put
        assert plant.get("theta", "theta_dot") == [7.5, 0.0]
    finally:
        plant.free()


# --- the SSP ----------------------------------------------------------------------------------

CONTRACT = {
    ("controller", "u_R", "plant", "u_R"),
    ("controller", "u_L", "plant", "u_L"),
    ("plant", "y_a", "controller", "y_a"),
    ("plant", "y_g", "controller", "y_g"),
}


def _ssd(artifacts):
    """The SSD read by fmpy (validated against the SSP schema), its components and its
    connections as (startElement, startConnector, endElement, endConnector) read straight from
    the SSD (not through fmpy's get_connections, which needs every input connected)."""
    ssd = read_ssd(str(artifacts["ssp"]))
    comps = {c.name: c for c in find_components(ssd.system)}
    conns = {(c.startElement, c.startConnector, c.endElement, c.endConnector)
             for c in ssd.system.connections}
    return ssd, comps, conns


def _unconnected_inputs(ssd, conns):
    ends = {(e, c) for _, _, e, c in conns} | {(e, c) for e, c, _, _ in conns}
    return [f"{comp.name}.{k.name}" for comp in find_components(ssd.system)
            for k in comp.connectors if k.kind == "input" and (comp.name, k.name) not in ends]


def test_ssp_structure(artifacts, tmp_path):
    import zipfile

    ssd, comps, conns = _ssd(artifacts)
    assert set(comps) == {"controller", "plant"}, set(comps)
    # the contract's four; a system-level theta_ref input feeding the controller is allowed
    assert conns - {(None, "theta_ref", "controller", "theta_ref")} == CONTRACT, conns
    with zipfile.ZipFile(artifacts["ssp"]) as z:
        for name, model in (("controller", "TwoRotorController"), ("plant", "TwoRotorPlant")):
            src = comps[name].source
            z.extract(src, tmp_path)
            md = read_model_description(str(tmp_path / src))
            ref = read_model_description(str(artifacts[("fmi2", model)]))
            assert md.fmiVersion == "2.0"
            assert md.coSimulation.modelIdentifier == model
            assert md.guid == ref.guid, f"{src} is not the FMI 2 {model}.fmu"


def ssp_reference(t: float) -> float:
    return 10.0 if t >= 1.0 - 1e-12 else 0.0


def _jacobi_replica(unpack, stop, h, theta0, with_ref):
    """What fmpy.ssp.simulate_ssp does (fmpy 0.3.32, ssp/simulation.py), written out on the
    FMI 2 FMUs: every connector starts at 0.0; each round every component reads its input
    connectors (set from the previous round's outputs) and steps, then the connections copy
    outputs to inputs; communication points accumulate as time += step_size."""
    ctrl = unpack("fmi2", "TwoRotorController").started("controller")
    plant = unpack("fmi2", "TwoRotorPlant").started("plant", params={"theta0": theta0})
    cv = {"u_R": 0.0, "u_L": 0.0, "y_a": 0.0, "y_g": 0.0, "theta_ref": 0.0}
    rows = []
    time = 0.0
    try:
        while time < stop:
            ref_now = ssp_reference(time) if with_ref else 0.0  # system input, set this round
            ctrl.set(y_a=cv["y_a"], y_g=cv["y_g"], theta_ref=cv["theta_ref"])
            ctrl.step(time, h)
            c_out = dict(zip(("u", "u_R", "u_L", "theta_hat"), ctrl.get("u", "u_R", "u_L", "theta_hat")))
            plant.set(u_R=cv["u_R"], u_L=cv["u_L"])
            plant.step(time, h)
            p_out = dict(zip(("theta", "theta_dot", "y_a", "y_g"), plant.get("theta", "theta_dot", "y_a", "y_g")))
            cv = {"u_R": c_out["u_R"], "u_L": c_out["u_L"], "y_a": p_out["y_a"], "y_g": p_out["y_g"],
                  "theta_ref": ref_now}
            rows.append((time, {f"controller.{k}": v for k, v in c_out.items()}
                         | {f"plant.{k}": v for k, v in p_out.items()}))
            time += h
    finally:
        ctrl.free()
        plant.free()
    return rows


@pytest.mark.parametrize("theta0", [0.0, 5.0])
def test_ssp_simulates_the_connected_loop(artifacts, unpack, theta0):
    """simulate_ssp cannot reproduce `tworotor simulate`, for reasons that are fmpy's, not the
    FMUs': (1) it is a Jacobi master, so the plant always gets the controller's previous output
    (one extra sample of delay); (2) all connectors start at 0.0, so the plant's first step runs
    at u_R = u_L = 0 and the controller's first sample sees y = 0; (3) theta_ref is not among
    the contract's four connections, so unless the SSD adds a system-level theta_ref input it
    stays at its start value 0. So we compare it, to 1e-12, with the same Jacobi scheme written
    out on the FMI 2 FMUs, with theta0 = 5 deg set through an SSP parameter set so that the loop
    has something to do; a mis-wired connection (e.g. u_R and u_L swapped) would diverge."""
    ssd, _, conns = _ssd(artifacts)
    # fmpy 0.3.32's get_connections (ssp/ssd.py) looks up a connection for every input
    # connector of every component and crashes (UnboundLocalError: start_p) on one that has
    # none, so simulate_ssp cannot run such an SSP at all.
    loose = _unconnected_inputs(ssd, conns)
    assert not loose, (
        f"the SSD declares input connector(s) {loose} with no connection; fmpy.ssp.simulate_ssp "
        "fails on that (UnboundLocalError in fmpy/ssp/ssd.py get_connections). Drop the "
        "connector, or connect it to a system-level input connector")
    with_ref = (None, "theta_ref", "controller", "theta_ref") in conns
    stop, h = 30.0, TS
    params = None
    if theta0:
        params = SimpleNamespace(parameters=[SimpleNamespace(name="plant.theta0", value=theta0)])
    res = simulate_ssp(str(artifacts["ssp"]), start_time=0.0, stop_time=stop, step_size=h,
                       parameter_set=params,
                       input={"theta_ref": ssp_reference} if with_ref else {})
    ref = _jacobi_replica(unpack, stop, h, theta0, with_ref)
    assert res.size == len(ref)
    assert np.array_equal(res["time"], [r[0] for r in ref])
    names = set(res.dtype.names) - {"time"}
    needed = {"controller.u_R", "controller.u_L", "plant.y_a", "plant.y_g"}
    assert needed <= names, names
    compared = 0
    for name in sorted(names & set(ref[0][1])):
        want = np.array([r[1][name] for r in ref])
        err = np.abs(res[name] - want)
        assert err.max() <= 1e-12, (name, err.max(), int(np.argmax(err)))
        compared += 1
    assert compared >= 4
    y_a = np.array([r[1]["plant.y_a"] for r in ref])
    if with_ref:
        assert abs(y_a[-200:].mean() - 10.0) < 3.0  # the reference step drove it to ~10 deg
    elif theta0 == 0.0:
        assert np.all(y_a == 0.0)  # nothing drives the loop
    else:
        assert y_a.min() < 0.5 * theta0  # the controller pulled the bar back towards 0
        assert abs(y_a[-200:]).max() < abs(theta0)
