"""Misuse of the FMUs: every promised refusal returns fmi2Error/fmi3Error (fmpy turns it into an
FMICallException with .status == 3), never crashes the process; state snapshots, serialization
and reset are bit-exact; instances are independent. The process being alive at the end of each
test is the no-crash check."""

import ctypes
import math

import numpy as np
import pytest

from conftest import TS, VERSIONS
from fmuhelpers import FMI_ERROR, FMICallException

MODELS = ("TwoRotorController", "TwoRotorPlant")
BOTH = [(v, m) for v in VERSIONS for m in MODELS]
IDS = [f"{v}-{m[8:]}" for v, m in BOTH]


def expect_error(fn, *args, what=""):
    with pytest.raises(FMICallException) as e:
        fn(*args)
    assert e.value.status == FMI_ERROR, f"{what}: {e.value}"
    return e.value


def _instantiated(unpack, version, model, name="abuse"):
    s = unpack(version, model).slave(name)
    s.instantiate()
    return s


# --- inputs and parameters --------------------------------------------------------------------

BAD_INPUTS = [
    ("TwoRotorController", "theta_ref", math.nan),
    ("TwoRotorController", "y_a", math.nan),
    ("TwoRotorController", "y_a", math.inf),
    ("TwoRotorController", "y_g", -math.inf),
    ("TwoRotorPlant", "u_R", math.nan),
    ("TwoRotorPlant", "u_L", math.inf),
]


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("model,name,value", BAD_INPUTS)
def test_non_finite_input_is_refused(unpack, version, model, name, value):
    s = unpack(version, model).started()
    try:
        expect_error(lambda: s.set(**{name: value}), what=f"set {name}={value}")
    finally:
        s.free()


BAD_PARAMS = [
    ("TwoRotorController", {"a_c": -1.0}),
    ("TwoRotorController", {"filter": 7}),
    ("TwoRotorController", {"filter": -1}),
    ("TwoRotorController", {"structure": 2}),
    ("TwoRotorController", {"kp": math.nan}),
    ("TwoRotorController", {"kf_q": -1.0}),
    ("TwoRotorController", {"Ts": 0.0}),
    ("TwoRotorPlant", {"J": -1.0}),
    ("TwoRotorPlant", {"l": math.nan}),
    ("TwoRotorPlant", {"r_a": -1.0}),
]


@pytest.mark.parametrize("version", VERSIONS)
@pytest.mark.parametrize("model,params", BAD_PARAMS, ids=lambda p: str(p))
def test_out_of_range_parameter_is_refused(unpack, version, model, params):
    """Refused either at the set call or, at the latest, when initialization is entered or
    exited; it must not reach step mode."""
    s = _instantiated(unpack, version, model)
    steps = []
    if not s.u.fmi3:
        steps.append(("setupExperiment", lambda: s.fmu.setupExperiment(startTime=0.0)))
    steps.append(("set", lambda: s.set(**params)))
    if s.u.fmi3:
        steps.append(("enterInitializationMode", lambda: s.fmu.enterInitializationMode(startTime=0.0)))
    else:
        steps.append(("enterInitializationMode", s.fmu.enterInitializationMode))
    steps.append(("exitInitializationMode", s.fmu.exitInitializationMode))
    try:
        for label, fn in steps:
            try:
                fn()
            except FMICallException as e:
                assert label != "setupExperiment", f"setupExperiment failed: {e}"
                assert e.status == FMI_ERROR, f"{params} refused at {label} with {e}"
                return
        pytest.fail(f"{model} accepted {params}: set, enter and exit initialization all returned OK")
    finally:
        s.free()


# --- call order -------------------------------------------------------------------------------


@pytest.mark.parametrize("version,model", BOTH, ids=IDS)
def test_do_step_before_initialization(unpack, version, model):
    s = _instantiated(unpack, version, model)
    try:
        expect_error(s.fmu.doStep, 0.0, TS, what="doStep in Instantiated")
        assert s.log, "no log message for doStep before initialization"
    finally:
        s.free()


@pytest.mark.parametrize("version,model", BOTH, ids=IDS)
def test_do_step_in_initialization_mode(unpack, version, model):
    s = _instantiated(unpack, version, model)
    try:
        if s.u.fmi3:
            s.fmu.enterInitializationMode(startTime=0.0)
        else:
            s.fmu.setupExperiment(startTime=0.0)
            s.fmu.enterInitializationMode()
        expect_error(s.fmu.doStep, 0.0, TS, what="doStep in InitializationMode")
        assert s.log, "no log message for doStep in initialization mode"
    finally:
        s.free()


@pytest.mark.parametrize("version,model", BOTH, ids=IDS)
def test_exit_initialization_without_enter(unpack, version, model):
    s = _instantiated(unpack, version, model)
    try:
        if not s.u.fmi3:
            s.fmu.setupExperiment(startTime=0.0)
        expect_error(s.fmu.exitInitializationMode, what="exitInitializationMode in Instantiated")
        assert s.log
    finally:
        s.free()


@pytest.mark.parametrize("version,model", BOTH, ids=IDS)
def test_do_step_after_terminate(unpack, version, model):
    s = unpack(version, model).started()
    try:
        s.step(0.0, TS)
        s.fmu.terminate()
        expect_error(s.fmu.doStep, TS, TS, what="doStep after terminate")
        assert s.log
    finally:
        s.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_set_fixed_parameter_in_step_mode(unpack, version):
    s = unpack(version, "TwoRotorController").started()
    try:
        s.step(0.0, TS)
        expect_error(lambda: s.set(Ts=0.01), what="set Ts in step mode")
        assert s.log, "no log message for setting Ts in step mode"
    finally:
        s.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_a_type_mismatch_names_the_standards_types(unpack, version):
    """FMI 3 messages say Float64 and Int32, FMI 2 ones Real and Integer."""
    s = unpack(version, "TwoRotorController").started()
    try:
        vr = [s.u.vr("filter")]  # an Integer / Int32 parameter
        if s.u.fmi3:
            expect_error(s.fmu.setFloat64, vr, [1.0], what="setFloat64 on an Int32")
        else:
            expect_error(s.fmu.setReal, vr, [1.0], what="setReal on an Integer")
        text = " ".join(m[2] for m in s.log)
        want = "of type Int32, not Float64" if s.u.fmi3 else "of type Integer, not Real"
        assert want in text, text
    finally:
        s.free()


@pytest.mark.parametrize("version", VERSIONS)
def test_a_step_longer_than_ts_is_warned_once_naming_ts(unpack, version):
    s = unpack(version, "TwoRotorController").started()
    try:
        s.step(0.0, TS)  # one sample: no warning
        assert [m for m in s.log if m[0] == 1] == []
        for k in range(3):
            s.step(TS + 0.1 * k, 0.1)
        warnings = [m[2] for m in s.log if m[0] == 1]  # fmi2Warning / fmi3Warning
        assert len(warnings) == 1, warnings
        assert f"Ts = {TS} s" in warnings[0] and "0.1 s" in warnings[0], warnings
    finally:
        s.free()


@pytest.mark.parametrize("version,model", BOTH, ids=IDS)
def test_unknown_value_reference(unpack, version, model):
    s = unpack(version, model).started()
    bad = [max(v.valueReference for v in s.u.md.modelVariables) + 1000]
    try:
        if s.u.fmi3:
            expect_error(s.fmu.getFloat64, bad, what="getFloat64 unknown vr")
            expect_error(s.fmu.setFloat64, bad, [1.0], what="setFloat64 unknown vr")
        else:
            expect_error(s.fmu.getReal, bad, what="getReal unknown vr")
            expect_error(s.fmu.setReal, bad, [1.0], what="setReal unknown vr")
    finally:
        s.free()


@pytest.mark.parametrize("version,model", BOTH, ids=IDS)
def test_wrong_guid_gives_null_instance(unpack, version, model):
    u = unpack(version, model)
    good = u.md.guid
    for wrong in (good[:-2] + ("0" if good[-2] != "0" else "1") + good[-1], "", "{not-a-guid}"):
        s = u.slave("wrong_guid", guid=wrong)
        with pytest.raises(Exception, match="Failed to instantiate"):
            s.instantiate()
        assert s.fmu.component is None or not s.fmu.component
        s.fmu.freeLibrary()
    # and the right one still works
    s = u.started("right_guid")
    s.step(0.0, TS)
    s.free()


@pytest.mark.parametrize("version,model", BOTH, ids=IDS)
@pytest.mark.parametrize("t,h", [(0.0, 0.0), (0.0, -1.0), (0.0, math.nan), (math.nan, TS)])
def test_bad_step(unpack, version, model, t, h):
    s = unpack(version, model).started()
    try:
        expect_error(s.fmu.doStep, t, h, what=f"doStep({t}, {h})")
    finally:
        s.free()


@pytest.mark.parametrize("version,model", BOTH, ids=IDS)
@pytest.mark.parametrize("t_next", [1.0, 0.0])
def test_communication_point_must_follow_on(unpack, version, model, t_next):
    s = unpack(version, model).started()
    try:
        s.step(0.0, TS)
        expect_error(s.fmu.doStep, t_next, TS, what=f"doStep({t_next}) after doStep(0, {TS})")
    finally:
        s.free()


# --- independence, snapshots, reset ------------------------------------------------------------

N1, N2 = 400, 400  # rows 400..800 span the reference step at t = 10 s (row 412)


def _drive(s, k0, k1, inputs):
    """Steps s through rows k0..k1-1 of `inputs` (n x m, in the order of its input names)."""
    names = inputs["names"]
    vin, vout = s.vrs(names), s.vrs(inputs["outputs"])
    out = np.empty((k1 - k0, len(inputs["outputs"])))
    for i, k in enumerate(range(k0, k1)):
        s.set_reals(vin, list(inputs["table"][k]))
        s.step(k * TS, TS)
        out[i] = s.get_reals(vout)
    return out


@pytest.fixture(scope="module")
def ctrl_inputs(core_run):
    core = core_run("--scenario", "paper-steps", "--seed", "3")
    table = np.column_stack([core["theta_ref"], core["y_a"], core["y_g"]])[: N1 + N2]
    return {"names": ("theta_ref", "y_a", "y_g"), "outputs": ("u", "u_R", "u_L", "theta_hat", "bias_hat"),
            "table": table}


def _plant_inputs():
    t = np.arange(N1 + N2) * TS
    s = 3.0 * np.sin(0.7 * t) * (t > 2.0)
    table = np.column_stack([50.0 + s, 50.0 - s + 0.5 * np.cos(2.3 * t)])
    return {"names": ("u_R", "u_L"), "outputs": ("theta", "theta_dot", "y_a", "y_g"), "table": table}


def _setup(model, ctrl_inputs):
    """(inputs, params) for a run where every part of the state matters: the bias Kalman
    filter in the controller; noise (the generator's state) in the plant."""
    if model == "TwoRotorController":
        return ctrl_inputs, {"filter": 3}
    return _plant_inputs(), {"noise": True, "seed": 5}


@pytest.mark.parametrize("version,model", BOTH, ids=IDS)
def test_two_instances_are_independent(unpack, ctrl_inputs, version, model):
    u = unpack(version, model)
    inputs, params = _setup(model, ctrl_inputs)
    other = dict(inputs, table=inputs["table"][::-1].copy())
    other_params = {"filter": 1, "kp": 0.5} if model == "TwoRotorController" else {"noise": True, "seed": 9}
    n = N1 + N2

    a = u.started("solo_a", params=params)
    solo_a = _drive(a, 0, n, inputs)
    a.free()
    b = u.started("solo_b", params=other_params)
    solo_b = _drive(b, 0, n, other)
    b.free()

    a, b = u.started("pair_a", params=params), u.started("pair_b", params=other_params)
    pair_a, pair_b = np.empty_like(solo_a), np.empty_like(solo_b)
    for k in range(n):  # interleaved, one step each
        pair_a[k] = _drive(a, k, k + 1, inputs)[0]
        pair_b[k] = _drive(b, k, k + 1, other)[0]
    a.free()
    b.free()
    assert not np.array_equal(solo_a, solo_b)  # the two runs do differ
    assert np.array_equal(pair_a, solo_a), "instance A disturbed by instance B"
    assert np.array_equal(pair_b, solo_b), "instance B disturbed by instance A"


@pytest.mark.parametrize("version,model", BOTH, ids=IDS)
def test_get_set_state_resumes_bit_exact(unpack, ctrl_inputs, version, model):
    u = unpack(version, model)
    inputs, params = _setup(model, ctrl_inputs)
    ref = u.started("reference", params=params)
    whole = _drive(ref, 0, N1 + N2, inputs)
    ref.free()

    s = u.started("snap", params=params)
    try:
        first = _drive(s, 0, N1, inputs)
        state = s.get_state()
        second = _drive(s, N1, N1 + N2, inputs)
        s.set_state(state)
        again = _drive(s, N1, N1 + N2, inputs)
        s.set_state(state)  # a state can be set more than once
        third = _drive(s, N1, N1 + N2, inputs)
        s.free_state(state)
    finally:
        s.free()
    assert np.array_equal(np.vstack([first, second]), whole), "getFMUstate disturbed the run"
    assert np.array_equal(again, second), f"max diff {np.abs(again - second).max()}"
    assert np.array_equal(third, second)


@pytest.mark.parametrize("version,model", BOTH, ids=IDS)
def test_serialize_deserialize_resumes_bit_exact(unpack, ctrl_inputs, version, model):
    u = unpack(version, model)
    inputs, params = _setup(model, ctrl_inputs)
    s = u.started("ser_src", params=params)
    try:
        _drive(s, 0, N1, inputs)
        state = s.get_state()
        blob = s.serialize(state)
        s.free_state(state)
        second = _drive(s, N1, N1 + N2, inputs)
    finally:
        s.free()
    assert isinstance(blob, bytes) and len(blob) > 0

    # into a fresh instance with default parameters: the state carries everything
    d = u.started("ser_dst")
    try:
        _drive(d, 0, 5, inputs)  # move it somewhere else first
        restored = d.deserialize(blob)
        d.set_state(restored)
        d.free_state(restored)
        resumed = _drive(d, N1, N1 + N2, inputs)
    finally:
        d.free()
    assert np.array_equal(resumed, second), f"max diff {np.abs(resumed - second).max()}"


@pytest.mark.parametrize("version", VERSIONS)
def test_corrupt_serialized_state_is_refused(unpack, version):
    u = unpack(version, "TwoRotorController")
    s = u.started("ser_bad")
    try:
        state = s.get_state()
        blob = s.serialize(state)
        s.free_state(state)
        for bad in (b"", b"\x00" * 3, blob[: len(blob) // 2], b"\xff" * len(blob)):
            with pytest.raises(FMICallException) as e:
                s.deserialize(bad)
            assert e.value.status == FMI_ERROR, (len(bad), e.value)
    finally:
        s.free()


@pytest.mark.parametrize("version,model", BOTH, ids=IDS)
def test_reset_then_rerun_is_identical(unpack, ctrl_inputs, version, model):
    u = unpack(version, model)
    inputs, params = _setup(model, ctrl_inputs)
    fresh_default = u.started("fresh_default")
    default_run = _drive(fresh_default, 0, N1, inputs)
    fresh_default.free()

    s = u.started("reset", params=params)
    try:
        first = _drive(s, 0, N1 + N2, inputs)
        s.reset()
        s.initialize(params=params)
        second = _drive(s, 0, N1 + N2, inputs)
        # reset puts every variable back to its start value: no params now means the defaults
        s.reset()
        s.initialize()
        third = _drive(s, 0, N1, inputs)
    finally:
        s.free()
    assert np.array_equal(second, first), f"max diff {np.abs(second - first).max()}"
    assert np.array_equal(third, default_run), "parameters survived fmi Reset"
    assert not np.array_equal(first[:N1], default_run)  # the params did matter


# --- NULL pointers through ctypes ------------------------------------------------------------------
# Last in this file on purpose: if an FMU dereferences NULL, the process dies here and every
# test above has already reported.


@pytest.mark.parametrize("version,model", BOTH, ids=IDS)
def test_null_pointers_are_refused(unpack, version, model):
    s = unpack(version, model).started()
    dll, c = s.fmu.dll, s.fmu.component
    try:
        if s.u.fmi3:
            calls = {
                "fmi3GetFloat64(inst, NULL, 1, NULL, 1)": lambda: dll.fmi3GetFloat64(c, None, 1, None, 1),
                "fmi3SetFloat64(inst, NULL, 1, NULL, 1)": lambda: dll.fmi3SetFloat64(c, None, 1, None, 1),
                "fmi3GetFMUState(inst, NULL)": lambda: dll.fmi3GetFMUState(c, None),
                "fmi3SerializedFMUStateSize(inst, NULL, NULL)": lambda: dll.fmi3SerializedFMUStateSize(c, None, None),
                "fmi3DoStep(inst, 0, Ts, 1, NULL x4)": lambda: dll.fmi3DoStep(
                    c, ctypes.c_double(0.0), ctypes.c_double(TS), ctypes.c_bool(True), None, None, None, None),
            }
        else:
            calls = {
                "fmi2GetReal(inst, NULL, 1, NULL)": lambda: dll.fmi2GetReal(c, None, 1, None),
                "fmi2SetReal(inst, NULL, 1, NULL)": lambda: dll.fmi2SetReal(c, None, 1, None),
                "fmi2GetFMUstate(inst, NULL)": lambda: dll.fmi2GetFMUstate(c, None),
                "fmi2SerializedFMUstateSize(inst, NULL, NULL)": lambda: dll.fmi2SerializedFMUstateSize(c, None, None),
                "fmi2GetStatus(inst, fmi2DoStepStatus, NULL)": lambda: dll.fmi2GetStatus(c, 0, None),
            }
        results = {name: fn() for name, fn in calls.items()}
        # refused = neither fmiOK (0) nor fmiWarning (1); fmiError (3) expected
        accepted = {name: r for name, r in results.items() if r in (0, 1)}
        assert not accepted, f"accepted NULL pointers: {accepted} (all results: {results})"
    finally:
        s.free()
