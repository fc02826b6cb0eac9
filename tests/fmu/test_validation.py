"""Static checks of the four FMUs: fmpy's validator, FMU Manipulation Toolbox's checker, the
modelDescription flags of the contract, and, for the binary of every platform, the exported
symbols against the official headers shipped with fmpy and the absence of debug info."""

import re
import shutil
import subprocess
import sys
import zipfile
import xml.etree.ElementTree as ET
from pathlib import Path

import fmpy
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from conftest import MODELS, PLATFORMS, VERSIONS

HEADERS = Path(fmpy.__file__).parent / "c-code"
FMUTOOL = Path(sys.executable).parent / "fmutool"
CASES = [(v, m) for v in VERSIONS for m in MODELS]
IDS = [f"{v}-{m}" for v, m in CASES]


def header_functions(header: Path, sections: tuple[str, ...] | None = None) -> set[str]:
    """Function names declared `FMIx_Export <type> <name>;` in `header`. With `sections`, only
    those under a banner comment whose title is in `sections` (the banners are
    /****...\\n<title>\\n****.../); the declarations follow the #define block, so the last banner
    with a given title wins."""
    text = header.read_text()
    decl = re.compile(r"^\s*FMI[23]_Export\s+\w+\s+(fmi[23]\w+)\s*;", re.M)
    if sections is None:
        return set(decl.findall(text))
    banner = re.compile(r"/\*{5,}\s*\n(.*?)\n\*{5,}/", re.S)
    names: set[str] = set()
    marks = [(m.end(), m.group(1).strip()) for m in banner.finditer(text)] + [(len(text), "")]
    for (start, title), (end, _) in zip(marks, marks[1:]):
        if title in sections:
            names |= set(decl.findall(text, start, end))
    return names


FMI2_CS = header_functions(
    HEADERS / "fmi2Functions.h", ("Common Functions", "Functions for FMI2 for Co-Simulation")
)
FMI3_ALL = header_functions(HEADERS / "fmi3Functions.h")


def test_header_lists_are_what_the_standard_says():
    # The parse itself must be right for the symbol test to mean anything.
    assert len(FMI2_CS) == 34, sorted(FMI2_CS)
    assert {"fmi2DoStep", "fmi2Instantiate", "fmi2GetStringStatus"} <= FMI2_CS
    assert "fmi2GetDerivatives" not in FMI2_CS  # Model Exchange only
    assert len(FMI3_ALL) == 75, sorted(FMI3_ALL)
    assert {"fmi3InstantiateCoSimulation", "fmi3DoStep", "fmi3GetClock"} <= FMI3_ALL


@pytest.mark.parametrize("version,model", CASES, ids=IDS)
def test_fmpy_validate(artifacts, version, model):
    problems = validate_fmu(str(artifacts[(version, model)]))
    assert problems == []


@pytest.mark.parametrize("version,model", CASES, ids=IDS)
def test_fmutool_check(artifacts, version, model):
    p = subprocess.run(
        [str(FMUTOOL), "-input", str(artifacts[(version, model)]), "-check"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    out = p.stdout + p.stderr
    assert p.returncode == 0, out
    # On a good FMU (checked on one made by pythonfmu) the checker logs, at INFO level:
    #   This FMU seems to be compliant with FMI-2.0.
    #   No semantic error against the FMI-2 standard.
    # and nothing at WARNING, ERROR or CRITICAL level.
    major = version[-1]
    assert re.search(rf"This FMU seems to be compliant with FMI-{major}\.0", out), out
    assert re.search(rf"No semantic error against the FMI-{major}(\.0)? standard", out), out
    bad = [line for line in out.splitlines() if re.match(r"\s*(WARNING|ERROR|CRITICAL)\b", line)]
    assert bad == [], out


@pytest.mark.parametrize("version,model", CASES, ids=IDS)
def test_model_description_contract(artifacts, version, model):
    md = read_model_description(str(artifacts[(version, model)]))
    assert md.modelExchange is None, "co-simulation only"
    cs = md.coSimulation
    assert cs is not None
    assert cs.modelIdentifier == model
    assert cs.canHandleVariableCommunicationStepSize
    assert cs.canGetAndSetFMUstate
    assert cs.canSerializeFMUstate
    names = {v.name: v for v in md.modelVariables}
    if model == "TwoRotorController":
        ins, outs = ("theta_ref", "y_a", "y_g"), ("u", "u_R", "u_L", "theta_hat", "bias_hat")
        out_var = "discrete"
        params = ("filter", "a_c", "kf_q", "r_a", "r_g", "q_bias", "kp", "ki", "kd",
                  "structure", "u_nom", "u_min", "u_max", "Ts")
    else:
        ins, outs = ("u_R", "u_L"), ("theta", "theta_dot", "y_a", "y_g")
        out_var = "continuous"
        params = ("a", "b", "l", "J", "u_nom", "noise", "r_a", "r_g", "gyro_bias", "seed",
                  "saturation", "pwm_min", "pwm_max", "dead_band", "viscous", "coulomb",
                  "pendulum", "lever_arm", "theta0")
    for n in ins:
        assert names[n].causality == "input", n
        assert names[n].variability == "continuous", n
    for n in outs:
        assert names[n].causality == "output", n
        assert names[n].variability == out_var, (n, names[n].variability)
    for n in params:
        assert names[n].causality == "parameter", n
    if model == "TwoRotorController":
        assert names["Ts"].variability == "fixed"
        assert float(names["Ts"].start) == 0.0243


# Per platform: how to list a binary's exported functions and its sections.
OBJDUMP = {"so": "objdump", "dll": "x86_64-w64-mingw32-objdump"}
BINARIES = [(v, m, plat, ext) for v in VERSIONS for m in MODELS for plat, ext in PLATFORMS[v]]
BIN_IDS = [f"{v}-{m}-{plat}" for v, m, plat, _ in BINARIES]


def _binary(fmu: Path, member: str, tmp_path: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        assert member in z.namelist(), z.namelist()
        z.extract(member, tmp_path)
    return tmp_path / member


def _run(*cmd: str) -> str:
    assert shutil.which(cmd[0]), f"{cmd[0]} is missing (scripts/test.sh installs it)"
    p = subprocess.run(list(cmd), capture_output=True, text=True, timeout=60)
    assert p.returncode == 0, p.stderr
    return p.stdout


def _elf_symbols(so: Path) -> tuple[set[str], set[tuple[str, str]]]:
    """(global functions, every fmi* symbol that is not one) of an ELF shared object."""
    syms = [line.split() for line in _run("nm", "-D", "--defined-only", str(so)).splitlines()]
    syms = [(s[-2], s[-1]) for s in syms if len(s) >= 2]
    functions = {name for kind, name in syms if kind == "T"}
    # no fmi* symbol of any other kind either (data, weak, indirect)
    other_fmi = {(k, n) for k, n in syms if n.startswith("fmi") and k != "T"}
    return functions, other_fmi


def pe_exports(dll: Path) -> set[str]:
    """The names in a PE DLL's export table, as objdump -p prints them
    ("[Ordinal/Name Pointer] Table" then one "[  i] name" line each)."""
    out = _run(OBJDUMP["dll"], "-p", str(dll))
    table = out.split("[Ordinal/Name Pointer] Table", 1)
    assert len(table) == 2, "no export table"
    names = set()
    for line in table[1].splitlines()[1:]:
        m = re.match(r"\s*\[\s*\d+\]\s+(\S+)", line)
        if not m:
            break
        names.add(m.group(1))
    return names


@pytest.mark.parametrize("version,model,platform,ext", BINARIES, ids=BIN_IDS)
def test_exported_symbols_are_exactly_the_standard_ones(
    artifacts, tmp_path, version, model, platform, ext
):
    lib = _binary(artifacts[(version, model)], f"binaries/{platform}/{model}.{ext}", tmp_path)
    if ext == "so":
        functions, other_fmi = _elf_symbols(lib)
        assert other_fmi == set(), sorted(other_fmi)
    else:
        # A DLL's export table holds functions and data alike: it must be exactly the set.
        functions = pe_exports(lib)
    want = FMI2_CS if version == "fmi2" else FMI3_ALL
    assert functions - want == set(), f"extra global functions: {sorted(functions - want)}"
    assert want - functions == set(), f"missing functions: {sorted(want - functions)}"


@pytest.mark.parametrize("version,model,platform,ext", BINARIES, ids=BIN_IDS)
def test_binaries_carry_no_debug_info(artifacts, tmp_path, version, model, platform, ext):
    lib = _binary(artifacts[(version, model)], f"binaries/{platform}/{model}.{ext}", tmp_path)
    tool = "aarch64-linux-gnu-objdump" if platform.startswith("aarch64") else OBJDUMP[ext]
    sections = [line.split()[1] for line in _run(tool, "-h", str(lib)).splitlines()
                if re.match(r"\s*\d+\s", line)]
    assert ".text" in sections, sections  # the parse found the section table
    debug = [s for s in sections if s.startswith((".debug", ".zdebug"))]
    assert debug == [], debug


@pytest.mark.parametrize("version,model", CASES, ids=IDS)
def test_outputs_declare_and_have_no_direct_feedthrough(artifacts, unpack, version, model):
    """Every output and initial unknown declares dependencies="" (generated from the variable
    table), and that is the truth: setting each input, with no step, moves no output."""
    with zipfile.ZipFile(artifacts[(version, model)]) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    ms = root.find("ModelStructure")
    tags = ["Outputs/Unknown", "InitialUnknowns/Unknown"] if version == "fmi2" \
        else ["Output", "InitialUnknown"]
    n_out = sum(1 for v in unpack(version, model).md.modelVariables if v.causality == "output")
    for tag in tags:
        unknowns = ms.findall(tag)
        assert len(unknowns) == n_out, tag
        assert all(u.get("dependencies") == "" for u in unknowns), \
            [ET.tostring(u) for u in unknowns]
    u = unpack(version, model)
    s = u.started()
    try:
        outs = [v.name for v in u.md.modelVariables if v.causality == "output"]
        ins = [v for v in u.md.modelVariables if v.causality == "input"]
        assert ins and outs
        s.step(0.0, 0.0243)
        before = s.get(*outs)
        for v in ins:
            lo = float(v.min) if v.min is not None else -1.0
            hi = float(v.max) if v.max is not None else 1.0
            s.set(**{v.name: lo + 0.37 * (hi - lo)})
            assert s.get(*outs) == before, f"setting {v.name} moved an output without a step"
        if model == "TwoRotorController":  # (the plant's lagged thrust needs longer)
            s.step(0.0243, 0.0243)
            assert s.get(*outs) != before, "the inputs changed nothing even after a step"
    finally:
        s.free()
