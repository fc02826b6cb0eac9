#!/usr/bin/env bash
# The web console's part of the test command (scripts/test.sh calls it after the release build
# and the Python client's venv): npm ci from the lock file, the Vitest unit tests, a rebuild of
# the generated protobuf code and the bundle into a scratch directory that must match what is
# committed (crates/tworotor-server/src/web.rs embeds web/dist, so a fresh `cargo build` needs no Node), and the
# end-to-end run in Debian's chromium against a real `tworotor serve`.
set -euo pipefail
cd "$(dirname "$0")"
source ../scripts/lib/need.sh
need_apt node nodejs
need_apt chromium chromium

npm ci --no-audit --no-fund --loglevel=error
npx vitest run

scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
npx buf generate --output "$scratch/gen-root"
npx tsc --noEmit -p .
npx vite build --logLevel warn --outDir "$scratch/dist"
if ! diff -r src/gen "$scratch/gen-root/src/gen" || ! diff -r dist "$scratch/dist"; then
  echo "web/dist or web/src/gen is stale: run 'cd web && npm run build' and commit the result" >&2
  exit 1
fi
echo "web: the committed bundle and generated code are current"

TWOROTOR=${TWOROTOR:-target/release/tworotor} PYTHON=${PYTHON:-.venv/bin/python} \
  node tests/e2e/console.e2e.mjs
