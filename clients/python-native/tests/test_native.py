"""Tests of the `tworotor` extension module: the estimators, designs, simulations and
co-simulations it returns against the `tworotor` CLI's files and against formulas written
here, its errors, and that the GIL is released while the core runs.

Needs the module installed (pip install ./clients/python-native), the release binary
(target/release/tworotor or TWOROTOR_BIN) and the FMUs of `cargo fmu` (target/fmu); the test
command builds all three before it runs these, so nothing here is skipped there.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import tworotor

REPO = Path(__file__).resolve().parents[3]
BIN = Path(os.environ.get("TWOROTOR_BIN", REPO / "target" / "release" / "tworotor"))
FMU = Path(os.environ.get("TWOROTOR_FMU_ROOT", REPO / "target" / "fmu"))
CONTROLLER = FMU / "fmi2" / "TwoRotorController.fmu"
PLANT = FMU / "fmi2" / "TwoRotorPlant.fmu"
SSP = FMU / "TwoRotorLoop.ssp"


def cli(*args: str) -> str:
    return subprocess.run([str(BIN), *map(str, args)], check=True, capture_output=True,
                          text=True).stdout


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    """A hand-shake log written by the CLI, read back with pandas."""
    p = tmp_path_factory.mktemp("log") / "hs.csv"
    cli("dataset", "--scenario", "handshake", "--seed", "3", "--duration", "20",
        "--gyro-bias", "1.6", "--out", p)
    return p, pd.read_csv(p)


# ------------------------------------------------------------------------------------------
# estimate


@pytest.mark.parametrize("filt,opts", [
    ("cf", {"a_c": 4.0}), ("kf", {"q": 2e4, "r_a": 0.5}), ("ikf", {}), ("bkf", {"q_bias": 0.02}),
])
def test_estimate_equals_the_cli_for_every_filter(log, tmp_path, filt, opts):
    path, df = log
    out = tmp_path / "est.csv"
    flags = [f"--{k.replace('_', '-')}={v}" for k, v in opts.items()]
    cli("estimate", "--input", path, "--filter", filt, "--ts", "0.0243", "--output", out, *flags)
    ref = pd.read_csv(out)["theta_hat"].to_numpy()
    got = tworotor.estimate(df["y_a"], df["y_g"], filt, 0.0243, **opts)
    assert isinstance(got, np.ndarray) and got.dtype == np.float64 and got.shape == ref.shape
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)


def test_complementary_filter_against_its_formula():
    rng = np.random.default_rng(5)
    n, ts, a_c = 2000, 0.0243, 5.3
    y_a, y_g = rng.normal(0, 3, n), rng.normal(0, 10, n)
    phi = math.exp(-a_c * ts)
    th, want = y_a[0], np.empty(n)
    for k in range(n):  # theta_k = phi (theta_{k-1} + Ts y_g) + (1 - phi) y_a, from theta = y_a[0]
        th = phi * (th + ts * y_g[k]) + (1 - phi) * y_a[k]
        want[k] = th
    np.testing.assert_allclose(tworotor.estimate(y_a, y_g, a_c=a_c), want, rtol=0, atol=1e-9)


def test_estimate_takes_any_float_array_like():
    rng = np.random.default_rng(1)
    y = rng.normal(0, 5, (400, 2))
    ref = tworotor.estimate(np.ascontiguousarray(y[:, 0]), np.ascontiguousarray(y[:, 1]))
    # float64 arrays, strided or not, are handed over as they are (no copy before the call).
    col = y[:, 0]
    assert tworotor._samples("y_a", col) is col
    # Strided float64 views (read in place), lists, float32 and int arrays.
    np.testing.assert_array_equal(tworotor.estimate(y[:, 0], y[:, 1]), ref)
    np.testing.assert_array_equal(tworotor.estimate(list(y[:, 0]), list(y[:, 1])), ref)
    f32 = tworotor.estimate(y[:, 0].astype(np.float32), y[:, 1].astype(np.float32))
    np.testing.assert_allclose(f32, ref, atol=1e-4)
    ints = tworotor.estimate(np.arange(10), np.zeros(10, dtype=np.int64))
    assert ints[0] == 0.0 and 0 < ints[-1] < 9
    assert tworotor.estimate([], []).shape == (0,)


def test_non_finite_samples_are_held_not_propagated():
    y_a = np.array([0.0, 1.0, np.nan, 1.0, np.inf, 1.0])
    out = tworotor.estimate(y_a, np.zeros(6), "kf")
    assert np.all(np.isfinite(out))


@pytest.mark.parametrize("kwargs,match", [
    ({"a_c": -1.0}, r"a_c = -1 is out of range: must be in \[1e-6, 1e4\] rad/s"),
    ({"a_c": float("nan")}, "a_c must be a finite number"),
    ({"filter": "ekf"}, "ekf"),
    ({"ts": 0.0}, "Ts"),
    ({"filter": "kf", "q": -5.0}, "q = -5 is out of range"),
])
def test_estimate_errors_name_the_parameter_and_limit(kwargs, match):
    with pytest.raises(ValueError, match=match):
        tworotor.estimate(np.zeros(5), np.zeros(5), **kwargs)


def test_estimate_shape_and_name_errors():
    with pytest.raises(ValueError, match="y_a has 5 samples and y_g has 4"):
        tworotor.estimate(np.zeros(5), np.zeros(4))
    with pytest.raises(ValueError, match="1-D"):
        tworotor.estimate(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(TypeError, match="no_such"):
        tworotor.estimate(np.zeros(5), np.zeros(5), no_such=1.0)
    with pytest.raises(ValueError):
        tworotor.estimate(["a"], [1.0])


def test_gil_is_released_while_the_core_runs():
    """A Python thread counts while the main thread estimates 4e6 samples: with the GIL held
    for the whole call it could not run at all during it."""
    y = np.zeros(4_000_000)
    count, stop = [0], threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        time.sleep(0.05)
        c0 = count[0]
        t0 = time.perf_counter()
        tworotor.estimate(y, y, "kf")
        dt = time.perf_counter() - t0
        c1 = count[0]
    finally:
        stop.set()
        t.join()
    # Python's switch interval is 5 ms: a call that held the GIL would allow at most a couple
    # of increments; released, the counter runs at full speed beside it.
    assert dt > 0.02, dt
    assert c1 - c0 > 10_000, (c1 - c0, dt)


# ------------------------------------------------------------------------------------------
# design and analyze


def test_design_equals_the_cli_and_meets_its_ratios():
    d = tworotor.design(alpha1=2.6)
    assert d == json.loads(cli("design", "--alpha1", "2.6", "--json"))
    # Independently: the characteristic ratios of the closed-loop polynomial
    # a_i^2 / (a_{i-1} a_{i+1}) are eq. (17)'s targets, and tau = a_1 / a_0.
    a = d["poly"]
    alphas = [a[i] ** 2 / (a[i - 1] * a[i + 1]) for i in (1, 2, 3)]
    np.testing.assert_allclose(alphas, [2.6, 0.8536 * 2.6, 2.6], rtol=1e-3)
    assert abs(d["tau"] - a[1] / a[0]) < 1e-12
    t = tworotor.design(2.6, tau=1.2)
    assert abs(t["tau"] - 1.2) < 1e-9 and t["mode"] == {"tau": 1.2}


def test_analyze_poles_are_the_roots_of_the_polynomial():
    a = tworotor.analyze(0.86, 0.38, 0.3)
    assert a == json.loads(cli("design", "--analyze", "0.86,0.38,0.3", "--json"))
    roots = np.roots(a["poly"][::-1])
    got = [complex(re, im) for re, im in a["poles"]]
    np.testing.assert_allclose(sorted(roots, key=lambda z: (z.real, z.imag)),
                               sorted(got, key=lambda z: (z.real, z.imag)), atol=1e-9)
    # The slow pair of the paper's hardware gains (ARCHITECTURE.md).
    assert any(abs(p - complex(-0.215, 0.560)) < 2e-3 for p in got)
    assert a["stable"] is True


def test_design_errors():
    with pytest.raises(ValueError, match="alpha"):
        tworotor.design(alpha1=-1.0)
    with pytest.raises(ValueError, match="ki must be a finite number"):
        tworotor.analyze(0.86, 0.38, float("nan"))


# ------------------------------------------------------------------------------------------
# simulate


@pytest.mark.parametrize("flags,kw", [
    (["--scenario", "step:15", "--no-noise"], {"scenario": "step:15", "noise": False}),
    (["--scenario", "paper-steps", "--filter", "bkf", "--gyro-bias", "1.5", "--structure", "i-pd",
      "--gains", "0.9,0.4,0.25", "--nonlinear", "--seed", "4", "--duration", "25"],
     {"scenario": "paper-steps", "filter": "bkf", "gyro_bias": 1.5, "structure": "i-pd",
      "gains": (0.9, 0.4, 0.25), "nonlinear": True, "seed": 4, "duration": 25.0}),
])
def test_simulate_equals_the_cli_run(tmp_path, flags, kw):
    out = tmp_path / "run.csv"
    summary = json.loads(cli("simulate", *flags, "--out", out, "--json"))
    ref = pd.read_csv(out)
    df = tworotor.simulate(**kw)
    assert list(df.columns) == list(ref.columns) == list(tworotor.RUN_COLUMNS)
    assert len(df) == len(ref) > 400
    np.testing.assert_allclose(df.to_numpy(), ref.to_numpy(), rtol=0, atol=1e-9)
    assert df.attrs["steps"] == summary["steps"]
    assert df.attrs["estimation"]["P"] == pytest.approx(summary["estimation"]["P"], rel=1e-12)


@pytest.mark.parametrize("kwargs,err,match", [
    ({"scenario": "ramp:3"}, ValueError, "unknown scenario 'ramp:3'"),
    ({"ts": 5.0}, ValueError, "Ts"),
    ({"gains": (1.0, 2.0)}, ValueError, "three numbers"),
    ({"gains": "1,x,2"}, ValueError, "'x' is not a number"),
    ({"structure": "p-id"}, ValueError, "unknown structure 'p-id'"),
    ({"a_c": 0.0}, ValueError, "a_c = 0 is out of range"),
    ({"seed": -1}, OverflowError, None),
    ({"bogus": 1}, TypeError, "bogus"),
])
def test_simulate_errors(kwargs, err, match):
    with pytest.raises(err, match=match):
        tworotor.simulate(**kwargs)


@pytest.mark.parametrize("filter,structure", [
    ("indirect_kalman", "PI_D"), ("INDIRECT-KALMAN", "pi-d"), ("ikf", "pi_d"),
])
def test_names_read_as_in_every_language(filter, structure):
    # The core's one table (crates/tworotor-core/src/names.rs): case ignored, _ read as -, the
    # same names the CLI and the Python client take.
    a = tworotor.simulate("step:5", filter=filter, structure=structure, duration=2.0, noise=False)
    b = tworotor.simulate("step:5", filter="ikf", structure="pi-d", duration=2.0, noise=False)
    assert a.equals(b)
    for old in ("pid", "fig4", "ipd"):
        with pytest.raises(ValueError, match=f"unknown structure '{old}'"):
            tworotor.simulate(structure=old)


# ------------------------------------------------------------------------------------------
# cosim


def test_cosim_equals_tworotor_cosim(tmp_path):
    out = tmp_path / "run.csv"
    cli("cosim", "--controller", CONTROLLER, "--plant", PLANT, "--scenario", "step:15",
        "--stop", "5", "--set", "plant.viscous=0.3", "--set", "controller.filter=1",
        "--out", out, "--quiet")
    ref = pd.read_csv(out)
    df = tworotor.cosim(CONTROLLER, PLANT, scenario="step:15", stop=5.0,
                        set={"plant.viscous": 0.3, "controller.filter": 1})
    assert list(df.columns) == list(ref.columns)
    assert len(df) == len(ref) == round(5 / 0.0243) + 1
    np.testing.assert_allclose(df.to_numpy(), ref.to_numpy(), rtol=0, atol=1e-9)
    assert df["plant.theta"].iloc[-1] > 10.0  # it followed the step


def test_cosim_ssp_and_table_scenario(tmp_path):
    out = tmp_path / "ssp.csv"
    cli("cosim", SSP, "--scenario", "paper-steps", "--stop", "12", "--out", out, "--quiet")
    ref = pd.read_csv(out)
    df = tworotor.cosim(ssp=SSP, scenario="paper-steps", stop=12.0)
    np.testing.assert_allclose(df.to_numpy(), ref.to_numpy(), rtol=0, atol=1e-9)
    # A table holding theta_ref at -15 from t = 10 s is paper-steps' first 20 s.
    table = {"t": [0.0, 10.0], "theta_ref": [0.0, -15.0]}
    tab = tworotor.cosim(CONTROLLER, PLANT, scenario=table, stop=12.0)
    np.testing.assert_allclose(tab.to_numpy(), ref.to_numpy(), rtol=0, atol=1e-9)
    csv = tmp_path / "ref.csv"
    pd.DataFrame(table).to_csv(csv, index=False)
    names, arr = tworotor.cosim(CONTROLLER, PLANT, scenario=csv, stop=12.0, frame=False)
    assert names == list(ref.columns) and np.array_equal(arr, tab.to_numpy())


def test_cosim_says_when_an_fmu_ends_the_run_early(tmp_path):
    """The Probe FMU (tests/fmu/probe, built here) ends the simulation at t_end: the rows stop
    there (as `tworotor cosim` writes them) with a RuntimeWarning naming the instance."""
    import sys
    sys.path.insert(0, str(REPO / "tests" / "fmu"))
    from probebuild import build_probe
    probe = build_probe(3, tmp_path / "fmi3")
    table = {"t": [0.0], "controller.u": [1.0], "plant.u": [1.0]}
    with pytest.warns(RuntimeWarning, match="instance 'controller' ended the simulation at t = 0.5"):
        df = tworotor.cosim(probe, probe, scenario=table, stop=1.0, step=0.1,
                            set={"controller.t_end": 0.45})
    # FMI 3: the step to 0.5 completes with terminateSimulation; rows at 0, 0.1, ..., 0.5.
    assert len(df) == 6 and df["time"].iloc[-1] == pytest.approx(0.5)
    out = tmp_path / "probe.csv"
    p = subprocess.run([str(BIN), "cosim", "--fmu", f"controller={probe}", "--fmu",
                        f"plant={probe}", "--set", "controller.t_end=0.45", "--set",
                        "controller.u=1", "--set", "plant.u=1", "--stop", "1", "--step", "0.1",
                        "--out", str(out), "--quiet"], capture_output=True, text=True)
    assert p.returncode == 0 and "ended the simulation" in p.stderr, p.stderr
    # round_trip: pandas' default float parser reads 0.30000000000000004 as 0.3.
    ref = pd.read_csv(out, float_precision="round_trip")
    np.testing.assert_array_equal(df["time"].to_numpy(), ref["time"].to_numpy())


def test_cosim_errors_name_the_problem(tmp_path):
    with pytest.raises(tworotor.FmiError, match="nope.fmu"):
        tworotor.cosim(tmp_path / "nope.fmu", PLANT, stop=1.0)
    with pytest.raises(tworotor.FmiError, match="no_such"):
        tworotor.cosim(CONTROLLER, PLANT, stop=1.0, set={"plant.no_such": 1.0})
    # The FMU refuses the value (its log names it); the call that failed is named here.
    with pytest.raises(tworotor.FmiError, match="fmi2SetReal of instance 'controller'"):
        tworotor.cosim(CONTROLLER, PLANT, stop=1.0, set={"controller.kp": float("nan")})
    with pytest.raises(tworotor.FmiError, match="give ssp="):
        tworotor.cosim(CONTROLLER, stop=1.0)
    with pytest.raises(ValueError, match="positive"):
        tworotor.cosim(CONTROLLER, PLANT, stop=-1.0)
    with pytest.raises(ValueError, match="expected FROM=TO"):
        tworotor.cosim(CONTROLLER, PLANT, stop=1.0, connect=["plant.y_a"])
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(tworotor.FmiError, match="bad.fmu"):
        tworotor.cosim(bad, PLANT, stop=1.0)
    # Still usable after every failure.
    assert len(tworotor.cosim(CONTROLLER, PLANT, scenario="step:5", stop=0.5)) == 22


def test_variables_lists_the_fmu_table():
    v = {x["name"]: x for x in tworotor.variables(CONTROLLER)}
    assert v["kp"]["causality"] == "parameter" and v["kp"]["type"] == "Real"
    assert v["filter"]["type"] == "Integer" and v["theta_ref"]["causality"] == "input"
    assert float(v["Ts"]["start"]) == 0.0243


# ------------------------------------------------------------------------------------------
# scenarios, metrics and SweepPlan (the sweep's engine)


def test_scenarios_are_the_papers():
    s = tworotor.scenario("paper-steps")
    # The paper's Fig. 13: 0, -15, 0, 15, 0 deg, 10 s each.
    assert s["duration"] == 50.0
    assert s["steps"] == [(10.0, 0.0, -15.0), (20.0, -15.0, 0.0), (30.0, 0.0, 15.0), (40.0, 15.0, 0.0)]
    assert tworotor.scenario("step:7.5") == {"name": "step:7.5", "duration": 10.0, "steps": [(1.0, 0.0, 7.5)]}
    ref = tworotor.reference("paper-steps", [0.0, 9.99, 10.0, 25.0, 35.0, 49.0])
    assert ref.tolist() == [0.0, 0.0, -15.0, 0.0, 15.0, 0.0]
    with pytest.raises(ValueError, match="expected step:X or paper-steps"):
        tworotor.scenario("handshake")
    with pytest.raises(ValueError, match=r"\|X\| <= 90"):
        tworotor.scenario("step:100")


def _metrics_here(t, y, theta_hat, t0, t1, frm, to):
    """The sweep's metrics computed here with numpy, from their definitions: overshoot (% of
    the step), 2 % settling time, IAE (rectangle rule) over [t0, t1), and P over the run."""
    w = np.nonzero((t >= t0 - 1e-12) & (t < t1 - 1e-12))[0]
    z = (y[w] - frm) / (to - frm)
    out = np.nonzero(np.abs(z - 1.0) > 0.02)[0]
    settling = 0.0 if out.size == 0 else (
        float(t[w[out[-1] + 1]] - t0) if out[-1] + 1 < w.size else math.nan)
    iae = float(np.sum(np.abs(to - y[w[:-1]]) * np.diff(t[w])))
    return [max((z.max() - 1.0) * 100.0, 0.0), settling, iae, float(np.sum((theta_hat - y) ** 2))]


def test_sweep_plan_metrics_equal_the_definitions_on_cosim_runs():
    plan = tworotor.SweepPlan(CONTROLLER, PLANT, ["kp", "plant.viscous"])
    points = [[0.3, 0.0], [0.6, 0.4], [0.9, 0.1]]
    got = plan.run("paper-steps", 25.0, points)
    assert got.shape == (3, 4) and list(tworotor.METRICS) == ["overshoot", "settling", "iae", "P"]
    n = round(25.0 / 0.0243)
    for (kp, visc), row in zip(points, got):
        names, data = tworotor.cosim(CONTROLLER, PLANT, scenario="paper-steps", stop=n * 0.0243,
                                     set={"controller.kp": kp, "plant.viscous": visc}, frame=False)
        col = {c: i for i, c in enumerate(names)}
        # Row k: the plant at t_k; the controller's outputs of row k + 1 were computed at t_k.
        t, y = data[:n, 0], data[:n, col["plant.theta"]]
        theta_hat = data[1:, col["controller.theta_hat"]]
        want = _metrics_here(t, y, theta_hat, 10.0, 20.0, 0.0, -15.0)
        np.testing.assert_allclose(row, want, rtol=1e-12, atol=1e-12)
    assert len(set(got[:, 0])) == 3  # the points differ


def test_a_reused_loop_runs_each_point_as_a_fresh_one():
    """Points run one after another on one pair of instances, reset in between: a point's
    metrics do not depend on the points before it (sensor noise and its seed included)."""
    names = ["kp", "plant.noise", "plant.seed", "filter"]
    a, b = [0.4, True, 3, 1], [0.8, True, 4, 3]
    plan = tworotor.SweepPlan(CONTROLLER, PLANT, names)
    rows = plan.run("step:15", 10.0, [a, b, a, b, a])
    same = lambda x, y: np.array_equal(x, y, equal_nan=True)  # noqa: E731 (settling may be NaN)
    assert same(rows[0], rows[2]) and same(rows[0], rows[4])
    assert same(rows[1], rows[3]) and not same(rows[0], rows[1])
    # One pair of instances for all five points.
    assert plan.loops_made == 1
    fresh = tworotor.SweepPlan(CONTROLLER, PLANT, list(reversed(names)))
    np.testing.assert_array_equal(fresh.run("step:15", 10.0, [list(reversed(a))])[0], rows[0])
    # And a point of the plan is the same run as its trajectory.
    tr = plan.trajectory("step:15", 10.0, a)
    m = tworotor.sweep_metrics("step:15", tr["t"], tr["theta"], tr["theta_hat"])
    assert same(np.array([m[k] for k in tworotor.METRICS]), rows[0])


def test_sweep_plan_types_values_and_names_the_bad_ones():
    plan = tworotor.SweepPlan(CONTROLLER, PLANT, ["filter", "noise", "r_a"])
    # A whole float is an Integer, 1.0 a Boolean; r_a exists in both FMUs and is set in both.
    p = plan.point("step:15", None, [1.0, 1.0, 0.5])
    assert p["ts"] == 0.0243 and p["n"] == round(10.0 / 0.0243)
    assert p["sets"] == [("controller", "filter", p["sets"][0][2], "Integer", 1),
                         ("plant", "noise", p["sets"][1][2], "Boolean", True),
                         ("controller", "r_a", p["sets"][2][2], "Real", 0.5),
                         ("plant", "r_a", p["sets"][3][2], "Real", 0.5)]
    with pytest.raises(ValueError, match=r"point 1 \(filter = 1.5, noise = 1, r_a = 0.5\): parameter filter \(Integer\): '1.5' is not an integer"):
        plan.run("step:15", 10.0, [[1, 1, 0.5], [1.5, 1, 0.5]])
    with pytest.raises(ValueError, match="parameter noise \\(Boolean\\): '2' is not true, false, 1 or 0"):
        plan.point("step:15", None, [1, 2, 0.5])
    with pytest.raises(ValueError, match="unknown parameter 'no_such'"):
        tworotor.SweepPlan(CONTROLLER, PLANT, ["no_such"])
    with pytest.raises(ValueError, match="controller.theta_ref is a input variable, not a parameter"):
        tworotor.SweepPlan(CONTROLLER, PLANT, ["theta_ref"])
    with pytest.raises(ValueError, match="unknown instance 'rotor' \\(expected controller or plant\\)"):
        tworotor.SweepPlan(CONTROLLER, PLANT, ["rotor.kp"])
    with pytest.raises(ValueError, match="3 values for 2 parameters"):
        tworotor.SweepPlan(CONTROLLER, PLANT, ["kp", "kd"]).run("step:15", None, [[1, 2, 3]])
    # The FMU refuses a value: the point is named, and the plan still runs afterwards.
    kp = tworotor.SweepPlan(CONTROLLER, PLANT, ["kp"])
    with pytest.raises(tworotor.FmiError, match=r"point 1 \(kp = NaN\): fmi2SetReal of instance 'controller'"):
        kp.run("step:15", 1.0, [[0.5], [math.nan]])
    assert kp.run("step:15", 1.0, [[0.5]]).shape == (1, 4)
    with pytest.raises(ValueError, match=r"point 0 \(Ts = -1\): Ts = -1: must be positive"):
        tworotor.SweepPlan(CONTROLLER, PLANT, ["Ts"]).run("step:15", 1.0, [[-1.0]])


def test_sweep_plan_releases_the_gil():
    """As for estimate: a Python thread counts while one call runs 400 points."""
    plan = tworotor.SweepPlan(CONTROLLER, PLANT, ["kp"])
    points = [[0.2 + 0.001 * i] for i in range(400)]
    count, stop = [0], threading.Event()

    def spin():
        while not stop.is_set():
            count[0] += 1

    t = threading.Thread(target=spin)
    t.start()
    try:
        time.sleep(0.05)
        c0 = count[0]
        t0 = time.perf_counter()
        plan.run("step:15", 10.0, points)
        dt = time.perf_counter() - t0
        c1 = count[0]
    finally:
        stop.set()
        t.join()
    assert dt > 0.02, dt
    assert c1 - c0 > 10_000, (c1 - c0, dt)
