#!/usr/bin/env bash
# The whole test suite, as README.md gives it and .ci/run calls it: formatting, lints with
# warnings as errors, and every Rust test (unit, integration, CLI, doc).
# Everything it needs comes from crates.io through cargo.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo fmt --all --check
cargo clippy --workspace --all-targets --locked -- -D warnings
cargo test --workspace --locked
