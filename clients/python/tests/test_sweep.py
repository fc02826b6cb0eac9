"""Tests of tworotor_client.sweep: Dask sweeps (batched tasks, on a LocalCluster and on a real
`dask scheduler` with `dask worker` processes) against in-process runs, the native engine
against the fmpy engine, a killed sweep resumed, cross-checks against the Rust core (`tworotor
simulate`) and the native co-simulation master (`tworotor cosim`), and the CLI path.

Needs the FMI 2.0 FMUs (target/fmu/fmi2, or TWOROTOR_FMU_DIR), the tworotor module
(clients/python-native) and, for the cross-checks, the release binary (target/release/tworotor,
or TWOROTOR_BIN); the test command builds all of them first.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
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



@pytest.fixture(autouse=True)
def _fmus_built():
    """The test command builds the FMUs first: a missing one is a failure, not a skip."""
    missing = [str(p) for p in (FMU_DIR / sweep.CONTROLLER_FILE, FMU_DIR / sweep.PLANT_FILE) if not p.is_file()]
    if missing:
        pytest.fail(f"FMI 2.0 FMUs not built: {', '.join(missing)} (run `cargo fmu`)")


@pytest.fixture
def needs_bin():
    if not BIN.is_file():
        pytest.fail(f"no tworotor binary at {BIN} (run `cargo build --release`)")

# 5 x 4 = 20 points.
GRID = {
    "kp": [0.2, 0.35, 0.5, 0.65, 0.8],
    "a_c": [2.0, 4.0, 6.0, 8.0],
}


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """A real cluster on loopback: a `dask scheduler` process and two `dask worker` processes
    (one single-threaded worker each), as a user would start them; stopped after the module."""
    d = tmp_path_factory.mktemp("cluster")
    info = d / "scheduler.json"
    dask = str(Path(sys.executable).with_name("dask"))
    common = {"cwd": str(d), "stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(info)], **common)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen(
                [dask, "worker", "--scheduler-file", str(info), "--nworkers", "1",
                 "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard",
                 "--death-timeout", "60"], **common))
        deadline = time.monotonic() + 90
        while not info.is_file():
            assert time.monotonic() < deadline, "dask scheduler did not start in 90 s"
            assert procs[0].poll() is None, "dask scheduler exited"
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        from dask.distributed import Client

        with Client(address, timeout=60) as c:
            c.wait_for_workers(2, timeout=90)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def _same_metrics(a, b):
    """Metrics equal bit for bit, NaN matching NaN."""
    for k in sweep.METRICS:
        x, y = a[k], b[k]
        assert (math.isnan(x) and math.isnan(y)) or x == y, (k, x, y)


def _expected(grid, scenario="step:15", stop=None, engine="native"):
    rows = [sweep.run_point(str(FMU_DIR), p, scenario, stop, engine=engine)
            for p in sweep.grid_points(grid)]
    return pd.DataFrame(rows, columns=list(grid) + list(sweep.METRICS))


# ------------------------------------------------------------------------------------------
# Sweeps on Dask


def test_local_cluster_sweep_equals_in_process_points():
    # dask=True: a LocalCluster even for a sweep this small (it would run in-process).
    df = sweep.run_sweep(str(FMU_DIR), GRID, "step:15", workers=2, progress=False, dask=True)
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


def test_sweep_on_an_existing_scheduler(cluster, capsys):
    grid = {"kd": [0.6, 0.86, 1.2], "plant.viscous": [0.0, 0.5]}
    df = sweep.run_sweep(
        str(FMU_DIR), grid, "paper-steps", metrics=["overshoot", "P"],
        scheduler=cluster, progress=True, stop=20.0, batch=2,
    )
    assert list(df.columns) == ["kd", "plant.viscous", "overshoot", "P"]
    assert "6/6" in capsys.readouterr().err  # the progress bar reached the end
    exp = _expected(grid, "paper-steps", 20.0)[["kd", "plant.viscous", "overshoot", "P"]]
    pd.testing.assert_frame_equal(df, exp, check_exact=True)
    # The client made by run_sweep is closed; the cluster it did not make still runs.
    from dask.distributed import Client

    with Client(cluster) as c:
        assert len(c.scheduler_info()["workers"]) == 2


def test_workers_get_the_fmus_from_the_client(cluster, tmp_path):
    """The FMUs go to the workers as bytes: the workers load their own copies, never the
    client's path, and give the same metrics."""
    import shutil

    mine = tmp_path / "client-only"
    mine.mkdir()
    for f in (sweep.CONTROLLER_FILE, sweep.PLANT_FILE):
        shutil.copy(FMU_DIR / f, mine / f)
    grid = {"kp": [0.3, 0.6], "kd": [0.7, 1.1]}
    df = sweep.run_sweep(str(mine), grid, "step:15", scheduler=cluster, progress=False, batch=1)
    pd.testing.assert_frame_equal(df, _expected(grid), check_exact=True)
    from dask.distributed import Client

    def loaded():
        from tworotor_client.sweep import engines

        return [(k[0], k[1], open(k[0], "rb").read() == open(k[1], "rb").read()) for k in engines._PLANS
                if k[2] == ("kp", "kd")]

    with Client(cluster) as c:
        per_worker = c.run(loaded)
    assert len(per_worker) == 2
    paths = [p for plans in per_worker.values() for p in plans]
    assert paths, per_worker  # the 3 points after the client's first ran on the workers
    for ctrl, plant, same in paths:
        assert not ctrl.startswith(str(mine)) and not plant.startswith(str(mine)), (ctrl, plant)
        assert Path(ctrl).name == sweep.CONTROLLER_FILE and not same
        assert Path(ctrl).read_bytes() == (mine / sweep.CONTROLLER_FILE).read_bytes()
        assert Path(plant).read_bytes() == (mine / sweep.PLANT_FILE).read_bytes()


def test_a_small_sweep_runs_in_this_process_without_dask_or_pandas(tmp_path):
    """200 points on 2 workers is about 0.1 s of work: no cluster is started (Dask is not even
    imported) and the CSV is written without pandas."""
    out = tmp_path / "small.csv"
    code = (
        "import sys\n"
        "from tworotor_client.sweep import cli\n"
        f"rc = cli.main(['--fmu-dir', {str(FMU_DIR)!r}, '--param', 'kp=0.2:0.8:10', '--param', 'a_c=2:8:20', "
        f"'--workers', '2', '--out', {str(out)!r}, '--no-progress'])\n"
        "print(rc, 'distributed' in sys.modules, 'pandas' in sys.modules)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       cwd=PKG_ROOT)
    assert r.returncode == 0 and r.stdout.split() == ["0", "False", "False"], r.stdout + r.stderr
    # round_trip: pandas' default float parser is not exact in the last digit.
    df = pd.read_csv(out, float_precision="round_trip")
    grid = {"kp": [float(f"{v:.12g}") for v in np.linspace(0.2, 0.8, 10)],
            "a_c": [float(f"{v:.12g}") for v in np.linspace(2, 8, 20)]}
    pd.testing.assert_frame_equal(df, sweep.run_sweep(str(FMU_DIR), grid, progress=False, dask=False),
                                  check_exact=True)


def test_native_and_fmpy_engines_agree_on_the_same_grid(cluster):
    grid = {"kp": [0.2, 0.5, 0.8], "a_c": [2.0, 6.0], "plant.viscous": [0.0, 0.4],
            "filter": [0, 3]}  # 24 points, every filter kind's code path in two of them
    native = sweep.run_sweep(str(FMU_DIR), grid, "paper-steps", scheduler=cluster,
                             progress=False, stop=25.0, engine="native")
    fmpy = sweep.run_sweep(str(FMU_DIR), grid, "paper-steps", scheduler=cluster,
                           progress=False, stop=25.0, engine="fmpy")
    assert list(native.columns) == list(fmpy.columns) and len(native) == 24
    pd.testing.assert_frame_equal(native[list(grid)], fmpy[list(grid)], check_exact=True)
    for m in sweep.METRICS:
        a, b = native[m].to_numpy(), fmpy[m].to_numpy()
        assert np.array_equal(np.isnan(a), np.isnan(b)), m
        np.testing.assert_allclose(a[~np.isnan(a)], b[~np.isnan(b)], rtol=0, atol=1e-9)
    assert native["overshoot"].nunique() > 12  # the grid does change the loop


def test_trajectories_of_the_two_engines_agree():
    params = {"kp": 0.5, "plant.viscous": 0.3, "noise": True, "seed": 3, "filter": 1}
    a = sweep.simulate(str(FMU_DIR), params, "paper-steps", 20.0, engine="native")
    b = sweep.simulate(str(FMU_DIR), params, "paper-steps", 20.0, engine="fmpy")
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=0, atol=1e-9, err_msg=k)
    with pytest.raises(ValueError, match="unknown engine 'ode'"):
        sweep.simulate(str(FMU_DIR), {}, engine="ode")


def test_batch_size_targets_task_seconds_and_balance():
    # 3 ms points (fmpy): 0.3 s tasks of 100 points; 0.5 ms points (native): 600.
    assert sweep.batch_size(0.003, 10_000, 2) == 100
    assert sweep.batch_size(0.0005, 10_000, 2) == 600
    # Never fewer than 4 tasks per worker, never an empty task.
    assert sweep.batch_size(0.0005, 1000, 2) == 125
    assert sweep.batch_size(0.0005, 3, 8) == 1
    assert sweep.batch_size(10.0, 50, 2) == 1


def test_the_last_tasks_shrink_so_that_workers_finish_together():
    from tworotor_client.sweep.batching import LAST_TASK_SECONDS, task_sizes

    sizes = task_sizes(0.0003, 10_000, 2)
    assert sum(sizes) == 10_000 and sizes[0] == sweep.batch_size(0.0003, 10_000, 2) == 1000
    assert all(a >= b for a, b in zip(sizes, sizes[1:]))  # never growing
    # Each task is at most half of what is left per worker, and never below about 30 ms of work.
    left = 10_000
    for k in sizes:
        assert k <= max(left / 4, round(LAST_TASK_SECONDS / 0.0003)) + 1, (k, left)
        left -= k
    assert sizes[-2] == 100 and sizes[-1] <= 100
    assert task_sizes(10.0, 5, 2) == [1] * 5 and task_sizes(0.001, 1, 3) == [1]


def _sweep_cmd(out, *extra):
    return [sys.executable, "-m", "tworotor_client.sweep", "--fmu-dir", str(FMU_DIR),
            "--param", "kp=0.2:0.8:25", "--param", "a_c=2:8:16", "--stop", "5",
            "--out", str(out), "--no-progress", *extra]


def test_killed_sweep_keeps_its_rows_and_resume_runs_only_the_rest(tmp_path):
    """400 points in tasks of 5 on 1 worker (fmpy engine: about 15 ms a task): killed with
    SIGKILL (the whole process group, cluster included) once rows are on disk, then resumed."""
    out = tmp_path / "sweep.csv"
    p = subprocess.Popen(_sweep_cmd(out, "--engine", "fmpy", "--workers", "1", "--batch", "5"),
                         cwd=tmp_path, start_new_session=True,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 120
    try:
        while True:
            assert time.monotonic() < deadline, "no rows in 120 s"
            assert p.poll() is None, p.stderr.read().decode()
            if out.is_file() and out.read_text().count("\n") >= 11:  # header + 2 tasks
                break
            time.sleep(0.01)
    finally:
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:  # it failed by itself: the assertion above says why
            pass
        p.wait(timeout=30)
    kept = out.read_text().splitlines()
    assert 11 <= len(kept) < 401, len(kept)
    done = len(kept) - 1
    # A kill mid-write leaves a torn last line: resume must drop it, not trust it.
    with open(out, "a") as f:
        f.write("0.35,4.4,12.")
    r = subprocess.run(_sweep_cmd(out, "--engine", "native", "--workers", "1", "--resume"),
                       cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert f"{done} of 400 points done, {400 - done} to run" in r.stderr, r.stderr
    df = pd.read_csv(out)
    grid = {"kp": [float(f"{v:.12g}") for v in np.linspace(0.2, 0.8, 25)],
            "a_c": [float(f"{v:.12g}") for v in np.linspace(2, 8, 16)]}
    exp = _expected(grid, "step:15", 5.0)
    assert len(df) == 400
    # Grid order, every point once; the fmpy rows before the kill and the native rows after
    # it agree with one uninterrupted native sweep (the engines agree to 1e-9).
    pd.testing.assert_frame_equal(df[["kp", "a_c"]], exp[["kp", "a_c"]], check_exact=True)
    pd.testing.assert_frame_equal(df, exp, check_exact=False, rtol=0, atol=1e-9)
    # Resuming a finished sweep runs nothing.
    r = subprocess.run(_sweep_cmd(out, "--workers", "1", "--resume"), cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "400 of 400 points done, 0 to run" in r.stderr, r.stderr
    assert pd.read_csv(out).equals(df)


def test_resume_refuses_a_file_of_another_sweep(tmp_path):
    out = tmp_path / "other.csv"
    out.write_text("kd,overshoot\n0.5,3.0\n")
    with pytest.raises(ValueError, match="has columns kd,overshoot"):
        sweep.run_sweep(str(FMU_DIR), {"kp": [0.3]}, out=str(out), resume=True, workers=1,
                        progress=False)
    assert out.read_text() == "kd,overshoot\n0.5,3.0\n"  # untouched


# ------------------------------------------------------------------------------------------
# Cross-checks against the Rust side


@pytest.mark.usefixtures("needs_bin")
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


@pytest.mark.usefixtures("needs_bin")
def test_paper_steps_reports_the_first_step():
    out = subprocess.run(
        [str(BIN), "simulate", "--scenario", "paper-steps", "--no-noise", "--json"],
        check=True, capture_output=True, text=True,
    ).stdout
    first = json.loads(out)["steps"][0]
    assert (first["from"], first["to"]) == (0.0, -15.0)
    p = sweep.run_point(str(FMU_DIR), {}, "paper-steps")
    assert abs(p["overshoot"] - first["overshoot_pct"]) < 1.5, (p, first)


@pytest.mark.usefixtures("needs_bin")
@pytest.mark.parametrize("params", [{}, {"kp": 0.5, "a_c": 4.0, "plant.viscous": 0.3}])
def test_theta_trajectory_matches_tworotor_cosim(tmp_path, params):
    csv = tmp_path / "run.csv"
    sets = []
    for name, value in params.items():
        inst_var = name if "." in name else f"controller.{name}"
        sets += ["--set", f"{inst_var}={value}"]
    subprocess.run(
        [str(BIN), "cosim", "--controller", str(FMU_DIR / sweep.CONTROLLER_FILE),
         "--plant", str(FMU_DIR / sweep.PLANT_FILE), "--scenario", "step:15",
         # the sweep runs round(10 / Ts) = 412 whole periods; cosim ends exactly at --stop
         "--stop", repr(412 * sweep.DEFAULT_TS),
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


def test_a_step_under_one_degree_reports_no_overshoot_percentage():
    # The core's rule (metrics::MIN_PERCENT_STEP): below a degree a percentage means nothing.
    small = sweep.run_point(str(FMU_DIR), {}, "step:0.5")
    assert math.isnan(small["overshoot"]) and small["iae"] > 0
    assert math.isfinite(sweep.run_point(str(FMU_DIR), {}, "step:1")["overshoot"])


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
        "--scheduler", cluster, "--out", str(out), "--plot", str(png),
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
        "--engine", "fmpy",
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
