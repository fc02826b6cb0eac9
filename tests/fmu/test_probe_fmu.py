"""`tworotor cosim` as a general FMI 2.0 / 3.0 master, on the Probe FMU built here from C
(probe/probe.c, see probebuild.py) and run side by side with fmpy's `simulate_fmu`: resources
read through the location each standard defines, an FMU that ends the run, every variable type
in and out, a stop time that is not a multiple of the step, inputs applied in initialization,
and the failure cases, which keep their rows."""

import csv
import os
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from probebuild import build_probe

FMUTOOL = Path(sys.executable).parent / "fmutool"
VERSIONS = (2, 3)
GAIN = 2.5
# Numeric inputs driven by the scenario (changes on communication points, each row doubled
# there so that fmpy's linear interpolation of continuous inputs holds the value too).
NUMERIC_IN = {2: ["u", "i_in", "b_in", "e_in"],
              3: ["u", "i_in", "b_in", "e_in", "f32_in", "i8_in", "u8_in", "i16_in", "u16_in",
                  "u32_in", "i64_in", "u64_in"]}
SEGMENTS = [  # (t from, {input: value})
    (0.0, dict(u=1.0, i_in=3, b_in=0, e_in=1, f32_in=0.5, i8_in=127, u8_in=255, i16_in=-7,
               u16_in=65535, u32_in=4294967295, i64_in=-(2**62), u64_in=2**64 - 2)),
    (0.3, dict(u=-2.25, i_in=-40, b_in=1, e_in=3, f32_in=-1.75, i8_in=-128, u8_in=0,
               i16_in=32767, u16_in=0, u32_in=0, i64_in=2**63 - 1, u64_in=2**63)),
    (0.6, dict(u=0.1, i_in=0, b_in=0, e_in=2, f32_in=0.1, i8_in=5, u8_in=6, i16_in=-32768,
               u16_in=9, u32_in=10, i64_in=11, u64_in=12)),
]
TEXT_IN = [(0.0, "hello", "0a0b0c"), (0.3, 'a "quoted" cell', ""), (0.6, "wörld", "ff")]


@pytest.fixture(scope="module")
def probes(tmp_path_factory):
    """{version: Probe.fmu}, built once per module."""
    d = tmp_path_factory.mktemp("probe")
    return {v: build_probe(v, d / f"fmi{v}") for v in VERSIONS}


def cosim(artifacts, fmu, out, *args, env=None):
    return subprocess.run([str(artifacts["cli"]), "cosim", "--fmu", f"probe={fmu}",
                           "--out", str(out), "--quiet", *map(str, args)],
                          capture_output=True, text=True, timeout=120, env=env)


def read_rows(path):
    with open(path, newline="") as f:
        r = list(csv.reader(f))
    return r[0], r[1:]


def column(header, rows, name):
    j = header.index(name)
    return [row[j] for row in rows]


def outputs(fmu):
    return [v.name for v in read_model_description(str(fmu)).modelVariables
            if v.causality == "output"]


def write_scenario(path, version, with_text):
    names = NUMERIC_IN[version]
    head = ["t"] + names + (["s_in"] + (["bin_in"] if version == 3 else []) if with_text else [])
    lines = [",".join(head)]
    bounds = [s[0] for s in SEGMENTS] + [1.0]
    for k, (t0, vals) in enumerate(SEGMENTS):
        text = TEXT_IN[k]
        extra = []
        if with_text:
            extra = [text[1]]
            if version == 3:
                extra.append(text[2])
        for t in (t0, bounds[k + 1]):
            lines.append(",".join([repr(t)] + [str(vals[n]) for n in names] + extra))
    path.write_text("\n".join(lines) + "\n")
    return path


def fmpy_input(version):
    """The scenario as fmpy's structured input array (same rows as write_scenario)."""
    md_types = {2: dict(u="f8", i_in="i4", b_in="?", e_in="i4"),
                3: dict(u="f8", i_in="i4", b_in="?", e_in="i8", f32_in="f4", i8_in="i1",
                        u8_in="u1", i16_in="i2", u16_in="u2", u32_in="u4", i64_in="i8",
                        u64_in="u8")}[version]
    names = NUMERIC_IN[version]
    dt = [("time", "f8")] + [(n, md_types[n]) for n in names]
    bounds = [s[0] for s in SEGMENTS] + [1.0]
    rows = []
    for k, (t0, vals) in enumerate(SEGMENTS):
        for t in (t0, bounds[k + 1]):
            rows.append(tuple([t] + [vals[n] for n in names]))
    return np.array(rows, dtype=dt)


def assert_same_as_fmpy(header, rows, ref, names, what):
    assert len(rows) == len(ref), f"{what}: {len(rows)} rows, fmpy {len(ref)}"
    np.testing.assert_array_equal(np.array([float(r[0]) for r in rows]), ref["time"],
                                  err_msg=f"{what}: time")
    for n in names:
        col = column(header, rows, f"probe.{n}")
        want = ref[n]
        if want.dtype == np.bool_:
            got = np.array([c == "1" for c in col])
        elif n == "f32_out":
            # A Float32 in its own shortest form, as numpy prints a float32 (0.2, not the
            # widened 0.20000000298023224).
            got = list(col)
            want = [str(np.float32(x)) for x in want]
        elif want.dtype.kind in "iu":
            got = np.array([int(c) for c in col], dtype=object)
            want = np.array([int(x) for x in want], dtype=object)
        else:
            got = np.array([float(c) for c in col])
            want = want.astype(np.float64)
        assert list(got) == list(want), f"{what}: column {n}: {list(got)} vs fmpy {list(want)}"


# --- the FMU itself --------------------------------------------------------------------------

@pytest.mark.parametrize("version", VERSIONS)
def test_the_probe_is_valid_for_fmpy_and_fmutool(probes, version):
    assert validate_fmu(str(probes[version])) == []
    p = subprocess.run([str(FMUTOOL), "-input", str(probes[version]), "-check"],
                       capture_output=True, text=True, timeout=120)
    out = p.stdout + p.stderr
    assert p.returncode == 0, out
    assert f"This FMU seems to be compliant with FMI-{version}.0" in out, out


# --- side by side with fmpy ------------------------------------------------------------------

@pytest.mark.parametrize("version", VERSIONS)
def test_every_type_in_and_out_equals_fmpy(artifacts, probes, tmp_path, version):
    fmu = probes[version]
    out = tmp_path / "out.csv"
    p = cosim(artifacts, fmu, out, "--scenario", write_scenario(tmp_path / "s.csv", version, False),
              "--stop", 1, "--step", 0.1)
    assert p.returncode == 0, p.stderr
    header, rows = read_rows(out)
    assert sorted(header[1:]) == sorted(f"probe.{n}" for n in outputs(fmu)), header
    numeric = [n for n in outputs(fmu) if n not in ("s_out", "bin_out")]
    ref = simulate_fmu(str(fmu), stop_time=1.0, step_size=0.1, output_interval=0.1,
                       input=fmpy_input(version), output=numeric)
    assert_same_as_fmpy(header, rows, ref, numeric, f"FMI {version}")
    # The inputs at t = 0 were set in initialization: the first row already sees them.
    y = [float(x) for x in column(header, rows, "probe.y")]
    assert y[0] == GAIN * 1.0 and y[-1] == GAIN * 0.1, y  # gain.txt from the resources


@pytest.mark.parametrize("version", VERSIONS)
def test_string_and_binary_inputs_and_outputs(artifacts, probes, tmp_path, version):
    """fmpy's input and recorder carry no String or Binary: checked against the model, whose
    outputs after the step from t_k are its inputs at t_k (s_out = s_in + "!", bin_out =
    bin_in reversed)."""
    out = tmp_path / "out.csv"
    p = cosim(artifacts, probes[version], out,
              "--scenario", write_scenario(tmp_path / "s.csv", version, True),
              "--stop", 1, "--step", 0.1)
    assert p.returncode == 0, p.stderr
    header, rows = read_rows(out)
    times = [float(r[0]) for r in rows]
    seg = [max(k for k, s in enumerate(SEGMENTS) if s[0] <= t - 0.1 + 1e-9) if t > 0 else 0
           for t in times]
    assert column(header, rows, "probe.s_out") == [TEXT_IN[k][1] + "!" for k in seg]
    if version == 3:
        want = [bytes.fromhex(TEXT_IN[k][2])[::-1].hex() for k in seg]
        assert column(header, rows, "probe.bin_out") == want
    ref_u = [SEGMENTS[k][1]["u"] * GAIN for k in seg]
    assert [float(x) for x in column(header, rows, "probe.y")] == ref_u


@pytest.mark.parametrize("version", VERSIONS)
def test_a_stop_time_off_the_step_grid_ends_exactly_there(artifacts, probes, tmp_path, version):
    fmu = probes[version]
    for stop, step in ((0.25, 0.1), (1.005, 0.01)):
        out = tmp_path / f"out{stop}.csv"
        p = cosim(artifacts, fmu, out, "--set", "probe.u=3", "--stop", stop, "--step", step)
        assert p.returncode == 0, p.stderr
        header, rows = read_rows(out)
        assert float(rows[-1][0]) == stop, rows[-1]
        ref = simulate_fmu(str(fmu), stop_time=stop, step_size=step, output_interval=step,
                           start_values={"u": 3.0}, output=["y", "n"])
        assert_same_as_fmpy(header, rows, ref, ["y", "n"], f"stop {stop} step {step}")


def test_a_fixed_step_fmu_refuses_a_stop_off_the_grid(artifacts, probes, tmp_path):
    fixed = tmp_path / "Fixed.fmu"
    with zipfile.ZipFile(probes[2]) as src, zipfile.ZipFile(fixed, "w") as dst:
        for i in src.infolist():
            data = src.read(i.filename)
            if i.filename == "modelDescription.xml":
                data = data.replace(b'canHandleVariableCommunicationStepSize="true"',
                                    b'canHandleVariableCommunicationStepSize="false"')
            dst.writestr(i, data)
    p = cosim(artifacts, fixed, tmp_path / "o.csv", "--stop", 0.25, "--step", 0.1)
    assert p.returncode != 0
    assert "Fixed.fmu" in p.stderr and "canHandleVariableCommunicationStepSize" in p.stderr, p.stderr
    p = cosim(artifacts, fixed, tmp_path / "o.csv", "--stop", 0.3, "--step", 0.1)
    assert p.returncode == 0, p.stderr


@pytest.mark.parametrize("version", VERSIONS)
def test_an_fmu_that_ends_the_run_stops_it_normally(artifacts, probes, tmp_path, version):
    fmu = probes[version]
    out = tmp_path / "out.csv"
    p = cosim(artifacts, fmu, out, "--scenario", write_scenario(tmp_path / "s.csv", version, False),
              "--stop", 1, "--step", 0.1, "--set", "probe.t_end=0.45")
    assert p.returncode == 0, p.stderr
    assert "ended the simulation" in p.stderr, p.stderr
    header, rows = read_rows(out)
    ref = simulate_fmu(str(fmu), stop_time=1.0, step_size=0.1, output_interval=0.1,
                       input=fmpy_input(version), output=["y", "n", "i_out"],
                       start_values={"t_end": 0.45})
    # FMI 2: the step from 0.4 is refused (Discard, terminated), the run ends at 0.4;
    # FMI 3: the step to 0.5 completes with terminateSimulation.
    assert float(rows[-1][0]) == pytest.approx({2: 0.4, 3: 0.5}[version])
    assert_same_as_fmpy(header, rows, ref, ["y", "n", "i_out"], "t_end = 0.45")


# --- resources -------------------------------------------------------------------------------

@pytest.mark.parametrize("version", VERSIONS)
def test_resources_are_found_under_a_temp_dir_that_needs_encoding(artifacts, probes, tmp_path,
                                                                   version):
    tmp = tmp_path / "dir %41 with space ü"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp))
    out = tmp_path / "out.csv"
    p = cosim(artifacts, probes[version], out, "--stop", 0.2, "--step", 0.1,
              "--set", "probe.u=4", env=env)
    assert p.returncode == 0, p.stderr
    header, rows = read_rows(out)
    assert [float(x) for x in column(header, rows, "probe.y")] == [GAIN * 4.0] * 3


@pytest.mark.parametrize("version", VERSIONS)
def test_a_missing_resource_is_an_instantiation_error(artifacts, tmp_path, version):
    fmu = build_probe(version, tmp_path / "nores", gain=None)
    p = cosim(artifacts, fmu, tmp_path / "o.csv", "--stop", 0.2, "--step", 0.1)
    assert p.returncode != 0
    assert "Instantiate" in p.stderr and "returned NULL" in p.stderr, p.stderr


# --- failures keep their rows ----------------------------------------------------------------

@pytest.mark.parametrize("version", VERSIONS)
def test_a_failed_step_keeps_every_row_before_it(artifacts, probes, tmp_path, version):
    out = tmp_path / "out.csv"
    p = cosim(artifacts, probes[version], out, "--stop", 10, "--step", 0.001,
              "--set", "probe.fail_at=0.5", "--set", "probe.u=1")
    assert p.returncode != 0
    assert f"fmi{version}DoStep" in p.stderr and "'probe'" in p.stderr, p.stderr
    header, rows = read_rows(out)
    assert len(rows) == 501, len(rows)  # t = 0, then the 500 steps before t = 0.5
    assert float(rows[-1][0]) == pytest.approx(0.5)
    assert column(header, rows, "probe.n")[-1] == "500"


@pytest.mark.parametrize("version", VERSIONS)
def test_an_error_in_initialization_frees_without_terminate(artifacts, probes, tmp_path, version):
    trace = tmp_path / "trace.txt"
    env = dict(os.environ, PROBE_TRACE=str(trace))
    p = cosim(artifacts, probes[version], tmp_path / "o.csv", "--stop", 1, "--step", 0.1,
              "--set", "probe.fail_init=1", env=env)
    assert p.returncode != 0
    assert f"fmi{version}ExitInitializationMode" in p.stderr, p.stderr
    assert trace.read_text().split() == ["instantiate", "exit_init", "free"]
    # A good run terminates before it frees.
    trace.unlink()
    p = cosim(artifacts, probes[version], tmp_path / "o.csv", "--stop", 0.2, "--step", 0.1,
              env=env)
    assert p.returncode == 0, p.stderr
    assert trace.read_text().split() == ["instantiate", "exit_init", "terminate", "free"]


def test_a_scenario_column_that_matches_no_input_is_an_error(artifacts, probes, tmp_path):
    scen = tmp_path / "s.csv"
    scen.write_text("t,u,no_such_input\n0,1,2\n")
    p = cosim(artifacts, probes[2], tmp_path / "o.csv", "--scenario", scen, "--stop", 0.2,
              "--step", 0.1)
    assert p.returncode != 0
    assert "'no_such_input'" in p.stderr and "probe.u" in p.stderr, p.stderr


@pytest.mark.parametrize("version", VERSIONS)
def test_set_accepts_every_type(artifacts, probes, tmp_path, version):
    sets = ["probe.i_in=7", "probe.b_in=true", "probe.s_in=x y", "probe.e_in=2"]
    if version == 3:
        sets += ["probe.u8_in=200", "probe.u64_in=18446744073709551614", "probe.bin_in=beef"]
    args = [a for s in sets for a in ("--set", s)]
    out = tmp_path / "o.csv"
    p = cosim(artifacts, probes[version], out, "--stop", 0.1, "--step", 0.1, *args)
    assert p.returncode == 0, p.stderr
    header, rows = read_rows(out)
    last = dict(zip(header, rows[-1]))
    assert (last["probe.i_out"], last["probe.b_out"], last["probe.s_out"], last["probe.e_out"]) \
        == ("8", "0", "x y!", "2")  # i_out = i_in + n after one step
    if version == 3:
        assert (last["probe.u8_out"], last["probe.u64_out"], last["probe.bin_out"]) \
            == ("201", "18446744073709551615", "efbe")
    p = cosim(artifacts, probes[version], out, "--stop", 0.1, "--step", 0.1,
              "--set", "probe.e_in=two")
    assert p.returncode != 0 and "probe.e_in" in p.stderr and "two" in p.stderr, p.stderr


@pytest.mark.parametrize("version,setting,needle", [
    (2, "probe.e_in=4294967298", "[-2147483648, 2147483647]"),  # would wrap to 2 as a C int
    (2, "probe.i_in=-2147483649", "[-2147483648, 2147483647]"),
    (3, "probe.f32_in=1e300", "Float32 range"),  # would become inf
])
def test_set_refuses_what_the_fmi_call_cannot_hold(artifacts, probes, tmp_path, version, setting,
                                                   needle):
    p = cosim(artifacts, probes[version], tmp_path / "o.csv", "--stop", 0.1, "--step", 0.1,
              "--set", setting)
    assert p.returncode == 2, p.stderr
    assert setting.split("=")[0] in p.stderr and needle in p.stderr, p.stderr
    # At the edge of the range, the call is made.
    ok = {2: "probe.i_in=2147483647", 3: "probe.f32_in=3.4028235e38"}[version]
    p = cosim(artifacts, probes[version], tmp_path / "o.csv", "--stop", 0.1, "--step", 0.1,
              "--set", ok)
    assert p.returncode == 0, p.stderr


def test_many_undriven_inputs_of_one_instance_are_one_warning_line(artifacts, probes, tmp_path):
    """The probe has 14 inputs; with only u set, the other 13 are named in one line with their
    start values, not 13 lines."""
    p = cosim(artifacts, probes[3], tmp_path / "o.csv", "--set", "probe.u=1", "--stop", 0.2,
              "--step", 0.1)
    assert p.returncode == 0, p.stderr
    warn = [l for l in p.stderr.splitlines() if "connected to nothing" in l]
    assert len(warn) == 1, p.stderr
    assert warn[0].startswith("cosim: warning: 13 inputs of probe are connected to nothing"), warn
    assert "probe.i_in=0" in warn[0] and "probe.b_in=false" in warn[0] and "probe.u=" not in warn[0]
