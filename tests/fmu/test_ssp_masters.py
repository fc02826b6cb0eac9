"""The shipped SSP (target/fmu/TwoRotorLoop.ssp, as `cargo fmu` writes it) run by three outside
masters, fmpy's `simulate_ssp`, libcosim (libcosimpy) and Ecos (ecospy), each in its own process
(ssp_masters.py), and by `tworotor cosim`; every run against `tworotor simulate --no-noise`.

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


@pytest.fixture(scope="module")
def runs(artifacts):
    """master -> its run (dict of arrays), each from a fresh process, loading the SSP as shipped."""
    out = {}
    for m in MASTERS:
        p = subprocess.run([sys.executable, str(HERE / "ssp_masters.py"), m, str(artifacts["ssp"]),
                            str(STEP)], capture_output=True, text=True, timeout=120)
        assert p.returncode == 0, f"{m} failed on the shipped SSP (exit {p.returncode}): {p.stderr[-3000:]}"
        d = json.loads(p.stdout.strip().splitlines()[-1])
        out[m] = {k: np.asarray(v) if isinstance(v, list) else v for k, v in d.items()}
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
    # the other two outputs of the loop, at the same tolerance scaled to their own size: the
    # estimate follows theta (one sample behind in a Jacobi loop), u is the command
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


def test_system_level_outputs_are_what_libcosim_and_ecos_refuse(artifacts, tmp_path):
    """Why the SSD has no system-level connectors: the standard form of theta, theta_hat and u as
    system outputs (system Connectors of kind output, each fed by a Connection without
    endElement) runs in fmpy, which then reports them as system columns, but libcosim and Ecos
    refuse it (their parsers look up both ends of every connection among the components).
    Should a later libcosimpy or ecospy accept it, this fails: then ship the system outputs."""
    root, ns = _ssd(artifacts["ssp"])
    q = "{%s}" % ns["ssd"]
    ssc = "{http://ssp-standard.org/SSP1/SystemStructureCommon}"
    system = root.find("ssd:System", ns)
    outs = (("plant", "theta"), ("controller", "theta_hat"), ("controller", "u"))
    connectors = ET.Element(q + "Connectors")
    for _, name in outs:
        ET.SubElement(ET.SubElement(connectors, q + "Connector", name=name, kind="output"), ssc + "Real")
    system.insert(0, connectors)
    for comp, name in outs:
        ET.SubElement(system.find("ssd:Connections", ns), q + "Connection", startElement=comp,
                      startConnector=name, endConnector=name)
    # libcosim and Ecos match the prefixes literally: write ssd:, ssc:, osp: as the SSD has them
    for prefix, uri in (("ssd", ns["ssd"]), ("ssc", ssc[1:-1]),
                        ("osp", "http://opensimulationplatform.com/SSP/OSPAnnotations")):
        ET.register_namespace(prefix, uri)
    variant = tmp_path / "WithSystemOutputs.ssp"
    with zipfile.ZipFile(artifacts["ssp"]) as src, zipfile.ZipFile(variant, "w") as dst:
        for n in src.namelist():
            dst.writestr(n, ET.tostring(root) if n == "SystemStructure.ssd" else src.read(n))
    res = simulate_ssp(str(variant), stop_time=1.0, step_size=TS,
                       parameter_set=_theta_ref_set(STEP))
    assert {"theta", "theta_hat", "u"} <= set(res.dtype.names)
    assert np.array_equal(res["theta"], res["plant.theta"]) and res["theta"].max() > 0.5
    for master, says in (("libcosim", "No such node (<xmlattr>.endElement)"), ("ecos", "No element named")):
        p = subprocess.run([sys.executable, str(HERE / "ssp_masters.py"), master, str(variant),
                            str(STEP)], capture_output=True, text=True, timeout=120)
        assert p.returncode != 0 and says in p.stderr, (master, p.returncode, p.stderr[-2000:])


def _theta_ref_set(value):
    from types import SimpleNamespace

    return SimpleNamespace(parameters=[SimpleNamespace(name="controller.theta_ref", value=value)])


def test_simulate_ssp_default_step_warns_once_naming_ts(artifacts, capfd):
    """Item 11: fmpy's simulate_ssp steps stop/100 by default (0.1 s for the SSP's 10 s), four
    controller samples per step: the controller says so once, as a Warning naming Ts, through
    fmpy's default logger (stdout); at a step of Ts it says nothing."""
    res = simulate_ssp(str(artifacts["ssp"]), stop_time=10.0)
    assert res.size == 101 and res["time"][1] == pytest.approx(0.1)
    text = capfd.readouterr().out
    warned = [line for line in text.splitlines() if "longer than the controller's sample period" in line]
    assert len(warned) == 1, text[-2000:]
    assert "[WARNING]" in warned[0] and f"Ts = {TS} s" in warned[0] and "= 0.1 s" in warned[0]
    simulate_ssp(str(artifacts["ssp"]), stop_time=1.0, step_size=TS)
    assert "sample period" not in capfd.readouterr().out
