#!/usr/bin/env bash
# Long kill-and-restart soak of the executive: SIGKILL at many seeded random moments of a
# Fig. 3 run; after each restart the journal must show every action exactly once, in order.
#   scripts/soak-executive.sh [KILLS] [SEED]      (defaults: 50 kills, seed 1)
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --workspace --bins
HMCTR_KILLS="${1:-50}" HMCTR_KILL_SEED="${2:-1}" \
  exec cargo test -p hmctr-system-tests --test lab executive::sigkills -- --nocapture
