#!/usr/bin/env bash
# Builds everything, starts the simulated lab (Titan II simulator + servo) and runs the main
# job on it (`hmctl demo`); the lab is stopped again afterwards.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --workspace --bins
exec target/debug/hmctl demo "$@"
