#!/usr/bin/env bash
# Runs every cargo-fuzz target in fuzz/ under libFuzzer for SECONDS each (default 10):
#   scripts/fuzz.sh [SECONDS]
# Corpora live in fuzz/corpus/<target>/ (seeded by the targets' valid inputs, grown by each
# run); fuzz/regressions/<target>/ is read as an extra corpus. Needs the nightly toolchain and
# cargo-fuzz (installed from crates.io when missing); without them it says so and exits 0, as the
# bounded stable runs of the same targets in `cargo test` (tests/fuzz_smoke.rs,
# fmu/tests/fuzz_calls.rs) are the part that always runs. A crash, a timeout or a leak fails the
# script and prints how to keep the input as a regression test.
set -uo pipefail
cd "$(dirname "$0")/.."

secs=${1:-10}
if ! [[ $secs =~ ^[0-9]+$ ]] || [ "$secs" -lt 1 ]; then
  echo "usage: scripts/fuzz.sh [SECONDS]" >&2
  exit 2
fi
targets=(wire_decoder csv_reader proto_requests fmi_calls)
# One input may take this long at most (a hang is a finding).
timeout_s=10

if ! cargo +nightly --version >/dev/null 2>&1; then
  echo "fuzz: skipped: no nightly toolchain (rustup toolchain install nightly);" \
    "the stable bounded runs in cargo test still cover every target"
  exit 0
fi
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
  echo "fuzz: cargo-fuzz is not installed; installing it from crates.io"
  if ! cargo install cargo-fuzz --locked; then
    echo "fuzz: skipped: cargo-fuzz could not be installed;" \
      "the stable bounded runs in cargo test still cover every target"
    exit 0
  fi
fi

# Seed the corpora with the targets' valid inputs (tests/fuzz_smoke.rs and
# fmu/tests/fuzz_calls.rs write them as fuzz/corpus/<target>/seed-NN before they run, so a
# failing regression input does not stop them).
if ! ls fuzz/corpus/fmi_calls/seed-* >/dev/null 2>&1; then
  FUZZ_SMOKE_WRITE_SEEDS=1 cargo test -q --locked --test fuzz_smoke >/dev/null 2>&1
  FUZZ_SMOKE_WRITE_SEEDS=1 cargo test -q --locked -p tworotor-fmu --features fmi2 \
    --test fuzz_calls >/dev/null 2>&1
  ls fuzz/corpus/fmi_calls/seed-* >/dev/null 2>&1 ||
    echo "fuzz: could not write the seed corpora; starting from empty ones"
fi

echo "fuzz: building the targets (nightly, release with debug assertions, AddressSanitizer)"
if ! cargo +nightly fuzz build; then
  echo "fuzz: FAILED: the targets do not build" >&2
  exit 1
fi

failed=()
rows=()
for t in "${targets[@]}"; do
  mkdir -p "fuzz/corpus/$t" "fuzz/regressions/$t" "fuzz/artifacts/$t"
  log=$(mktemp)
  stamp=$(mktemp)
  echo "fuzz: $t for $secs s"
  cargo +nightly fuzz run "$t" "fuzz/corpus/$t" "fuzz/regressions/$t" -- \
    -max_total_time="$secs" -timeout="$timeout_s" -rss_limit_mb=4096 \
    -print_final_stats=1 >"$log" 2>&1
  rc=$?
  # The summary: the last status line, and libFuzzer's final stats.
  grep -E '^#[0-9]+' "$log" | tail -n 1
  grep -E '^stat::(number_of_executed_units|average_exec_per_sec|peak_rss_mb)' "$log" |
    tr -s ' \n' ' '
  echo
  stat() { grep -E "^stat::$1:" "$log" | awk '{print $2}' | tail -n 1; }
  cov=$(grep -E '^#[0-9]+' "$log" | tail -n 1 | sed -n 's/.*cov: \([0-9]*\).*/\1/p')
  rows+=("| \`$t\` | $secs s | $(stat number_of_executed_units) | $(stat average_exec_per_sec) | ${cov:-?} | $(stat peak_rss_mb) MB | $(find "fuzz/regressions/$t" -type f | wc -l) |")
  artifacts=$(find "fuzz/artifacts/$t" -type f -newer "$stamp")
  if [ "$rc" -ne 0 ] || [ -n "$artifacts" ]; then
    failed+=("$t")
    echo "fuzz: $t FAILED (exit $rc):"
    # The panic message, or libFuzzer's verdict on a timeout, leak or sanitizer report.
    awk '/panicked at/ {p = 1} /^stack backtrace/ {p = 0} p' "$log" | head -n 20
    grep -E 'ERROR: (libFuzzer|AddressSanitizer|LeakSanitizer)|^SUMMARY' "$log" | head -n 5
    for a in $artifacts; do
      echo "fuzz: input $a"
      echo "  reproduce: cargo +nightly fuzz run $t $a"
      known=""
      for r in "fuzz/regressions/$t"/*; do
        if [ -f "$r" ] && cmp -s "$a" "$r"; then known=$r; fi
      done
      if [ -n "$known" ]; then
        echo "  already a regression test, still failing: $known"
      else
        echo "  keep it as a regression test (replayed by cargo test):"
        echo "    cp $a fuzz/regressions/$t/"
      fi
    done
  fi
  rm -f "$log" "$stamp"
done

# scripts/bench/run sets FUZZ_MD: the table of BENCHMARKS.md's fuzzing section.
if [ -n "${FUZZ_MD:-}" ]; then
  {
    echo "Command: \`scripts/fuzz.sh $secs\` (cargo-fuzz $(cargo +nightly fuzz --version 2>/dev/null | awk '{print $2}'), $(cargo +nightly --version | cut -d' ' -f1-2), AddressSanitizer; corpora kept in fuzz/corpus/). The test command runs the same targets for 5 s each, and their bounded stable runs in \`cargo test\`."
    echo
    echo "| target | time | executions | exec/s | coverage (edges) | peak RSS | regression inputs kept |"
    echo "|---|---|---|---|---|---|---|"
    printf '%s\n' "${rows[@]}"
    echo
    if [ ${#failed[@]} -gt 0 ]; then echo "Failed: ${failed[*]}."; else echo "No crash, hang or leak in this run."; fi
  } > "$FUZZ_MD"
fi
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz: FAILED: ${failed[*]}" >&2
  exit 1
fi
echo "fuzz: ${#targets[@]} targets, $secs s each, no crash"
