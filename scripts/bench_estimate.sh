#!/usr/bin/env bash
# Whole-process time to filter a 10^6-row sensor log: `tworotor estimate` (release) against the
# same single-axis job in Python with imufusion (x-io Fusion's C core), in the same run.
# Prints the median of RUNS runs of each, and the ratio. Needs .venv with imufusion, numpy and
# pandas: python3 -m venv .venv && .venv/bin/pip install imufusion numpy pandas
set -euo pipefail
cd "$(dirname "$0")/.."
RUNS=${RUNS:-5}
cargo build --release -q
data=$(mktemp -d)/log1e6.csv
# 10^6 samples at 24.3 ms.
target/release/tworotor dataset --seed 1 --duration 24300 --out "$data"
echo "rows: $(($(wc -l < "$data") - 1))"
median() { sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
time_cmd() {
  for _ in $(seq "$RUNS"); do
    s=$(date +%s.%N); "$@" > /dev/null; e=$(date +%s.%N)
    echo "$e - $s" | bc -l
  done | median
}
rust=$(time_cmd target/release/tworotor estimate --input "$data" --filter cf --json)
py=$(time_cmd .venv/bin/python scripts/peers/imufusion_estimate.py "$data")
echo "P tworotor cf: $(target/release/tworotor estimate --input "$data" --filter cf --json | grep '"P"')"
echo "P imufusion:   $(.venv/bin/python scripts/peers/imufusion_estimate.py "$data")"
printf 'median wall time over %s runs: tworotor %.3f s, imufusion %.3f s, ratio %.1fx\n' \
  "$RUNS" "$rust" "$py" "$(echo "$py / $rust" | bc -l)"
rm -f "$data"
