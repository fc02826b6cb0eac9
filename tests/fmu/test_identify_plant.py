"""Identification against an independent plant: rig_plant.py (square-law thrust behind a rotor
speed lag, viscous and arctangent dry friction, a centre of mass below the pivot, seeded sensor
noise; built with pythonfmu, no tworotor code) flown by the controller FMU under fmpy, the
flights identified by `tworotor identify --log`, and the identified model asked to predict:

- a held-out flight with other gains, in closed loop (`tworotor simulate --model`): within
  1 deg RMS of the measured angle, where Table 2's model misses by degrees and its overshoot
  by 15-25 points;
- the loop closed: gains designed on the identified model (`tworotor design --model`), flown on
  the plant, overshoot as `simulate --model` predicted them to within 3 points.
"""

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from conftest import TS
from fmuhelpers import Unpacked

HERE = Path(__file__).resolve().parent
FITTED = ((0.5, 0.9, 0.6), (0.7, 0.6, 0.4))
HELD_OUT = (0.86, 0.38, 0.3)  # the paper's hardware gains


@pytest.fixture(scope="module")
def rig_plant(tmp_path_factory):
    out = tmp_path_factory.mktemp("rigplant")
    p = subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", str(HERE / "rig_plant.py"), "-d", str(out)],
        cwd=out, capture_output=True, text=True, timeout=120,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    fmu = out / "RigPlant.fmu"
    assert read_model_description(str(fmu), validate=False).coSimulation is not None
    return Unpacked(fmu)


def paper_steps(t: float) -> float:
    """0, -15, 0, 15, 0 deg, 10 s each (the core's paper-steps, same 1e-12 guard)."""
    levels = (0.0, -15.0, 0.0, 15.0, 0.0)
    return levels[min(4, int((t + 1e-12) // 10.0))]


def fly(unpack, plant_fmu, gains, seed, path: Path, duration=50.0):
    """One flight of the paper's steps: controller FMU (FMI 2) with `gains` around the plant,
    recorded as the run CSV `identify --log` reads. Returns the columns."""
    ctrl = unpack("fmi2", "TwoRotorController").started(
        "controller", {"kd": gains[0], "kp": gains[1], "ki": gains[2]})
    plant = plant_fmu.started("plant", {"seed": seed})
    c_in, c_out = ctrl.vrs(("theta_ref", "y_a", "y_g")), ctrl.vrs(("u", "u_R", "u_L"))
    p_in, p_out = plant.vrs(("u_R", "u_L")), plant.vrs(("theta", "y_a", "y_g"))
    n = int(round(duration / TS))
    rows = []
    try:
        y = plant.get_reals(p_out)
        for k in range(n):
            t = k * TS
            r = paper_steps(t)
            ctrl.set_reals(c_in, [r, y[1], y[2]])
            ctrl.step(t, TS)
            u, u_r, u_l = ctrl.get_reals(c_out)
            rows.append((t, r, y[0], y[1], y[2], u, u_r, u_l))
            plant.set_reals(p_in, [u_r, u_l])
            plant.step(t, TS)
            y = plant.get_reals(p_out)
    finally:
        ctrl.free()
        plant.free()
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t", "theta_ref", "theta", "y_a", "y_g", "u", "u_R", "u_L"])
        w.writerows(rows)
    a = np.array(rows)
    return {"t": a[:, 0], "theta_ref": a[:, 1], "theta": a[:, 2]}


def overshoot(t, theta, t_step, frm, to):
    """Percent overshoot of one step, as the core's step_metrics (peak of (y - from)/(to - from)
    inside the step's window, minus 1)."""
    w = (t >= t_step - 1e-12) & (t < t_step + 10.0 - 1e-12)
    z = (theta[w] - frm) / (to - frm)
    return max(0.0, (z.max() - 1.0) * 100.0)


def sim(tworotor, tmp: Path, gains, *model):
    out = tmp / f"sim_{'_'.join(map(str, gains))}_{len(model)}.csv"
    tworotor("simulate", "--scenario", "paper-steps", "--gains", ",".join(map(str, gains)),
             "--no-noise", *model, "--out", out)
    a = np.genfromtxt(out, delimiter=",", names=True)
    return a["theta"]


@pytest.fixture(scope="module")
def identified(unpack, rig_plant, tworotor, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ident")
    a, b = tmp / "a.csv", tmp / "b.csv"
    fly(unpack, rig_plant, FITTED[0], 1, a)
    fly(unpack, rig_plant, FITTED[1], 2, b)
    model = tmp / "rig-model.toml"
    out = json.loads(tworotor("identify", "--log", a, "--log", b, "--out", model, "--json"))
    return tmp, model, out


def test_identified_model_predicts_a_held_out_flight(unpack, rig_plant, tworotor, identified):
    tmp, model, out = identified
    held = fly(unpack, rig_plant, HELD_OUT, 3, tmp / "held.csv")
    params = {p["name"]: p for p in out["parameters"]}
    # What the plant is, by construction (rig_plant.py's docstring).
    assert abs(params["motor_pole"]["value"] / (1 / 0.09) - 1) < 0.10, params["motor_pole"]
    assert abs(params["gain"]["value"] / 260.0 - 1) < 0.10, params["gain"]
    assert params["pendulum"]["status"] == "identified"
    n = held["theta"].size
    ident = sim(tworotor, tmp, HELD_OUT, "--model", model)[:n]
    table2 = sim(tworotor, tmp, HELD_OUT)[:n]
    rms = lambda x: float(np.sqrt(np.mean((x - held["theta"]) ** 2)))
    print(f"held-out flight: identified model {rms(ident):.3f} deg RMS, Table 2 {rms(table2):.3f} deg")
    assert rms(ident) < 1.0
    assert rms(table2) > 1.5 and rms(table2) > 3 * rms(ident)
    t = held["t"]
    misses = []
    for ts, f, to in [(10.0, 0.0, -15.0), (30.0, 0.0, 15.0)]:
        m = overshoot(t, held["theta"], ts, f, to)
        pi = overshoot(t, ident, ts, f, to)
        p2 = overshoot(t, table2, ts, f, to)
        print(f"step {f}->{to}: measured {m:.1f} %, identified {pi:.1f} %, Table 2 {p2:.1f} %")
        assert 10.0 <= m <= 25.0 and p2 >= 38.0  # the rig overshoots 10-25 %, the paper's model 40 %
        assert abs(pi - m) < 4.0
        misses.append(p2 - m)
    assert 15.0 <= sum(misses) / len(misses) <= 30.0, misses


def test_gains_designed_on_the_identified_model_fly_as_predicted(unpack, rig_plant, tworotor, identified):
    tmp, model, _ = identified
    d = json.loads(tworotor("design", "--model", model, "--alpha1", "2.6", "--json"))
    gains = (d["kd"], d["kp"], d["ki"])
    predicted = json.loads(tworotor(
        "simulate", "--model", model, "--scenario", "paper-steps", "--no-noise",
        "--gains", ",".join(map(str, gains)), "--json"))
    flown = fly(unpack, rig_plant, gains, 4, tmp / "designed.csv")
    for s in predicted["steps"]:
        if abs(s["to"] - s["from"]) < 10:
            continue
        m = overshoot(flown["t"], flown["theta"], s["t_step"], s["from"], s["to"])
        print(f"step {s['from']}->{s['to']}: predicted {s['overshoot_pct']:.2f} %, flown {m:.2f} %")
        assert abs(m - s["overshoot_pct"]) <= 3.0


def test_plant_fmu_takes_the_model_as_start_values(unpack, tworotor, identified):
    """`tworotor model fmu-params --json` as fmpy start values: our plant FMU (FMI 2) in the loop
    with the controller FMU flies the identified model as `tworotor simulate --model` does."""
    tmp, model, _ = identified
    start = json.loads(tworotor("model", "fmu-params", model, "--json"))
    assert start["delay"] >= 0 and start["pendulum"] != 0.0
    ctrl = unpack("fmi2", "TwoRotorController").started("controller")
    plant = unpack("fmi2", "TwoRotorPlant").started("plant", start)
    c_in, c_out = ctrl.vrs(("theta_ref", "y_a", "y_g")), ctrl.vrs(("u_R", "u_L"))
    p_in, p_out = plant.vrs(("u_R", "u_L")), plant.vrs(("theta", "y_a", "y_g"))
    out = tmp / "fmu_ref.csv"
    tworotor("simulate", "--model", model, "--scenario", "step:15", "--no-noise", "--out", out)
    core = np.genfromtxt(out, delimiter=",", names=True)
    theta = np.empty(core.size)
    try:
        y = plant.get_reals(p_out)
        for k in range(core.size):
            t = k * TS
            theta[k] = y[0]
            ctrl.set_reals(c_in, [15.0 if t >= 1.0 - 1e-12 else 0.0, y[1], y[2]])
            ctrl.step(t, TS)
            plant.set_reals(p_in, ctrl.get_reals(c_out))
            plant.step(t, TS)
            y = plant.get_reals(p_out)
    finally:
        ctrl.free()
        plant.free()
    # The CLI's y_a column with noise off and no lever arm is its unquantized angle.
    err = float(np.max(np.abs(theta - core["y_a"])))
    assert err < 1e-6, f"plant FMU off `simulate --model` by {err:.3e} deg"
