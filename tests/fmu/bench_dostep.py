"""Per-step cost of the controller FMU's doStep under fmpy's FMU2Slave (not a pytest file).

    .venv/bin/python tests/fmu/bench_dostep.py [path/to/TwoRotorController.fmu]

Median over 5 repeats of 10000 steps, each step setReal(3 inputs) + doStep + getReal(4
outputs) as a master would do, and doStep alone; prints one line. fmpy's ctypes wrapper is
most of the cost, so this measures the FMU as a co-simulation master sees it.
"""

import shutil
import statistics
import sys
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

ROOT = Path(__file__).resolve().parents[2]
TS = 0.0243
STEPS, REPEATS = 10_000, 5


def main() -> None:
    path = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "target/fmu/fmi2/TwoRotorController.fmu"
    if not path.is_file():
        sys.exit(f"{path} not found: run `cargo fmu` first")
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    vin = [vr[n] for n in ("theta_ref", "y_a", "y_g")]
    vout = [vr[n] for n in ("u", "u_R", "u_L", "theta_hat")]
    unzip = extract(str(path))
    try:
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
        full, bare = [], []
        for _ in range(REPEATS):
            fmu.instantiate()
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
            fmu.exitInitializationMode()
            t0 = time.perf_counter()
            for k in range(STEPS):
                fmu.setReal(vin, [10.0, 0.001 * (k % 100), 0.1])
                fmu.doStep(k * TS, TS)
                fmu.getReal(vout)
            full.append((time.perf_counter() - t0) / STEPS)
            t0 = time.perf_counter()
            for k in range(STEPS, 2 * STEPS):
                fmu.doStep(k * TS, TS)
            bare.append((time.perf_counter() - t0) / STEPS)
            fmu.fmi2FreeInstance(fmu.component)
        fmu.freeLibrary()
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    print(f"controller doStep under fmpy FMU2Slave: {statistics.median(full) * 1e6:.2f} us/step "
          f"with set/get, {statistics.median(bare) * 1e6:.2f} us/step doStep alone "
          f"(median of {REPEATS} x {STEPS} steps)")


if __name__ == "__main__":
    main()
