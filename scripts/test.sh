#!/usr/bin/env bash
# Runs every test: unit, property, and cross-process (simulators and services as real
# processes over real pseudo-terminals). The cross-process tests start the workspace's
# binaries, so they are built first: `cargo test` alone builds a package's binaries only
# when that package has integration tests of its own.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --workspace --bins
exec cargo test --workspace "$@"
