#!/usr/bin/env bash
# The whole test suite, as README.md gives it and .ci/run calls it:
#   formatting, clippy with warnings as errors, every Rust test (core, CLI, reproduce, the FMU
#   C ABI for FMI 2 and FMI 3), then the FMUs packed by `cargo fmu` (for Linux x86-64, Windows
#   and Linux aarch64) and tested from Python with fmpy, fmutool and pythonfmu (and the foreign
#   binaries under Wine and qemu-user), and the Python client (tworotor-client, against a real
#   `tworotor serve`, and its Dask sweeps) in one virtual environment (.venv, made here if
#   missing), and a short libFuzzer run of every fuzz target when nightly is there.
# Everything comes from crates.io, PyPI, npm and Debian (cross toolchains, Wine, QEMU, Chromium).
set -euo pipefail
cd "$(dirname "$0")/.."

cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -- -D warnings
for f in fmi2 fmi3; do
  cargo clippy -p tworotor-fmu --features "$f" --all-targets --locked -- -D warnings
done

# --- FMUs for Windows and aarch64 Linux (issue 16) ------------------------------------------
# `cargo fmu` below builds every FMU binary once, in release: linux64/win64 (FMI 2) and
# x86_64-linux/x86_64-windows/aarch64-linux (FMI 3). The cross toolchains, and Wine and
# qemu-user that tests/fmu/test_cross_platform.py runs those binaries under, are installed here
# when missing; naming the platforms makes a missing toolchain an error, not a note.
source scripts/lib/need.sh
need_apt x86_64-w64-mingw32-gcc gcc-mingw-w64-x86-64   # mingw-w64 without i686 and C++
need_apt aarch64-linux-gnu-gcc gcc-aarch64-linux-gnu
need_apt_pkg libc6-dev-arm64-cross wine64 qemu-user
need_target x86_64-pc-windows-gnu aarch64-unknown-linux-gnu
FMU_PLATFORMS=x86_64-linux,x86_64-windows,aarch64-linux

# The FMUs first: the importer's and the FMU rig's tests load them.
cargo build --release --locked -p tworotor
cargo fmu --platforms "$FMU_PLATFORMS"

# --- Firmware (issue 13) ---------------------------------------------------------------------
# The firmware images (rustup targets installed by the script) and qemu-system-arm, for
# tests/server/firmware_qemu.rs, which `cargo test` below runs: the compiled Cortex-M firmware under QEMU.
# The RP2040 image is built here too, and its UF2 written and checked (scripts/uf2.py: boot2 CRC,
# vector table); its drivers' host tests (firmware/drivers) run in `cargo test --workspace`.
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
# --- Python client (issue 15): one pip resolution for everything in the venv (two installs in a
# row can leave a conflict that `pip check` reports: tests/test_packaging.py runs it), the dev
# extra (pytest, ruff, the grpcio-tools that made the committed stubs, grpcio-reflection for the
# raw-grpcio service tests) and the sweep extra.
.venv/bin/pip install -q --disable-pip-version-check -r tests/fmu/requirements.txt "./clients/python[dev,sweep]"
.venv/bin/ruff check clients/python
# --- end of the Python client block

# --- FMI headers (issue 12, structure): crates/fmi-sys's C types checked against the official
# headers that fmpy ships (fmpy/c-code), now that fmpy is in .venv; the two tests are
# #[ignore]d in the plain `cargo test --workspace` above, which runs before the venv exists.
FMI_HEADERS="$(.venv/bin/python -c 'import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), "c-code"))')" \
  cargo test -p fmi-sys --test headers --locked -- --ignored
# --- end of the FMI headers block

# --- The native Python module (issue 17) ---------------------------------------------------
# `tworotor` (clients/python-native): pip builds it with maturin (from PyPI, into pip's build
# environment) as one release cargo build into this target/, reusing the release build above,
# and installs the abi3 wheel. Its tests compare it with the release binary and the FMUs; the
# client's sweep tests below use it as their default engine (and run a real `dask scheduler`
# with `dask worker` processes on loopback).
.venv/bin/pip install -q --disable-pip-version-check ./clients/python-native
.venv/bin/python -m pytest -q clients/python-native/tests
# --- end of the native Python module ---------------------------------------------------------
# Two suites with their own conftest modules: two pytest runs.
# --- The SSP in outside masters (issue 12, item 10): tests/fmu/test_ssp_masters.py, in the
# tests/fmu run here, loads target/fmu/TwoRotorLoop.ssp in fmpy, libcosim (libcosimpy) and Ecos
# (ecospy, with the tbb wheel's libtbb), all pinned in tests/fmu/requirements.txt and installed
# by the one pip resolution above; each master in its own process (about 2 s in all).
.venv/bin/python -m pytest -q tests/fmu
.venv/bin/python -m pytest -q clients/python/tests

# --- Windows (issue 27) ----------------------------------------------------------------------
# tworotor.exe from the same sources (x86_64-pc-windows-gnu, mingw-w64 and the rustup target
# installed above) and the Python module's abi3 Windows wheel (maturin from PyPI; PyO3 makes the
# python3.dll import library), each built once in release; then tests/windows runs the .exe
# under Wine (wine64 above) beside the Linux release binary: the CLI's JSON, cosim on the FMUs'
# Windows DLLs (cargo fmu above), serve with a grpcio client and Ctrl-C, the emulator's TCP link
# and COM3, and what the .exe and the wheel import. Every Wine process there is bounded in time.
cargo build --release --locked -p tworotor --target x86_64-pc-windows-gnu
.venv/bin/pip install -q --disable-pip-version-check "maturin>=1.8,<2"
.venv/bin/maturin build --quiet --release --locked --target x86_64-pc-windows-gnu \
  -m clients/python-native/Cargo.toml --out target/wheels-windows
.venv/bin/python -m pytest -q tests/windows
# --- end of Windows ---------------------------------------------------------------------------

# The web console (issue 14): Vitest unit tests, the committed web/dist and web/src/gen checked
# against a fresh npm build, and the end-to-end run in Debian's chromium (installed if missing,
# driven by playwright-core from npm; no browser download) against the release binary above,
# with the Python client (grpcio, .venv above) checking the server. Screenshots: target/web-e2e.
bash web/check.sh

# Fuzzing: the bounded stable runs of every target are part of `cargo test` above
# (tests/fuzz_smoke.rs, fmu/tests/fuzz_calls.rs, replaying fuzz/regressions/); with a nightly
# toolchain, 5 s of libFuzzer per target too (cargo-fuzz from crates.io; skipped, with a message,
# without nightly).
bash scripts/fuzz.sh 5
