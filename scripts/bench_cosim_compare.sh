#!/usr/bin/env bash
# The per-step cost of two or more `tworotor` binaries on the same cosim job (the one of
# bench_cosim.sh: FMI 2 controller + plant, paper-steps, --stop 3600, 148,148 steps), for
# before/after comparisons such as a binary built from an older commit against the current one:
#   - RUNS whole-process runs of each binary, interleaved (A B C A B C ...) so that a change in
#     the machine's load hits every binary alike; the median wall time of each and its ratio to
#     the first, and with perf installed (Debian linux-perf) the median CPU time (task-clock,
#     every thread), which a loaded machine disturbs far less than the wall time;
#   - with valgrind installed, the instructions of one run of each (callgrind: deterministic,
#     so it shows a change of a few percent that the wall time of a loaded machine hides).
#
# Usage: scripts/bench_cosim_compare.sh BIN_A BIN_B [BIN...]   (env: STOP=3600 RUNS=11)
# Needs target/fmu (cargo fmu).
set -euo pipefail

ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
CTRL="$ROOT/target/fmu/fmi2/TwoRotorController.fmu"
PLANT="$ROOT/target/fmu/fmi2/TwoRotorPlant.fmu"
STOP="${STOP:-3600}"
RUNS="${RUNS:-11}"

JOB=(cosim --controller "$CTRL" --plant "$PLANT" --scenario paper-steps --stop "$STOP" --quiet)

(($# >= 2)) || { echo "usage: $0 BIN_A BIN_B [BIN...]" >&2; exit 2; }
for f in "$CTRL" "$PLANT" "$@"; do
    [[ -e "$f" ]] || { echo "bench_cosim_compare: missing $f" >&2; exit 1; }
done
WORK="$(mktemp -d "${TMPDIR:-/tmp}/bench_cosim_compare.XXXXXX")"
trap 'rm -rf "$WORK"' EXIT

echo "bench_cosim_compare: stop $STOP s, $RUNS interleaved runs each; host $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg)"
PERF=""
if perf stat -x, -e task-clock -o /dev/null true 2>/dev/null; then PERF=1; fi
median() { sort -n | awk '{a[NR]=$1} END {print (NR % 2) ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2}'; }
declare -a times cpus
for i in $(seq 1 "$RUNS"); do
    for k in $(seq 0 $(($# - 1))); do
        bin="${*:$((k + 1)):1}"
        rm -f "$WORK/out.csv"
        t0="$(date +%s%N)"
        if [[ -n "$PERF" ]]; then
            perf stat -x, -e task-clock -o "$WORK/stat" -- "$bin" "${JOB[@]}" --out "$WORK/out.csv"
            cpus[k]="${cpus[k]:-} $(grep task-clock "$WORK/stat" | cut -d, -f1)"
        else
            "$bin" "${JOB[@]}" --out "$WORK/out.csv"
        fi
        t1="$(date +%s%N)"
        times[k]="${times[k]:-} $(((t1 - t0) / 1000))"
    done
done
first="" first_cpu=""
for k in $(seq 0 $(($# - 1))); do
    bin="${*:$((k + 1)):1}"
    # shellcheck disable=SC2086
    med="$(printf '%s\n' ${times[k]} | median)"
    first="${first:-$med}"
    # shellcheck disable=SC2086
    echo "  $bin: wall median $(awk "BEGIN {printf \"%.1f\", $med / 1000}") ms of [$(printf '%s ' ${times[k]} | sed 's/ $//')] us; ratio to the first $(awk "BEGIN {printf \"%.3f\", $med / $first}")"
    if [[ -n "$PERF" ]]; then
        # shellcheck disable=SC2086
        cpu="$(printf '%s\n' ${cpus[k]} | median)"
        first_cpu="${first_cpu:-$cpu}"
        echo "  $bin: CPU median $(awk "BEGIN {printf \"%.1f\", $cpu}") ms (task-clock); ratio to the first $(awk "BEGIN {printf \"%.3f\", $cpu / $first_cpu}")"
    fi
done
if command -v valgrind >/dev/null; then
    first=""
    for bin in "$@"; do
        n="$(valgrind --tool=callgrind --callgrind-out-file=/dev/null "$bin" "${JOB[@]}" \
            --out "$WORK/cg.csv" 2>&1 | sed -n 's/.*Collected : \([0-9]*\).*/\1/p')"
        first="${first:-$n}"
        echo "  $bin: $n instructions (callgrind, one run); ratio to the first $(awk "BEGIN {printf \"%.4f\", $n / $first}")"
    done
else
    echo "  (valgrind not installed: no instruction counts)"
fi
echo "load after: $(cut -d' ' -f1-3 /proc/loadavg)"
