#!/usr/bin/env bash
# One hour of rig time (--stop 3600 at Ts = 0.0243 s: 148,149 communication steps, the last
# one 3.6 ms to end exactly at 3600 s) of the FMI 2 controller and plant, closed loop, paper-steps:
#   native: `tworotor cosim ... --out X.csv --quiet`, whole-process wall time, median of RUNS runs;
#   fmpy:   the same Gauss-Seidel loop in Python (tests/fmu/test_native_master.py fmpy_master,
#           over fmuhelpers.Slave), writing the same CSV; one run of 3600 s, or, if a pilot says
#           that would take more than MAX_PY seconds, a shorter run scaled per step (said so).
# Prints the per-step cost of each and the ratio. Needs target/release/tworotor, target/fmu and
# .venv (see tests/fmu/requirements.txt).
#
# Usage: scripts/bench_cosim.sh            (env: STOP=3600 RUNS=3 MAX_PY=180)
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
CLI="$ROOT/target/release/tworotor"
PY="$ROOT/.venv/bin/python"
CTRL="$ROOT/target/fmu/fmi2/TwoRotorController.fmu"
PLANT="$ROOT/target/fmu/fmi2/TwoRotorPlant.fmu"
STOP="${STOP:-3600}"
RUNS="${RUNS:-3}"
MAX_PY="${MAX_PY:-180}"
TS=0.0243

for f in "$CLI" "$PY" "$CTRL" "$PLANT"; do
    [[ -e "$f" ]] || { echo "bench_cosim: missing $f (cargo build --release; cargo fmu; .venv)" >&2; exit 1; }
done

WORK="$(mktemp -d "${TMPDIR:-/tmp}/bench_cosim.XXXXXX")"
trap 'rm -rf "$WORK"' EXIT

now() { date +%s.%N; }
# The communication steps to `stop`: both masters end exactly at the stop time, with a shorter
# last step when stop is not a multiple of the step (3600 s: 148,148 steps of Ts and one of
# 3.6 ms); the fmpy master steps the same points (test_native_master.n_steps).
steps() {
    "$PY" -c "import math; n = round($1 / $TS); print(n if math.isclose(n * $TS, $1, rel_tol=1e-9) else math.ceil($1 / $TS))"
}

N="$(steps "$STOP")"
echo "bench_cosim: FMI 2 controller + plant, paper-steps, stop $STOP s, step $TS s: $N steps"
echo "host: $(nproc) cores, $(uname -sr); tworotor $("$CLI" --version 2>/dev/null || echo '?')"

# --- native --------------------------------------------------------------------------------
native=()
for i in $(seq 1 "$RUNS"); do
    # A fresh file each run (outside the timing), as the fmpy run gets: truncating the last
    # run's 15 MB costs the file system more than writing it.
    rm -f "$WORK/native.csv"
    t0="$(now)"
    "$CLI" cosim --controller "$CTRL" --plant "$PLANT" --scenario paper-steps \
        --stop "$STOP" --out "$WORK/native.csv" --quiet
    t1="$(now)"
    native+=("$("$PY" -c "print($t1 - $t0)")")
    echo "  native run $i: ${native[-1]} s"
done
rows="$(($(wc -l < "$WORK/native.csv") - 1))"
[[ "$rows" -eq $((N + 1)) ]] || { echo "bench_cosim: native CSV has $rows rows, expected $((N + 1))" >&2; exit 1; }
NATIVE_MED="$("$PY" -c "import statistics,sys; print(statistics.median(map(float, sys.argv[1:])))" "${native[@]}")"

# --- fmpy ----------------------------------------------------------------------------------
# The Python master: prints the in-loop seconds; the caller times the whole process.
cat > "$WORK/fmpy_master.py" <<'EOF'
import sys, time
from pathlib import Path
root = Path(sys.argv[1])
sys.path.insert(0, str(root / "tests" / "fmu"))
import numpy as np
from fmuhelpers import Unpacked
from test_native_master import COLUMNS, fmpy_master, n_steps, paper_steps

stop, h, out = float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
points = n_steps(stop, h)
ctrl_u = Unpacked(root / "target/fmu/fmi2/TwoRotorController.fmu")
plant_u = Unpacked(root / "target/fmu/fmi2/TwoRotorPlant.fmu")
ctrl, plant = ctrl_u.started("controller"), plant_u.started("plant")
t0 = time.perf_counter()
rows = fmpy_master(ctrl, plant, points, h, paper_steps)
loop = time.perf_counter() - t0
np.savetxt(out, rows, delimiter=",", header=",".join(COLUMNS), comments="", fmt="%.17g")
ctrl.free(); plant.free()
import shutil
shutil.rmtree(ctrl_u.dir, ignore_errors=True); shutil.rmtree(plant_u.dir, ignore_errors=True)
print(loop)
EOF

fmpy_run() {  # stop -> "whole-process-seconds loop-seconds"
    local t0 t1 loop
    t0="$(now)"
    loop="$("$PY" "$WORK/fmpy_master.py" "$ROOT" "$1" "$TS" "$WORK/fmpy.csv")"
    t1="$(now)"
    echo "$("$PY" -c "print($t1 - $t0)") $loop"
}

PILOT=60
read -r pilot_wall pilot_loop <<< "$(fmpy_run "$PILOT")"
NP="$(steps "$PILOT")"
projected="$("$PY" -c "print($pilot_loop / $NP * $N + ($pilot_wall - $pilot_loop))")"
echo "  fmpy pilot ($PILOT s, $NP steps): ${pilot_wall} s; projected for $STOP s: ${projected} s"
scaled=""
if "$PY" -c "import sys; sys.exit(0 if $projected <= $MAX_PY else 1)"; then
    PY_STOP="$STOP"
else
    PY_STOP="$("$PY" -c "print(round($STOP * $MAX_PY / $projected / 2))")"
    scaled=" (SCALED: fmpy ran $PY_STOP s, not $STOP s, since $STOP s was projected at ${projected} s > ${MAX_PY} s; per-step cost from that run)"
fi
PY_N="$(steps "$PY_STOP")"
read -r py_wall py_loop <<< "$(fmpy_run "$PY_STOP")"
echo "  fmpy run ($PY_STOP s, $PY_N steps): ${py_wall} s (loop ${py_loop} s)"

# The two masters agree (the CSVs hold the same rows up to fmpy's run length).
"$PY" - "$WORK/native.csv" "$WORK/fmpy.csv" <<'EOF'
import sys, numpy as np
a = np.loadtxt(sys.argv[1], delimiter=",", skiprows=1)
b = np.loadtxt(sys.argv[2], delimiter=",", skiprows=1)
d = np.abs(a[: len(b)] - b).max()
print(f"  agreement: max |native - fmpy| over {len(b)} rows = {d:.3e}")
sys.exit(0 if d <= 1e-9 else 1)
EOF

# --- summary -------------------------------------------------------------------------------
"$PY" - "$N" "$NATIVE_MED" "$PY_N" "$py_wall" "$py_loop" "$scaled" "${native[*]}" <<'EOF'
import os, sys
n, nat, pn, pw, pl, scaled, runs = sys.argv[1:8]
n, nat, pn, pw, pl = int(n), float(nat), int(pn), float(pw), float(pl)
nat_us = nat / n * 1e6
pw_us, pl_us = pw / pn * 1e6, pl / pn * 1e6
print()
print(f"native tworotor cosim: median {nat:.3f} s of [{runs}] for {n} steps "
      f"-> {nat_us:.2f} us/step (whole process)")
print(f"fmpy master          : {pw:.3f} s for {pn} steps -> {pw_us:.2f} us/step whole process, "
      f"{pl_us:.2f} us/step in the loop{scaled}")
print(f"ratio fmpy / native  : {pw_us / nat_us:.1f}x (whole process per step), "
      f"{pl_us / nat_us:.1f}x (fmpy loop only vs native whole process)")
md = os.environ.get("BENCH_MD")
if md:
    with open(md, "w") as f:
        f.write(f"Command: `bash scripts/bench_cosim.sh` (one hour of rig time: {n:,} communication steps of 24.3 ms, the last one shorter to end exactly at the stop time, FMI 2 "
                "controller and plant, paper-steps; both masters write the same CSV, checked to agree "
                f"to 1e-9).\n\n| master | wall time | per step |\n|---|---|---|\n"
                f"| `tworotor cosim` (native, median of whole-process runs [{runs}] s) | {nat:.3f} s | {nat_us:.2f} us |\n"
                f"| fmpy (the same Gauss-Seidel loop in Python, FMU2Slave, {pn:,} steps{scaled}) | {pw:.3f} s (loop {pl:.3f} s) | "
                f"{pw_us:.1f} us whole process, {pl_us:.1f} us in the loop |\n"
                f"| ratio | | **{pw_us / nat_us:.1f}x** whole process; {pl_us / nat_us:.1f}x against fmpy's loop alone |\n")
EOF
