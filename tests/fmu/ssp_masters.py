"""Runs the shipped SSP's closed loop in one outside master and prints the trajectory as JSON:
`python ssp_masters.py MASTER SSP THETA_REF`, MASTER one of fmpy, libcosim, ecos (and
fmpy-default-step: simulate_ssp with its own default step, theta_ref left at 0).

Each master loads the SSP file as `cargo fmu` wrote it and takes its stop time and step from the
SSD's DefaultExperiment (libcosim: by itself, from the OSP annotation; Ecos and fmpy: their APIs
take the step, read here from the same element). The one thing set through the master's API is
the controller's reference input theta_ref (start value THETA_REF from t = 0): the SSD cannot
carry a system-level input that libcosim and Ecos accept. Printed: {"t": [...], "theta": [...],
"theta_hat": [...], "u": [...]} at the communication points after each step, and "step", as
the last line of stdout (fmpy's default logger prints the FMUs' messages before it).

A separate process per master: libcosim and Ecos each bundle their own FMI Library, and a
crash in one (libcosim segfaults on an SSD without an algorithm) must fail a test, not pytest.
"""

import json
import sys
import zipfile
import xml.etree.ElementTree as ET

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
# (component, variable) of each recorded column: the loop's outputs.
COLUMNS = {"theta": ("plant", "theta"), "theta_hat": ("controller", "theta_hat"),
           "u": ("controller", "u")}


def default_experiment(ssp):
    """(stop time, step) of the SSD's DefaultExperiment and its OSP FixedStepAlgorithm."""
    with zipfile.ZipFile(ssp) as z:
        root = ET.fromstring(z.read("SystemStructure.ssd"))
    de = root.find(f"{{{SSD}}}DefaultExperiment")
    alg = de.find(f"{{{SSD}}}Annotations/{{{SSC}}}Annotation/{{{OSP}}}Algorithm/{{{OSP}}}FixedStepAlgorithm")
    return float(de.get("stopTime")), float(alg.get("baseStepSize"))


def run_fmpy(ssp, stop, step, ref):
    from types import SimpleNamespace

    from fmpy.ssp.simulation import simulate_ssp

    params = SimpleNamespace(parameters=[SimpleNamespace(name="controller.theta_ref", value=ref)])
    res = simulate_ssp(ssp, start_time=0.0, stop_time=stop, step_size=step, parameter_set=params)
    # fmpy records each row at the start of its step, with the outputs after it.
    out = {"t": [float(t) + step for t in res["time"]]}
    for col, (comp, var) in COLUMNS.items():
        out[col] = [float(x) for x in res[f"{comp}.{var}"]]
    return out


def run_fmpy_default_step(ssp, stop, step, ref):
    """simulate_ssp as a user calls it first: the stop time only, its default step stop/100."""
    from fmpy.ssp.simulation import simulate_ssp

    res = simulate_ssp(ssp, stop_time=stop)
    return {"t": [float(t) for t in res["time"]], "theta": [float(x) for x in res["plant.theta"]]}


def run_libcosim(ssp, stop, step, ref):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    try:
        ex = CosimExecution.from_ssp_file(ssp_path=ssp)  # the step from the SSD's annotation
    except AssertionError as e:  # libcosimpy asserts; the reason is libcosimc's last error
        from ctypes import c_char_p

        from libcosimpy._internal import libcosimc, wrap_function

        last = wrap_function(lib=libcosimc(), funcname="cosim_last_error_message", argtypes=[],
                             restype=c_char_p)
        raise RuntimeError(f"libcosim: {last().decode()}") from e
    index = {n: ex.slave_index_from_instance_name(n) for n in ("controller", "plant")}
    vr = {}
    for name, i in index.items():
        assert i is not None, f"libcosim has no slave {name}"
        vr[name] = {v.name.decode(): v.reference for v in ex.slave_variables(i)}
    assert ex.real_initial_value(index["controller"], vr["controller"]["theta_ref"], ref)
    obs = CosimObserver.create_last_value()
    assert ex.add_observer(obs)
    n = round(stop / step)
    out = {"t": [], **{c: [] for c in COLUMNS}}
    for k in range(n):
        assert ex.step(), f"libcosim failed at step {k}"
        out["t"].append(ex.status().current_time * 1e-9)
        for col, (comp, var) in COLUMNS.items():
            out[col].append(obs.last_real_values(index[comp], [vr[comp][var]])[0])
    return out


def run_ecos(ssp, stop, step, ref):
    import ctypes
    import os

    # ecospy's libecosc.so needs libtbb.so.12, which the tbb wheel puts in the venv's lib/
    # (not on the loader's path): loaded first, by name it satisfies that dependency.
    ctypes.CDLL(os.path.join(sys.prefix, "lib", "libtbb.so.12"), mode=ctypes.RTLD_GLOBAL)
    from ecospy import EcosLib, EcosSimulation

    EcosLib.set_log_level("warn")
    sim = EcosSimulation(step, ssp_path=ssp)
    sim.set_real("controller::theta_ref", ref)
    sim.init()
    out = {"t": [], **{c: [] for c in COLUMNS}}
    for _ in range(round(stop / step)):
        out["t"].append(sim.step())
        for col, (comp, var) in COLUMNS.items():
            out[col].append(sim.get_real(f"{comp}::{var}"))
    sim.terminate()
    sim.free()
    return out


def main():
    master, ssp, ref = sys.argv[1], sys.argv[2], float(sys.argv[3])
    stop, step = default_experiment(ssp)
    run = {"fmpy": run_fmpy, "fmpy-default-step": run_fmpy_default_step,
           "libcosim": run_libcosim, "ecos": run_ecos}[master]
    out = run(ssp, stop, step, ref)
    out["step"] = step
    sys.stdout.write("\n" + json.dumps(out) + "\n")


if __name__ == "__main__":
    main()
