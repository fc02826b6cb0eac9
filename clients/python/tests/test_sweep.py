"""Tests of tworotor_client.sweep: Dask sweeps against in-process runs, cross-checks against the
Rust core (`tworotor simulate`) and the native co-simulation master (`tworotor cosim`), and the
CLI path.

Needs the FMI 2.0 FMUs (target/fmu/fmi2, or TWOROTOR_FMU_DIR) and, for the cross-checks, the
release binary (target/release/tworotor, or TWOROTOR_BIN); whatever is missing is skipped.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

HERE = Path(__file__).resolve().parent
PKG_ROOT = HERE.parent  # clients/python
REPO = PKG_ROOT.parent.parent  # the project root
if str(PKG_ROOT) not in sys.path:
    sys.path.insert(0, str(PKG_ROOT))

from tworotor_client import sweep  # noqa: E402

FMU_DIR = Path(os.environ.get("TWOROTOR_FMU_DIR", REPO / "target" / "fmu" / "fmi2"))
BIN = Path(os.environ.get("TWOROTOR_BIN", REPO / "target" / "release" / "tworotor"))

pytestmark = pytest.mark.skipif(
    not (FMU_DIR / sweep.CONTROLLER_FILE).is_file() or not (FMU_DIR / sweep.PLANT_FILE).is_file(),
    reason=f"FMI 2.0 FMUs not built in {FMU_DIR}",
)
needs_bin = pytest.mark.skipif(not BIN.is_file(), reason=f"no tworotor binary at {BIN}")

# 5 x 4 = 20 points.
GRID = {
    "kp": [0.2, 0.35, 0.5, 0.65, 0.8],
    "a_c": [2.0, 4.0, 6.0, 8.0],
}


@pytest.fixture(scope="module")
def cluster():
    """An 'existing' Dask cluster of 2 worker processes, reached through its address."""
    from dask.distributed import LocalCluster

    c = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
    try:
        yield c
    finally:
        c.close()


def _same_metrics(a, b):
    """Metrics equal bit for bit, NaN matching NaN."""
    for k in sweep.METRICS:
        x, y = a[k], b[k]
        assert (math.isnan(x) and math.isnan(y)) or x == y, (k, x, y)


def _expected(grid, scenario="step:15", stop=None):
    rows = [sweep.run_point(str(FMU_DIR), p, scenario, stop) for p in sweep.grid_points(grid)]
    return pd.DataFrame(rows, columns=list(grid) + list(sweep.METRICS))


# ------------------------------------------------------------------------------------------
# Sweeps on Dask


def test_local_cluster_sweep_equals_in_process_points():
    df = sweep.run_sweep(str(FMU_DIR), GRID, "step:15", workers=2, progress=False)
    assert len(df) == 20
    assert list(df.columns) == ["kp", "a_c", "overshoot", "settling", "iae", "P"]
    # Grid order: the last parameter varies fastest.
    assert df["kp"].tolist() == [k for k in GRID["kp"] for _ in GRID["a_c"]]
    assert df["a_c"].tolist() == GRID["a_c"] * 5
    # Deterministic: bit-identical to the same points run one by one here (NaN == NaN).
    pd.testing.assert_frame_equal(df, _expected(GRID), check_exact=True)
    # And the grid actually changes the response.
    assert df["overshoot"].nunique() == 20
    assert np.all(np.isfinite(df["overshoot"])) and np.all(df["P"] >= 0)


def test_sweep_on_an_existing_scheduler(cluster):
    grid = {"kd": [0.6, 0.86, 1.2], "plant.viscous": [0.0, 0.5]}
    df = sweep.run_sweep(
        str(FMU_DIR), grid, "paper-steps", metrics=["overshoot", "P"],
        scheduler=cluster.scheduler_address, progress=True, stop=20.0,
    )
    assert list(df.columns) == ["kd", "plant.viscous", "overshoot", "P"]
    exp = _expected(grid, "paper-steps", 20.0)[["kd", "plant.viscous", "overshoot", "P"]]
    pd.testing.assert_frame_equal(df, exp, check_exact=True)
    # The client made by run_sweep is closed; the cluster it did not make still runs.
    from dask.distributed import Client

    with Client(cluster.scheduler_address) as c:
        assert len(c.scheduler_info()["workers"]) == 2


# ------------------------------------------------------------------------------------------
# Cross-checks against the Rust side


@needs_bin
def test_overshoot_matches_core_simulate_at_paper_gains():
    out = subprocess.run(
        [str(BIN), "simulate", "--scenario", "step:15", "--no-noise", "--json"],
        check=True, capture_output=True, text=True,
    ).stdout
    core = json.loads(out)["steps"][0]
    # The paper's hardware gains are the FMU's defaults; set them explicitly anyway.
    p = sweep.run_point(str(FMU_DIR), {"kp": 0.38, "ki": 0.3, "kd": 0.86}, "step:15")
    assert abs(p["overshoot"] - core["overshoot_pct"]) < 1.5, (p, core)
    # The encoder quantization is the only difference: IAE agrees closely too.
    assert abs(p["iae"] - core["iae"]) < 0.05 * core["iae"]
    if core["settling_time"] is None:
        assert math.isnan(p["settling"])
    else:
        assert abs(p["settling"] - core["settling_time"]) < 0.5


@needs_bin
def test_paper_steps_reports_the_first_step():
    out = subprocess.run(
        [str(BIN), "simulate", "--scenario", "paper-steps", "--no-noise", "--json"],
        check=True, capture_output=True, text=True,
    ).stdout
    first = json.loads(out)["steps"][0]
    assert (first["from"], first["to"]) == (0.0, -15.0)
    p = sweep.run_point(str(FMU_DIR), {}, "paper-steps")
    assert abs(p["overshoot"] - first["overshoot_pct"]) < 1.5, (p, first)


@needs_bin
@pytest.mark.parametrize("params", [{}, {"kp": 0.5, "a_c": 4.0, "plant.viscous": 0.3}])
def test_theta_trajectory_matches_tworotor_cosim(tmp_path, params):
    csv = tmp_path / "run.csv"
    sets = []
    for name, value in params.items():
        inst_var = name if "." in name else f"controller.{name}"
        sets += ["--set", f"{inst_var}={value}"]
    subprocess.run(
        [str(BIN), "cosim", "--controller", str(FMU_DIR / sweep.CONTROLLER_FILE),
         "--plant", str(FMU_DIR / sweep.PLANT_FILE), "--scenario", "step:15", "--stop", "10",
         "--out", str(csv), "--quiet", *sets],
        check=True, capture_output=True, text=True,
    )
    ref = pd.read_csv(csv)
    run = sweep.simulate(str(FMU_DIR), params, "step:15", 10.0)
    # cosim writes a row at t_0 and after each communication step: theta at t_0 .. t_n.
    theta = np.append(run["theta"], run["theta_end"])
    t = np.append(run["t"], run["t_end"])
    assert len(ref) == len(theta) == 413
    np.testing.assert_allclose(ref["time"].to_numpy(), t, rtol=0, atol=1e-9)
    np.testing.assert_allclose(ref["plant.theta"].to_numpy(), theta, rtol=0, atol=1e-9)
    # The controller's outputs of row k+1 are the ones computed at t_k.
    np.testing.assert_allclose(
        ref["controller.theta_hat"].to_numpy()[1:], run["theta_hat"], rtol=0, atol=1e-9
    )
    assert np.ptp(theta) > 10.0  # it did move


# ------------------------------------------------------------------------------------------
# Parameters and metrics


def test_parameter_names_and_types():
    base = sweep.run_point(str(FMU_DIR), {}, "step:15")
    # Prefixed and bare names address the same variable.
    a = sweep.run_point(str(FMU_DIR), {"kp": 0.5}, "step:15")
    b = sweep.run_point(str(FMU_DIR), {"controller.kp": 0.5}, "step:15")
    _same_metrics(a, b)
    assert a["overshoot"] != base["overshoot"]
    # Integer and Boolean parameters accept whole floats and 0/1 (as a grid gives them).
    k1 = sweep.run_point(str(FMU_DIR), {"filter": 1.0, "noise": 1.0, "seed": 7.0}, "step:15")
    k2 = sweep.run_point(str(FMU_DIR), {"filter": 1, "noise": True, "seed": 7}, "step:15")
    _same_metrics(k1, k2)
    assert k1["P"] > base["P"]  # sensor noise makes estimation worse
    with pytest.raises(ValueError, match="integer"):
        sweep.run_point(str(FMU_DIR), {"filter": 1.5}, "step:15")
    with pytest.raises(ValueError, match="unknown parameter"):
        sweep.run_point(str(FMU_DIR), {"no_such": 1.0}, "step:15")
    with pytest.raises(ValueError, match="not a parameter"):
        sweep.run_point(str(FMU_DIR), {"theta_ref": 1.0}, "step:15")
    with pytest.raises(ValueError, match="unknown metric"):
        sweep.run_point(str(FMU_DIR), {}, "step:15", metrics=["rms"])
    # A metric subset returns only those.
    only = sweep.run_point(str(FMU_DIR), {"kd": 1.0}, "step:15", metrics="P")
    assert set(only) == {"kd", "P"}


def test_step_metrics_formulas():
    # A first-order response 1 - exp(-t/tau) from t = 1: no overshoot, 2 % settling = tau ln 50.
    tau, dt = 0.5, 1e-3
    t = np.arange(0, 10, dt)
    y = np.where(t >= 1.0, 1.0 - np.exp(-(t - 1.0) / tau), 0.0)
    m = sweep.step_metrics(t, y, 1.0, 10.0, 0.0, 1.0)
    assert m["overshoot"] == 0.0
    assert abs(m["settling"] - tau * math.log(50)) < 2 * dt
    assert abs(m["iae"] - tau) < 2e-3
    # Never settling -> NaN.
    m = sweep.step_metrics(t, 0.5 * (t >= 1.0), 1.0, 10.0, 0.0, 1.0)
    assert math.isnan(m["settling"])


# ------------------------------------------------------------------------------------------
# CLI


def _parser():
    p = argparse.ArgumentParser(prog="tworotor-client sweep")
    sweep.add_sweep_arguments(p)
    return p


def test_cli_writes_csv_and_heatmap(tmp_path, cluster):
    out, png = tmp_path / "sweep.csv", tmp_path / "sweep.png"
    args = _parser().parse_args([
        "--fmu-dir", str(FMU_DIR), "--param", "kp=0.2:0.8:3", "--param", "kd=0.6:1.2:2",
        "--scenario", "step:15", "--metric", "settling", "--stop", "10",
        "--scheduler", cluster.scheduler_address, "--out", str(out), "--plot", str(png),
        "--no-progress",
    ])
    assert sweep.sweep_main(args) == 0
    df = pd.read_csv(out)
    assert list(df.columns) == ["kp", "kd", "overshoot", "settling", "iae", "P"]
    assert len(df) == 6
    np.testing.assert_allclose(df["kp"], [0.2, 0.2, 0.5, 0.5, 0.8, 0.8])
    np.testing.assert_allclose(df["kd"], [0.6, 1.2] * 3)
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_line_plot_one_param(tmp_path):
    out, png = tmp_path / "s.csv", tmp_path / "s.png"
    args = _parser().parse_args([
        "--fmu-dir", str(FMU_DIR), "--param", "a_c=1,5.3,9", "--metric", "P",
        "--workers", "1", "--out", str(out), "--plot", str(png), "--no-progress",
    ])
    assert sweep.sweep_main(args) == 0
    df = pd.read_csv(out)
    assert df["a_c"].tolist() == [1.0, 5.3, 9.0] and png.stat().st_size > 1000


@pytest.mark.parametrize(
    "spec",
    ["kp", "kp=0.2:0.8", "kp=a:b:3", "kp=0.2:0.8:0", "kp=0.2:0.8:2.5", "=0:1:3", "kp=",
     "kp=0.2:0.8:3:4", "no_such=0:1:2"],
)
def test_bad_param_is_a_one_line_error(tmp_path, capsys, spec):
    out = tmp_path / "x.csv"
    args = _parser().parse_args(
        ["--fmu-dir", str(FMU_DIR), "--param", spec, "--out", str(out), "--no-progress"]
    )
    assert sweep.sweep_main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("tworotor-client sweep: error:") and "\n" not in err, err
    assert not out.exists()


def test_bad_scenario_and_missing_fmus(tmp_path, capsys):
    p = _parser()
    a = p.parse_args(["--fmu-dir", str(FMU_DIR), "--param", "kp=0.2:0.8:3",
                      "--scenario", "ramp:3", "--out", str(tmp_path / "x.csv")])
    assert sweep.sweep_main(a) == 2
    a = p.parse_args(["--fmu-dir", str(tmp_path), "--param", "kp=0.2:0.8:3",
                      "--out", str(tmp_path / "x.csv")])
    assert sweep.sweep_main(a) == 2
    errs = capsys.readouterr().err.strip().splitlines()
    assert len(errs) == 2 and "scenario" in errs[0] and "TwoRotorController.fmu" in errs[1]
