#!/usr/bin/env bash
# Runs every test: unit, property, and cross-process (simulators and services as real
# processes over real pseudo-terminals). `cargo test --workspace` builds every binary the
# cross-process tests start.
set -euo pipefail
cd "$(dirname "$0")/.."
exec cargo test --workspace "$@"
