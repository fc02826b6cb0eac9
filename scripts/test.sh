#!/usr/bin/env bash
# The whole test suite, as README.md gives it and .ci/run calls it:
#   formatting, clippy with warnings as errors, every Rust test (core, CLI, reproduce, the FMU
#   C ABI for FMI 2 and FMI 3), then the FMUs packed by `cargo fmu` and tested from Python with
#   fmpy, fmutool and pythonfmu, and the Python client (tworotor-client, against a real
#   `tworotor serve`, and its Dask sweeps) in one virtual environment (.venv, made here if
#   missing), and a short libFuzzer run of every fuzz target when nightly is there.
# Everything comes from crates.io and PyPI.
set -euo pipefail
cd "$(dirname "$0")/.."

cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -- -D warnings
for f in fmi2 fmi3; do
  cargo clippy -p tworotor-fmu --features "$f" --all-targets --locked -- -D warnings
done

# The FMUs first: the importer's and the FMU rig's tests load them.
cargo build --release --locked -p tworotor
cargo fmu

# --- Firmware (issue 13) ---------------------------------------------------------------------
# The firmware images (rustup targets installed by the script) and qemu-system-arm, for
# tests/firmware_qemu.rs, which `cargo test` below runs: the compiled Cortex-M firmware under QEMU.
source scripts/lib/need.sh
need_apt qemu-system-arm qemu-system-arm
bash scripts/firmware.sh build
# --- end firmware ------------------------------------------------------------------------------

cargo test --workspace --locked
for f in fmi2 fmi3; do
  cargo test -p tworotor-fmu --features "$f" --locked
done

if [ ! -x .venv/bin/python ]; then
  python3 -m venv .venv
fi
.venv/bin/pip install -q --disable-pip-version-check -r tests/fmu/requirements.txt
.venv/bin/pip install -q --disable-pip-version-check "./clients/python[dev]"
# Two suites with their own conftest modules: two pytest runs.
.venv/bin/python -m pytest -q tests/fmu
.venv/bin/python -m pytest -q clients/python/tests

# Fuzzing: the bounded stable runs of every target are part of `cargo test` above
# (tests/fuzz_smoke.rs, fmu/tests/fuzz_calls.rs, replaying fuzz/regressions/); with a nightly
# toolchain, 5 s of libFuzzer per target too (cargo-fuzz from crates.io; skipped, with a message,
# without nightly).
bash scripts/fuzz.sh 5
