"""The controller FMU closing the loop around an independent plant (independent_plant.py: eq. (4)
by RK4 on 0.5 ms sub-steps, written for this suite, built with pythonfmu), against the core's
simulation with the core's plant: `tworotor simulate --scenario step:10 --no-noise`."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from conftest import TS, VERSIONS
from fmuhelpers import Unpacked

HERE = Path(__file__).resolve().parent


@pytest.fixture(scope="session")
def independent_plant(tmp_path_factory):
    out = tmp_path_factory.mktemp("pythonfmu")
    p = subprocess.run(
        [sys.executable, "-m", "pythonfmu", "build", "-f", str(HERE / "independent_plant.py"),
         "-d", str(out)],
        cwd=out, capture_output=True, text=True, timeout=120,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    fmu = out / "IndependentPlant.fmu"
    assert fmu.is_file(), list(out.iterdir())
    # fmpy's validate_fmu objects to pythonfmu's empty InitialUnknowns; not ours to fix, so the
    # FMU is loaded without validation.
    u = Unpacked(fmu)
    assert read_model_description(str(fmu), validate=False).coSimulation is not None
    return u


def theta_ref(t: float) -> float:
    """10 deg step at t = 1 s (the same 1e-12 guard as the core's scenario)."""
    return 10.0 if t >= 1.0 - 1e-12 else 0.0


@pytest.mark.parametrize("version", VERSIONS)
def test_controller_with_independent_plant(unpack, core_run, tworotor, independent_plant, version):
    core = core_run("--scenario", "step:10", "--no-noise")
    metrics = json.loads(tworotor("simulate", "--scenario", "step:10", "--no-noise", "--json"))
    n = core.size
    ctrl = unpack(version, "TwoRotorController").started("controller")
    plant = independent_plant.started("independent_plant")
    c_in = ctrl.vrs(("theta_ref", "y_a", "y_g"))
    c_out = ctrl.vrs(("u_R", "u_L"))
    p_in = plant.vrs(("u_R", "u_L"))
    p_out = plant.vrs(("theta", "theta_dot"))
    theta = np.empty(n)
    try:
        y = plant.get_reals(p_out)
        for k in range(n):
            t = k * TS
            theta[k] = y[0]
            # noise-free sensors: the inclinometer reads theta, the gyro theta_dot
            ctrl.set_reals(c_in, [theta_ref(t), y[0], y[1]])
            ctrl.step(t, TS)
            plant.set_reals(p_in, ctrl.get_reals(c_out))
            plant.step(t, TS)
            y = plant.get_reals(p_out)
    finally:
        ctrl.free()
        plant.free()
    assert np.array_equal(core["t"], np.arange(n) * TS)
    err = np.abs(theta - core["theta"])  # the core's theta is the 12-bit encoder
    k = int(np.argmax(err))
    assert err[k] <= 0.05, f"theta off by {err[k]:.4f} deg at t={core['t'][k]}: {theta[k]} vs {core['theta'][k]}"
    # Sharper: with noise off and no lever arm the core's y_a column is asin(sin(theta_true)),
    # i.e. its unquantized angle; the two plants (matrix exponential vs RK4) agree to ~1e-12.
    err = np.abs(theta - core["y_a"])
    k = int(np.argmax(err))
    assert err[k] <= 1e-8, f"theta off the core's true angle by {err[k]:.3e} deg at t={core['t'][k]}"
    # overshoot, computed as the core's step_metrics does (peak of (y - from)/(to - from) - 1)
    (step,) = metrics["steps"]
    assert step["from"] == 0.0 and step["to"] == 10.0 and step["t_step"] == 1.0
    window = core["t"] >= 1.0 - 1e-12
    overshoot = (theta[window].max() / 10.0 - 1.0) * 100.0
    assert abs(overshoot - step["overshoot_pct"]) <= 1.0, (overshoot, step["overshoot_pct"])
    assert overshoot > 20.0  # the hardware gains overshoot by about 40 %
