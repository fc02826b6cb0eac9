#!/usr/bin/env bash
# `tworotor-client sweep` as a user runs it (scripts/bench/sweep_cli.py): a 10^4-point sweep on
# one worker against the per-core limit that the native master's own cost sets, and a 200-point
# sweep against the client's import time, measured in the same run (the engines and a real
# scheduler are in scripts/bench/native_sweep.py).
#
# Needs the FMI 2.0 FMUs (target/fmu/fmi2; `cargo fmu`) and a venv with the client's sweep
# extra, which brings the tworotor module:  python3 -m venv .venv && .venv/bin/pip install
# "./clients/python[sweep]"
# Environment: PY (python, default .venv/bin/python), FMU_DIR, RUNS (rounds, default 5),
# BENCH_MD (write the Markdown fragment there).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
FMU_DIR=${FMU_DIR:-target/fmu/fmi2}
RUNS=${RUNS:-5}
[ -f "$FMU_DIR/TwoRotorController.fmu" ] || { echo "no FMUs in $FMU_DIR" >&2; exit 1; }
"$PY" scripts/bench/sweep_cli.py --fmu-dir "$FMU_DIR" --runs "$RUNS" \
  --out "${BENCH_MD:-target/bench/sweeps.md}"
