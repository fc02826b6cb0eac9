"""The native co-simulation master (`tworotor cosim`) against a Gauss-Seidel master written here
on fmpy (FMI 2 and FMI 3), the SSP against the two-FMU run, CSV scenarios, and the CLI's errors.

The fmpy master below is the loop the native one documents (crates/tworotor-fmi/src/master.rs): at t_k the
controller gets theta_ref(t_k) and the plant's current y_a, y_g and steps; the plant then gets
the controller's new u_R, u_L and steps; one row of every output after each communication point
and one at t = 0."""

import math
import os
import shutil
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest

from conftest import TS, VERSIONS
from fmuhelpers import CTRL_OUT, PLANT_IN, PLANT_OUT

TOL = 1e-9
COLUMNS = ["time"] + [f"controller.{v}" for v in CTRL_OUT] + [f"plant.{v}" for v in PLANT_OUT]
PAPER_STEPS = [(0.0, 0.0), (10.0, -15.0), (20.0, 0.0), (30.0, 15.0), (40.0, 0.0)]


def paper_steps(t: float) -> float:
    """theta_ref of `paper-steps` (crates/tworotor-core/src/scenario.rs: a step counts from ts - 1e-12)."""
    v = 0.0
    for ts, val in PAPER_STEPS:
        if t >= ts - 1e-12:
            v = val
    return v


def step_ref(amplitude: float, t_step: float = 1.0):
    return lambda t: amplitude if t >= t_step - 1e-12 else 0.0


def n_steps(stop: float, h: float = TS) -> list:
    """The communication points of `tworotor cosim --stop stop --step h` (as fmpy's
    simulate_fmu): k*h while before stop (math.isclose counts as reaching it), then stop."""
    pts = [0.0]
    k = 0
    while not (pts[-1] >= stop or math.isclose(pts[-1], stop)):
        nxt = (k + 1) * h
        pts.append(stop if nxt > stop and not math.isclose(nxt, stop) else nxt)
        k += 1
    return pts


def fmpy_master(ctrl, plant, points: list, h: float, ref) -> np.ndarray:
    """Gauss-Seidel over fmuhelpers.Slave instances; rows of COLUMNS."""
    c_in = ctrl.vrs(("theta_ref", "y_a", "y_g"))
    c_out = ctrl.vrs(CTRL_OUT)
    p_in = plant.vrs(PLANT_IN)
    p_out = plant.vrs(PLANT_OUT)
    rows = np.empty((len(points), len(COLUMNS)))
    yc = list(ctrl.get_reals(c_out))
    yp = list(plant.get_reals(p_out))
    rows[0] = [0.0, *yc, *yp]
    for k in range(len(points) - 1):
        t = points[k]
        hk = points[k + 1] - t
        ctrl.set_reals(c_in, [ref(t), yp[2], yp[3]])
        ctrl.step(t, hk)
        yc = list(ctrl.get_reals(c_out))
        plant.set_reals(p_in, [yc[1], yc[2]])  # u_R, u_L
        plant.step(t, hk)
        yp = list(plant.get_reals(p_out))
        rows[k + 1] = [points[k + 1], *yc, *yp]
    return rows


def run_fmpy(unpack, version, n, h, ref, plant_params=None) -> np.ndarray:
    ctrl = unpack(version, "TwoRotorController").started("controller")
    plant = unpack(version, "TwoRotorPlant").started("plant", params=plant_params)
    try:
        return fmpy_master(ctrl, plant, n, h, ref)
    finally:
        ctrl.free()
        plant.free()


def read_csv(path: Path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return header, data


def cli(artifacts, *args, env=None, timeout=120) -> subprocess.CompletedProcess:
    return subprocess.run([str(artifacts["cli"]), *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, env=env)


@pytest.fixture(scope="module")
def cosim(artifacts, tmp_path_factory):
    """cosim(*args) -> (header, data) of `tworotor cosim *args --out X --quiet` (cached)."""
    out_dir = tmp_path_factory.mktemp("cosim")
    cache = {}

    def run(*args):
        args = tuple(map(str, args))
        if args not in cache:
            out = out_dir / f"run{len(cache)}.csv"
            p = cli(artifacts, "cosim", *args, "--out", out, "--quiet")
            assert p.returncode == 0, f"tworotor cosim {' '.join(args)} failed: {p.stderr}"
            assert p.stdout == "", f"--quiet printed: {p.stdout!r}"
            cache[args] = read_csv(out)
        return cache[args]

    return run


def two_fmus(artifacts, version):
    return ("--controller", artifacts[(version, "TwoRotorController")],
            "--plant", artifacts[(version, "TwoRotorPlant")])


def assert_columns_close(header, got, want, tol, what):
    assert header == COLUMNS, header
    assert got.shape == want.shape, f"{what}: {got.shape} rows x cols vs {want.shape}"
    for j, name in enumerate(COLUMNS):
        err = np.abs(got[:, j] - want[:, j])
        k = int(np.argmax(err))
        assert err[k] <= tol, (
            f"{what}: column {name}: max |diff| = {err[k]:.3e} > {tol:g} at row {k} "
            f"(t = {want[k, 0]}): {got[k, j]!r} vs {want[k, j]!r}")


# --- agreement ------------------------------------------------------------------------------

@pytest.mark.parametrize("version", VERSIONS)
def test_cosim_matches_an_fmpy_gauss_seidel_master(artifacts, unpack, cosim, version):
    header, native = cosim(*two_fmus(artifacts, version), "--scenario", "paper-steps",
                           "--stop", 20)
    n = n_steps(20.0)
    ref = run_fmpy(unpack, version, n, TS, paper_steps)
    assert_columns_close(header, native, ref, TOL, f"{version} native vs fmpy")
    # and the run is not trivial: it follows the -15 deg step of paper-steps
    theta = native[:, COLUMNS.index("plant.theta")]
    assert theta.min() < -14.0 and theta[-1] < -10.0
    assert np.all(np.isfinite(native))
    # the initial row is the state after initialization, at rest
    assert native[0, 0] == 0.0 and native[0, COLUMNS.index("plant.theta")] == 0.0


def test_fmi2_and_fmi3_runs_agree(artifacts, cosim):
    h2, d2 = cosim(*two_fmus(artifacts, "fmi2"), "--scenario", "paper-steps", "--stop", 20)
    h3, d3 = cosim(*two_fmus(artifacts, "fmi3"), "--scenario", "paper-steps", "--stop", 20)
    assert_columns_close(h3, d3, d2, TOL, "fmi3 vs fmi2")


def test_ssp_matches_the_fmi2_two_fmu_run(artifacts, cosim):
    h, ssp = cosim(artifacts["ssp"], "--scenario", "paper-steps", "--stop", 20)
    h2, two = cosim(*two_fmus(artifacts, "fmi2"), "--scenario", "paper-steps", "--stop", 20)
    assert_columns_close(h, ssp, two, 1e-12, "SSP vs two FMI 2 FMUs")


@pytest.mark.parametrize("column", ["theta_ref", "controller.theta_ref"])
def test_a_csv_scenario_reproduces_step15(artifacts, cosim, tmp_path, column):
    scen = tmp_path / "step15.csv"
    scen.write_text(f"t,{column}\n0,0\n1,15\n")
    h1, table = cosim(*two_fmus(artifacts, "fmi2"), "--scenario", scen, "--stop", 6)
    h2, step = cosim(*two_fmus(artifacts, "fmi2"), "--scenario", "step:15", "--stop", 6)
    assert_columns_close(h1, table, step, 0.0, f"CSV ({column}) vs step:15")
    theta = step[:, COLUMNS.index("plant.theta")]
    assert theta.max() > 12.0, "the step was applied"


def test_step15_matches_fmpy(artifacts, unpack, cosim):
    h, native = cosim(*two_fmus(artifacts, "fmi3"), "--scenario", "step:15", "--stop", 6)
    ref = run_fmpy(unpack, "fmi3", n_steps(6.0), TS, step_ref(15.0))
    assert_columns_close(h, native, ref, TOL, "step:15 native vs fmpy")


def test_set_a_plant_parameter(artifacts, unpack, cosim):
    h, native = cosim(*two_fmus(artifacts, "fmi2"), "--scenario", "paper-steps", "--stop", 5,
                      "--set", "plant.theta0=5")
    ref = run_fmpy(unpack, "fmi2", n_steps(5.0), TS, paper_steps, plant_params={"theta0": 5.0})
    assert native[0, COLUMNS.index("plant.theta")] == 5.0
    assert_columns_close(h, native, ref, TOL, "--set plant.theta0=5 vs fmpy")


def test_explicit_connections_replace_the_default(artifacts, cosim):
    """--connect lists every link: the four of the contract give the default run; leaving the
    gyro out changes it (the controller then sees y_g = 0)."""
    four = ["--connect", "controller.u_R=plant.u_R", "--connect", "controller.u_L=plant.u_L",
            "--connect", "plant.y_a=controller.y_a", "--connect", "plant.y_g=controller.y_g"]
    base = (*two_fmus(artifacts, "fmi2"), "--scenario", "step:15", "--stop", 3)
    h, default = cosim(*base)
    _, explicit = cosim(*base, *four)
    assert_columns_close(h, explicit, default, 0.0, "explicit four vs default")
    _, three = cosim(*base, *four[:6])
    assert not np.array_equal(three, default)


def test_an_input_that_nothing_drives_is_named_on_stderr_once(artifacts, tmp_path):
    """--connect without the gyro link leaves controller.y_g at its start value: one warning,
    naming it; the full list warns about nothing; --set counts as driving it."""
    four = ["--connect", "controller.u_R=plant.u_R", "--connect", "controller.u_L=plant.u_L",
            "--connect", "plant.y_a=controller.y_a", "--connect", "plant.y_g=controller.y_g"]
    base = (*two_fmus(artifacts, "fmi2"), "--scenario", "step:15", "--stop", 1,
            "--out", tmp_path / "x.csv", "--quiet")
    p = cli(artifacts, "cosim", *base, *four[:6])
    assert p.returncode == 0, p.stderr
    warn = [l for l in p.stderr.splitlines() if "connected to nothing" in l]
    assert warn == ["cosim: warning: input controller.y_g is connected to nothing: it stays at "
                    "its start value 0.0"], p.stderr
    p = cli(artifacts, "cosim", *base, *four)
    assert p.returncode == 0 and "connected to nothing" not in p.stderr, p.stderr
    p = cli(artifacts, "cosim", *base, *four[:6], "--set", "controller.y_g=0")
    assert p.returncode == 0 and "connected to nothing" not in p.stderr, p.stderr
    # A scenario CSV without theta_ref: that input is named.
    scen = tmp_path / "y.csv"
    scen.write_text("t,controller.y_g\n0,0\n")
    p = cli(artifacts, "cosim", *base[:4], "--scenario", scen, *base[6:], *four[:6])
    assert p.returncode == 0, p.stderr
    warn = [l for l in p.stderr.splitlines() if "connected to nothing" in l]
    assert warn == ["cosim: warning: input controller.theta_ref is connected to nothing: it "
                    "stays at its start value 0.0"], p.stderr


def test_rust_log_debug_turns_the_fmus_logging_on(artifacts, tmp_path):
    """Our FMUs log the event 'initialized' only with loggingOn: RUST_LOG=debug shows it for
    both instances, the default level does not."""
    base = ("cosim", *two_fmus(artifacts, "fmi2"), "--scenario", "step:1", "--stop", 0.1,
            "--out", tmp_path / "x.csv", "--quiet")
    env = {k: v for k, v in os.environ.items() if k != "RUST_LOG"}
    p = cli(artifacts, *base, env=dict(env, RUST_LOG="debug"))
    assert p.returncode == 0, p.stderr
    lines = [l for l in p.stderr.splitlines() if "initialized" in l]
    assert any("controller" in l for l in lines) and any("plant" in l for l in lines), p.stderr
    p = cli(artifacts, *base, env=env)
    assert p.returncode == 0 and "initialized" not in p.stderr, p.stderr


def test_connections_need_an_output_and_one_per_input(artifacts, tmp_path):
    base = (*two_fmus(artifacts, "fmi2"), "--stop", 1, "--out", tmp_path / "x.csv", "--quiet")
    p = cli(artifacts, "cosim", *base, "--connect", "plant.u_R=plant.u_L")
    assert p.returncode == 2
    _one_line_error(p, "plant.u_R is not an output", "input")
    p = cli(artifacts, "cosim", *base, "--connect", "plant.y_a=controller.y_a",
            "--connect", "plant.y_g=controller.y_a")
    assert p.returncode == 2
    _one_line_error(p, "controller.y_a is already connected to plant.y_a", "plant.y_g")
    p = cli(artifacts, "cosim", *base, "--connect", "foo")
    assert p.returncode == 2
    _one_line_error(p, "--connect foo", "FROM=TO")


def test_duplicate_instance_names_are_refused(artifacts, tmp_path):
    plant = artifacts[("fmi2", "TwoRotorPlant")]
    p = cli(artifacts, "cosim", "--fmu", plant, "--fmu", plant, "--stop", 1,
            "--out", tmp_path / "x.csv", "--quiet")
    assert p.returncode == 2
    _one_line_error(p, "two instances are named 'TwoRotorPlant'", "--fmu NAME=PATH")
    p = cli(artifacts, "cosim", "--fmu", f"a={plant}", "--fmu", f"b={plant}", "--stop", 0.1,
            "--out", tmp_path / "x.csv", "--quiet")
    assert p.returncode == 0, p.stderr
    assert read_csv(tmp_path / "x.csv")[0][:2] == ["time", "a.theta"]


def test_a_builtin_scenario_that_drives_nothing_is_an_error(artifacts, tmp_path):
    """The plant alone has no theta_ref: step:3 given is refused; no --scenario runs it, with
    its unconnected u_R and u_L named."""
    plant = artifacts[("fmi2", "TwoRotorPlant")]
    base = ("--fmu", plant, "--stop", 0.1, "--out", tmp_path / "x.csv", "--quiet")
    p = cli(artifacts, "cosim", *base, "--scenario", "step:3")
    assert p.returncode == 2
    _one_line_error(p, "step:3", "drives theta_ref", "TwoRotorPlant.u_R")
    p = cli(artifacts, "cosim", *base)
    assert p.returncode == 0, p.stderr
    assert "input TwoRotorPlant.u_R is connected to nothing" in p.stderr, p.stderr
    assert "input TwoRotorPlant.u_L is connected to nothing" in p.stderr, p.stderr


@pytest.mark.parametrize("column", ["theta_ref", "controller.theta_ref"])
def test_a_csv_column_drives_the_ssp_system_input(artifacts, cosim, tmp_path, column):
    """TwoRotorLoopIO.ssp has theta_ref as a system input: a column under its signal name or
    under the instance.variable it drives is the step (as step:15)."""
    scen = tmp_path / f"io-{column}.csv"
    scen.write_text(f"t,{column}\n0,0\n1,15\n")
    h1, table = cosim(artifacts["ssp_io"], "--scenario", scen, "--stop", 6)
    h2, step = cosim(*two_fmus(artifacts, "fmi2"), "--scenario", "step:15", "--stop", 6)
    assert_columns_close(h1, table, step, 1e-12, f"SSP IO with a {column} column vs step:15")
    assert table[:, COLUMNS.index("plant.theta")].max() > 12.0, "the step was applied"


def test_a_csv_column_that_drives_nothing_on_an_ssp_is_an_error(artifacts, tmp_path):
    scen = tmp_path / "p.csv"
    scen.write_text("t,plant.u_R\n0,50\n")
    p = cli(artifacts, "cosim", artifacts["ssp_io"], "--scenario", scen, "--stop", 1,
            "--out", tmp_path / "x.csv", "--quiet")
    assert p.returncode == 2
    _one_line_error(p, "plant.u_R", "matches no unconnected input")


# --- errors ---------------------------------------------------------------------------------

def _one_line_error(p, *must_contain):
    assert p.returncode != 0, f"exit 0; stderr {p.stderr!r}"
    err = p.stderr.strip()
    assert err and "\n" not in err, f"not one line: {p.stderr!r}"
    for s in must_contain:
        assert str(s) in err, f"{s!r} not in {err!r}"
    assert "panicked" not in err and "RUST_BACKTRACE" not in err
    return err


@pytest.mark.parametrize("which", ["controller", "plant"])
def test_a_corrupt_fmu_is_a_one_line_error_naming_the_file(artifacts, tmp_path, which):
    bad = tmp_path / f"Corrupt{which}.fmu"
    bad.write_bytes(np.random.default_rng(7).bytes(5000))
    args = {"controller": artifacts[("fmi2", "TwoRotorController")],
            "plant": artifacts[("fmi2", "TwoRotorPlant")]}
    args[which] = bad
    p = cli(artifacts, "cosim", "--controller", args["controller"], "--plant", args["plant"],
            "--stop", 1, "--out", tmp_path / "x.csv", "--quiet")
    _one_line_error(p, bad, "not a valid zip")
    assert not (tmp_path / "x.csv").exists() or (tmp_path / "x.csv").stat().st_size == 0


def test_connect_to_a_non_input_is_an_error(artifacts, tmp_path):
    base = (*two_fmus(artifacts, "fmi2"), "--stop", 1, "--out", tmp_path / "x.csv", "--quiet")
    p = cli(artifacts, "cosim", *base, "--connect", "controller.u_R=plant.theta")
    _one_line_error(p, "plant.theta", "not an input")
    p = cli(artifacts, "cosim", *base, "--connect", "plant.y_a=controller.no_such_input")
    _one_line_error(p, "no_such_input")
    p = cli(artifacts, "cosim", *base, "--connect", "plant.y_a=nobody.y_a")
    _one_line_error(p, "nobody")
    p = cli(artifacts, "cosim", *base, "--connect", "plant.y_a")
    _one_line_error(p, "FROM=TO")


def test_bad_set_and_scenario_are_errors(artifacts, tmp_path):
    base = (*two_fmus(artifacts, "fmi2"), "--stop", 1, "--out", tmp_path / "x.csv", "--quiet")
    _one_line_error(cli(artifacts, "cosim", *base, "--set", "plant.no_such=1"), "no_such")
    _one_line_error(cli(artifacts, "cosim", *base, "--set", "plant.theta0=abc"), "abc")
    scen = tmp_path / "bad.csv"
    scen.write_text("t,theta_ref\n0,zero\n")
    _one_line_error(cli(artifacts, "cosim", *base, "--scenario", scen), scen, "zero")
    _one_line_error(cli(artifacts, "cosim", *base, "--scenario", tmp_path / "none.csv"),
                    "none.csv")


def test_an_unwritable_out_is_an_error(artifacts, tmp_path):
    base = (*two_fmus(artifacts, "fmi2"), "--stop", 1, "--quiet")
    p = cli(artifacts, "cosim", *base, "--out", tmp_path / "no" / "such" / "dir.csv")
    _one_line_error(p, "dir.csv")


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
def test_a_failed_csv_write_is_an_error(artifacts):
    p = cli(artifacts, "cosim", *two_fmus(artifacts, "fmi2"), "--stop", 1, "--quiet",
            "--out", "/dev/full")
    _one_line_error(p, "/dev/full")


# --- temporary directories -------------------------------------------------------------------

def _leftovers(tmp: Path):
    return sorted(p.name for p in tmp.iterdir() if p.name.startswith("tworotor-fmu-"))


def _run_in_tmp(artifacts, tmp: Path, *args):
    tmp.mkdir(exist_ok=True)
    env = dict(os.environ, TMPDIR=str(tmp))
    return cli(artifacts, "cosim", *args, "--quiet", env=env)


def test_a_good_run_leaves_no_unpacked_fmus(artifacts, tmp_path):
    t = tmp_path / "tmp"
    p = _run_in_tmp(artifacts, t, *two_fmus(artifacts, "fmi2"), "--stop", 1,
                    "--out", tmp_path / "a.csv")
    assert p.returncode == 0, p.stderr
    p = _run_in_tmp(artifacts, t, artifacts["ssp"], "--stop", 1, "--out", tmp_path / "b.csv")
    assert p.returncode == 0, p.stderr
    assert _leftovers(t) == []


def test_a_failed_load_leaves_no_unpacked_fmus(artifacts, tmp_path):
    """A .fmu whose archive is intact but whose binary's data is damaged fails in extraction."""
    good = artifacts[("fmi2", "TwoRotorPlant")]
    bad = tmp_path / "Damaged.fmu"
    data = bytearray(good.read_bytes())
    with zipfile.ZipFile(good) as z:
        so = next(i for i in z.infolist() if i.filename.endswith(".so"))
    mid = so.header_offset + 30 + len(so.filename) + so.compress_size // 2
    for i in range(64):
        data[mid + i] ^= 0x5A
    bad.write_bytes(bytes(data))
    t = tmp_path / "tmp"
    p = _run_in_tmp(artifacts, t, "--controller", artifacts[("fmi2", "TwoRotorController")],
                    "--plant", bad, "--stop", 1, "--out", tmp_path / "a.csv")
    _one_line_error(p, bad)
    assert _leftovers(t) == [], "extraction failed half-way and left its directory behind"


def test_a_failed_ssp_leaves_no_unpacked_fmus(artifacts, tmp_path):
    """An SSP whose SSD names a component FMU that is not in the archive."""
    ssp = tmp_path / "Broken.ssp"
    with zipfile.ZipFile(artifacts["ssp"]) as src, zipfile.ZipFile(ssp, "w") as dst:
        ssd = src.read("SystemStructure.ssd").decode()
        dst.writestr("SystemStructure.ssd",
                     ssd.replace("resources/TwoRotorPlant.fmu", "resources/Missing.fmu"))
        dst.writestr("resources/TwoRotorController.fmu",
                     src.read("resources/TwoRotorController.fmu"))
    t = tmp_path / "tmp"
    p = _run_in_tmp(artifacts, t, ssp, "--stop", 1, "--out", tmp_path / "a.csv")
    _one_line_error(p, "Missing.fmu")
    assert _leftovers(t) == [], "load_ssp returned early and left the SSP's directory behind"
