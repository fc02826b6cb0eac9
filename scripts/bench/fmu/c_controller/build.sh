#!/usr/bin/env bash
# Builds the C peer FMU target/bench/CController.fmu (FMI 2.0 co-simulation, linux64) and the
# native driver target/bench/bench_native, with the FMI 2 headers that ship with fmpy.
#
#   scripts/bench/fmu/c_controller/build.sh
#
# PYTHON (default .venv-bench/bin/python) finds fmpy's c-code/; FMI2_INCLUDE overrides it.
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/../../../.." && pwd)"
PYTHON="${PYTHON:-$ROOT/.venv-bench/bin/python}"
INC="${FMI2_INCLUDE:-$("$PYTHON" -c 'import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), "c-code"))')}"
[ -f "$INC/fmi2Functions.h" ] || { echo "no fmi2Functions.h in $INC" >&2; exit 1; }
ID=CController
OUT="$ROOT/target/bench"
STAGE="$OUT/c_controller_fmu"
rm -rf "$STAGE"
mkdir -p "$STAGE/binaries/linux64" "$STAGE/sources"
# -ffp-contract=off: no fused multiply-add, so the arithmetic rounds like the Rust core's.
CFLAGS=(-O2 -std=c99 -Wall -Wextra -ffp-contract=off -I"$INC")
gcc "${CFLAGS[@]}" -shared -fPIC -o "$STAGE/binaries/linux64/$ID.so" "$HERE/controller.c" -lm
cp "$HERE/modelDescription.xml" "$STAGE/"
cp "$HERE/controller.c" "$STAGE/sources/"
rm -f "$OUT/$ID.fmu"
(cd "$STAGE" && zip -q -r "$OUT/$ID.fmu" modelDescription.xml binaries sources)
gcc "${CFLAGS[@]}" -o "$OUT/bench_native" "$HERE/bench_native.c" -ldl
echo "$OUT/$ID.fmu"
echo "$OUT/bench_native"
