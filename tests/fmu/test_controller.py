"""The controller FMU against the core: fed with the input columns of a `tworotor simulate` run,
it must reproduce that run's u, u_R, u_L and theta_hat (to 1e-9; in practice bit-for-bit)."""

import numpy as np
import pytest
from fmpy import simulate_fmu

from conftest import TS, VERSIONS
from fmuhelpers import run_controller

TOL = 1e-9

# (CLI options, FMU parameters) that must describe the same control law.
CASES = {
    "cf-default": ((), {}),
    "bkf": (("--filter", "bkf"), {"filter": 3}),
    "i-pd": (("--structure", "i-pd"), {"structure": 1}),
    "kf-tuned": (
        ("--filter", "kf", "--q", "20000", "--r-a", "2.5", "--r-g", "0.9"),
        {"filter": 1, "kf_q": 20000.0, "r_a": 2.5, "r_g": 0.9},
    ),
    "ikf": (("--filter", "ikf"), {"filter": 2}),
    "cf-gains": (
        ("--a-c", "3.1", "--gains", "0.5,0.3,0.2", "--structure", "i-pd"),
        {"a_c": 3.1, "kd": 0.5, "kp": 0.3, "ki": 0.2, "structure": 1},
    ),
    "bkf-bias": (
        ("--filter", "bkf", "--q-bias", "0.05", "--gyro-bias", "2.0", "--seed", "7"),
        {"filter": 3, "q_bias": 0.05},
    ),
}


def _compare(got: np.ndarray, core: np.ndarray, label: str):
    for j, name in enumerate(("u", "u_R", "u_L", "theta_hat")):
        err = np.abs(got[:, j] - core[name])
        k = int(np.argmax(err))
        assert err[k] <= TOL, (
            f"{label}: {name} differs from the core by {err[k]:.3e} at row {k} "
            f"(t={core['t'][k]}): FMU {got[k, j]!r}, core {core[name][k]!r}; "
            f"first row off: {int(np.argmax(err > TOL))}"
        )


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("case", list(CASES))
def test_controller_reproduces_core(unpack, core_run, version, case):
    args, params = CASES[case]
    core = core_run("--scenario", "paper-steps", *args)
    u = unpack(version, "TwoRotorController")
    s = u.started(f"ctrl_{case}", params=params)
    try:
        # Before the first doStep: the documented initial outputs.
        assert s.get("u", "u_R", "u_L", "theta_hat") == [0.0, 50.0, 50.0, 0.0]
        got = run_controller(s, core["t"], core["theta_ref"], core["y_a"], core["y_g"], TS)
    finally:
        s.free()
    _compare(got, core, f"{version} {case}")


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("case", ["cf-default", "bkf"])
def test_simulate_fmu_reproduces_core(artifacts, core_run, version, case):
    """fmpy.simulate_fmu with an input table at the sample instants.

    How fmpy applies inputs (fmpy 0.3.32, simulation.Input.interpolate): before each
    doStep(t, h) it sets the inputs linearly interpolated at t. With the table's time column
    equal to the core's t_k = k*Ts (the CSV prints them round-trip exact, and fmpy computes
    its communication points as start + n*output_interval, the same product), the weight of
    the left neighbour is exactly 0 and of the right one exactly 1, so the FMU sees row k's
    values unchanged at t_k. For co-simulation the communication step is output_interval
    (step_size only matters for Model Exchange); we pass both = Ts. fmpy records the outputs
    once after initialization and then after each step, so result row k+1 holds u_k: the
    comparison is shifted by one sample, and it is exact.
    """
    args, params = CASES[case]
    core = core_run("--scenario", "paper-steps", *args)
    n = core.size
    signals = np.zeros(n, dtype=[("time", np.float64), ("theta_ref", np.float64),
                                 ("y_a", np.float64), ("y_g", np.float64)])
    signals["time"] = core["t"]
    for c in ("theta_ref", "y_a", "y_g"):
        signals[c] = core[c]
    res = simulate_fmu(
        str(artifacts[(version, "TwoRotorController")]),
        start_time=0.0,
        stop_time=n * TS,
        step_size=TS,
        output_interval=TS,
        input=signals,
        start_values=params,
        output=["u", "u_R", "u_L", "theta_hat"],
    )
    assert res.size == n + 1, res.size
    assert np.allclose(res["time"][1:], core["t"] + TS, rtol=0, atol=1e-9)
    assert (res["u"][0], res["u_R"][0], res["u_L"][0], res["theta_hat"][0]) == (0.0, 50.0, 50.0, 0.0)
    got = np.column_stack([res[c][1:] for c in ("u", "u_R", "u_L", "theta_hat")])
    _compare(got, core, f"simulate_fmu {version} {case}")


@pytest.mark.parametrize("version", VERSIONS)
def test_samples_at_its_own_period_under_a_finer_master_step(unpack, core_run, version):
    """With the master stepping at Ts/3 the controller still samples at t_k = k*Ts only: the
    inputs set at t_k are the ones it uses, inputs set in between are ignored, and its outputs
    hold between samples."""
    core = core_run("--scenario", "paper-steps")
    n = 600  # 14.6 s: past the first reference step at 10 s
    u = unpack(version, "TwoRotorController")
    s = u.started("ctrl_fine")
    vin, vout = s.vrs(("theta_ref", "y_a", "y_g")), s.vrs(("u", "u_R", "u_L", "theta_hat"))
    got = np.empty((n, 4))
    h = TS / 3
    try:
        t = 0.0
        for k in range(n):
            s.set_reals(vin, [core["theta_ref"][k], core["y_a"][k], core["y_g"][k]])
            s.step(t, h)
            t += h
            got[k] = s.get_reals(vout)
            # garbage between the samples must not be used
            s.set_reals(vin, [99.0, -77.0, 55.0])
            s.step(t, h)
            t += h
            assert np.array_equal(s.get_reals(vout), got[k]), f"outputs changed between samples at k={k}"
            s.step(t, h)
            t += h
            # land the next communication point on the sample instant exactly
            t = (k + 1) * TS
    finally:
        s.free()
    _compare(got, core[:n], f"{version} fine master step")
