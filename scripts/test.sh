#!/usr/bin/env bash
# Runs every test: the doc tests, then unit, property, and cross-process (simulators and
# services as real processes over real pseudo-terminals).
#
# One build for the binaries and the tests, so both share one feature resolution (a separate
# `cargo build --bins` resolves without dev-dependencies and compiles crates a second time);
# the cross-process tests start those binaries. cargo-nextest runs each test in its own process:
# the lab tests one at a time (.config/nextest.toml), the pure tests beside them. The benches
# (package hmctr-benches) are not part of the test build. Arguments go to nextest
# (e.g. `scripts/test.sh -E 'test(b14)'`).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --workspace --exclude hmctr-benches --bins --tests
# nextest does not run doc tests; they go first so nextest's summary closes the run.
if [ $# -eq 0 ]; then
  cargo test --workspace --exclude hmctr-benches --doc
fi
exec cargo nextest run --workspace --exclude hmctr-benches --no-fail-fast "$@"
