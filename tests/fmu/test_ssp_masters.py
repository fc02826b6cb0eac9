"""The shipped SSP (target/fmu/TwoRotorLoop.ssp, as `cargo fmu` writes it) run by three outside
masters, fmpy's `simulate_ssp`, libcosim (libcosimpy) and Ecos (ecospy), each in its own process
(ssp_masters.py), and by `tworotor cosim`; every run against `tworotor simulate --no-noise`.
Then TwoRotorLoopIO.ssp, the same loop with a system input and system outputs, which libcosim
and Ecos refuse: in fmpy, as an fmutool container, and in `tworotor cosim`.

The experiment is the SSD's default one (stop 10 s, fixed step Ts from its OSP annotation) with
the controller's theta_ref = 10 deg from t = 0: the step of `--scenario step:10`, whose core run
starts it at t_k0 = 1.0206 s (the first sample at or after 1 s) from rest, so master row j
(after j + 1 steps) is core row k0 + j + 1.
"""

import json
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.ssp.simulation import simulate_ssp

from conftest import TS

HERE = Path(__file__).resolve().parent
MASTERS = ("fmpy", "libcosim", "ecos")
STEP = 10.0  # deg
QUANTUM = 360.0 / 4096.0  # the core's theta column is its encoder


@pytest.fixture(scope="module")
def core(core_run):
    c = core_run("--scenario", f"step:{STEP:g}", "--no-noise")
    k0 = int(np.argmax(c["theta_ref"] > 0))
    assert c["theta_ref"][k0] == STEP and np.all(c["theta"][: k0 + 1] == 0.0)  # at rest until then
    return c, k0


def run_master(master, ssp):
    """The run of ssp_masters.py in a fresh process: (dict of arrays, its stdout)."""
    p = subprocess.run([sys.executable, str(HERE / "ssp_masters.py"), master, str(ssp), str(STEP)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, f"{master} failed on {ssp} (exit {p.returncode}): {p.stderr[-3000:]}"
    d = json.loads(p.stdout.strip().splitlines()[-1])
    return {k: np.asarray(v) if isinstance(v, list) else v for k, v in d.items()}, p.stdout


@pytest.fixture(scope="module")
def runs(artifacts):
    """master -> its run (dict of arrays, and "stdout"), loading the SSP as shipped."""
    out = {}
    for m in MASTERS:
        out[m], stdout = run_master(m, artifacts["ssp"])
        out[m]["stdout"] = stdout
    return out


def overshoot_pct(theta):
    return (theta.max() - STEP) / STEP * 100.0


@pytest.mark.parametrize("master", MASTERS)
def test_each_master_runs_the_shipped_ssp_like_the_core(runs, core, master):
    """Tolerances. The three masters are Jacobi masters (every component steps on the others'
    outputs of the previous communication point) where the core is sequential, so the plant
    gets each command one sample (Ts) later: that moves theta by at most about max|theta_dot| * Ts
    (0.19 deg here; measured: 0.12 deg). The core's theta is the encoder reading, off the true
    angle by up to half a quantum (0.044 deg). So |theta - core| <= max|theta_dot| Ts + Q/2, and
    the overshoot within the same amount over the step (1.9 points; measured 0.08: 40.71 %
    against the core's encoder 40.63 %)."""
    c, k0 = core
    r = runs[master]
    n = round(10.0 / TS)  # the default experiment: stop 10 s, step Ts, as the SSD says
    assert r["step"] == TS
    assert len(r["t"]) == n and np.allclose(r["t"], TS * np.arange(1, n + 1), rtol=0, atol=1e-9)
    rows = min(n, c.size - k0 - 1)
    theta = r["theta"][:rows]
    want = c["theta"][k0 + 1 : k0 + 1 + rows]
    tol = np.abs(c["y_g"]).max() * TS + QUANTUM / 2  # y_g is theta_dot without noise
    err = np.abs(theta - want)
    k = int(np.argmax(err))
    assert err[k] <= tol, f"{master}: |theta - core| = {err[k]:.3f} deg > {tol:.3f} at t = {r['t'][k]:.4f}"
    core_os = overshoot_pct(c["theta"][k0:])
    assert abs(overshoot_pct(theta) - core_os) <= tol / STEP * 100.0, (overshoot_pct(theta), core_os)
    # the paper's ~41 % and a settled loop: not a run that did nothing or diverged
    assert 38.0 < overshoot_pct(theta) < 43.0
    assert abs(r["theta"][-40:].mean() - STEP) < 1.5
    # the loop's other outputs: the estimate reads the plant one more sample late in a Jacobi
    # loop, so twice the tolerance (measured: 0.22 deg); the first command is the core's
    assert np.abs(r["theta_hat"][:rows] - c["theta_hat"][k0 + 1 : k0 + 1 + rows]).max() <= 2 * tol
    assert r["u"][0] == pytest.approx(c["u"][k0], abs=1e-9)  # the first command: same sample, same maths


def test_the_three_masters_agree(runs):
    """Same Jacobi scheme, same FMU binary: equal to rounding. libcosim keeps time in integer
    nanoseconds (Ts = 24 300 000 ns exactly) where fmpy and Ecos add floats, hence 1e-9."""
    for m in MASTERS[1:]:
        for col in ("theta", "theta_hat", "u"):
            err = np.abs(runs[m][col] - runs["fmpy"][col]).max()
            assert err <= 1e-9, f"{m} vs fmpy: {col} differs by {err:.3e}"


def test_tworotor_cosim_runs_the_same_ssp(artifacts, tworotor, core, tmp_path):
    """Our own master is sequential (Gauss-Seidel) like the core: the same numbers to rounding.
    Its row k holds the outputs after the step that ends at t_k, so its command there is the
    core's of t_(k-1); y_a (unquantized, noise off) is compared, not the core's encoder theta."""
    c, _ = core
    out = tmp_path / "ssp.csv"
    tworotor("cosim", str(artifacts["ssp"]), "--scenario", f"step:{STEP:g}", "--stop", "10",
             "--out", str(out), "--quiet")
    header = out.read_text().splitlines()[0].split(",")
    d = np.loadtxt(out, delimiter=",", skiprows=1)
    col = {name: d[:, j] for j, name in enumerate(header)}
    rows = c.size
    assert d.shape[0] == rows + 1 and col["time"][-1] == 10.0  # t_0 .. t_411, then 10.0 exactly
    assert np.abs(col["time"][:rows] - c["t"]).max() < 1e-9
    assert np.abs(col["plant.y_a"][:rows] - c["y_a"]).max() <= 1e-9
    assert np.abs(col["controller.u"][1:rows] - c["u"][: rows - 1]).max() <= 1e-9
    assert np.abs(col["plant.theta"][:rows] - c["theta"]).max() <= QUANTUM / 2 + 1e-9


def _ssd(ssp):
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}
    with zipfile.ZipFile(ssp) as z:
        return ET.fromstring(z.read("SystemStructure.ssd")), ns


def test_the_ssd_is_the_form_every_master_loads(artifacts, tmp_path):
    """What libcosim's and Ecos's parsers need (see ssd() in fmu/src/bin/fmu-pack.rs), and that
    the connectors are the FMUs' own variables: every output, and the connected inputs."""
    root, ns = _ssd(artifacts["ssp"])
    system = root.find("ssd:System", ns)
    conns = system.findall("ssd:Connections/ssd:Connection", ns)
    assert conns and all(c.get("startElement") and c.get("endElement") for c in conns)
    assert system.find("ssd:Connectors", ns) is None  # no system-level connector
    ends = {(c.get("endElement"), c.get("endConnector")) for c in conns}
    with zipfile.ZipFile(artifacts["ssp"]) as z:
        for comp in system.findall("ssd:Elements/ssd:Component", ns):
            z.extract(comp.get("source"), tmp_path)
            md = read_model_description(str(tmp_path / comp.get("source")))
            want = {v.name: v.causality for v in md.modelVariables
                    if v.causality == "output"
                    or (v.causality == "input" and (comp.get("name"), v.name) in ends)}
            got = {k.get("name"): k.get("kind") for k in comp.findall("ssd:Connectors/ssd:Connector", ns)}
            assert got == want, (comp.get("name"), got, want)
    assert root.find("ssd:DefaultExperiment", ns).get("stopTime") == "10.0"


# --- TwoRotorLoopIO.ssp: the system-level form ------------------------------------------------

def test_system_level_form_is_what_libcosim_and_ecos_refuse(artifacts):
    """Why TwoRotorLoop.ssp has no system-level connectors: the standard form of theta_ref as a
    system input and theta, theta_hat, u as system outputs (Connections without startElement or
    endElement) is refused by both (their parsers look up both ends of every connection among
    the components). Should a later libcosimpy or ecospy accept it, this fails: then one SSP in
    the system-level form can serve every master."""
    for master, says in (("libcosim", "No such node (<xmlattr>.startElement)"),
                         ("ecos", "No element named")):
        p = subprocess.run([sys.executable, str(HERE / "ssp_masters.py"), master,
                            str(artifacts["ssp_io"]), str(STEP)],
                           capture_output=True, text=True, timeout=120)
        assert p.returncode != 0 and says in p.stderr, (master, p.returncode, p.stderr[-2000:])


def test_fmpy_runs_the_system_level_form_one_sample_later(artifacts, runs):
    """simulate_ssp drives the system input theta_ref (10 from t = 0) and reports the system
    outputs. A system input reaches the controller through a connection, one Jacobi round later
    than theta_ref set at instantiation, and the loop is at rest until then: the run is the
    TwoRotorLoop.ssp run one step later, to rounding."""
    res = simulate_ssp(str(artifacts["ssp_io"]), start_time=0.0, stop_time=10.0, step_size=TS,
                       input={"theta_ref": lambda t: STEP})
    for col, comp in (("theta", "plant.theta"), ("theta_hat", "controller.theta_hat"),
                      ("u", "controller.u")):
        assert np.array_equal(res[col], res[comp]), col  # the system output is its component's
        assert res[col][0] == 0.0
        err = np.abs(res[col][1:] - runs["fmpy"][col][:-1]).max()
        assert err <= 1e-9, f"{col}: {err:.3e}"


def test_an_fmutool_container_of_the_system_level_form(artifacts, runs, tmp_path):
    """fmutool's `fmucontainer` builds one FMU of the SSP whose interface is the system's:
    input theta_ref, outputs theta, theta_hat, u. Run by fmpy with theta_ref = 10 from t = 0,
    it is the same Jacobi loop (fmutool's default, parallel mode): at t_(j+1) the theta of the
    masters' row j, to rounding (fmpy ends this run with a shorter step at exactly 10 s, where
    the masters take a whole one to 10.0116 s: that last row is left out)."""
    import shutil

    from fmpy import simulate_fmu

    shutil.copy(artifacts["ssp_io"], tmp_path)
    p = subprocess.run([str(Path(sys.executable).with_name("fmucontainer")), "-container",
                        f"TwoRotorLoopIO.ssp:{TS}", "-fmu-directory", str(tmp_path)],
                       capture_output=True, text=True, timeout=300)
    fmu = tmp_path / "TwoRotorLoopIO.fmu"
    assert p.returncode == 0 and fmu.is_file(), p.stdout[-2000:] + p.stderr[-2000:]
    md = read_model_description(str(fmu))
    ports = {v.name: v.causality for v in md.modelVariables if v.causality in ("input", "output")}
    assert ports == {"theta_ref": "input", "theta": "output", "theta_hat": "output", "u": "output"}
    inp = np.array([(0.0, STEP), (10.0, STEP)], dtype=[("time", float), ("theta_ref", float)])
    res = simulate_fmu(str(fmu), start_time=0.0, stop_time=10.0, step_size=TS, output_interval=TS,
                       input=inp)
    n = len(runs["fmpy"]["theta"]) - 1  # the masters' rows up to t = 9.9873
    assert res.size == n + 2 and res["time"][-1] == 10.0 and res["theta"][0] == 0.0
    for col in ("theta", "theta_hat", "u"):
        err = np.abs(res[col][1 : n + 1] - runs["fmpy"][col][:n]).max()
        assert err <= 1e-9, f"container {col}: {err:.3e}"


def test_tworotor_cosim_drives_the_system_input(artifacts, tworotor, tmp_path):
    """`tworotor cosim` feeds a scenario's reference to the system input theta_ref: the run is
    the same, byte for byte, as the component form's, where it drives the unconnected input."""
    out = {}
    for key in ("ssp", "ssp_io"):
        out[key] = tmp_path / f"{key}.csv"
        tworotor("cosim", str(artifacts[key]), "--scenario", f"step:{STEP:g}", "--stop", "10",
                 "--out", str(out[key]), "--quiet")
    assert out["ssp"].read_bytes() == out["ssp_io"].read_bytes()


def test_simulate_ssp_default_step_warns_once_naming_ts(artifacts, runs):
    """Item 11: fmpy's simulate_ssp steps stop/100 by default (0.1 s for the SSP's 10 s), four
    controller samples per step: the controller says so once, as a Warning naming Ts, through
    fmpy's default logger (stdout; a fresh process, since fmpy routes every FMU 2 message of a
    process through the last logger registered, which other tests here replace); at a step of
    Ts it says nothing."""
    run, text = run_master("fmpy-default-step", artifacts["ssp"])
    # while time < stop, time += 0.1: the float sum stays below 10 once more, so 101 rows
    assert len(run["t"]) == 101 and run["t"][1] == pytest.approx(0.1)
    warned = [line for line in text.splitlines() if "longer than the controller's sample period" in line]
    assert len(warned) == 1, text[-2000:]
    assert warned[0].startswith("[WARNING]"), warned
    assert f"Ts = {TS} s" in warned[0] and "communicationStepSize = 0.1 s" in warned[0], warned
    assert "sample period" not in runs["fmpy"]["stdout"]
