#!/usr/bin/env bash
# The idle lab's CPU per process (issue #12): `hmctl up` with nobody subscribed to the stereo
# pairs, as shipped (pairs taken on demand), against the same binaries with the service told
# to take pairs at 2 Hz while idle (`idle_rate_hz = 2`, what it did before on-demand capture).
#
#   scripts/bench-idle.sh [SECONDS]      (default 30 s per variant; release build)
#
# Prints one table: CPU % of one core per process, averaged over the window, for both runs.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
SECONDS_PER_RUN=${1:-30}
cd "$ROOT"
cargo build --release -q -p hmctl -p hmctr-servo -p hmctr-sim -p hmctr-executive -p hmctr-autoscan-service \
    -p hmctr-assist-service -p hmctr-sensor-head -p hmctr-minimaster
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cp -r config "$work/always"
sed -i 's/^idle_rate_hz = 0/idle_rate_hz = 2/' "$work/always/sensor-head-service.toml"
grep -q '^idle_rate_hz = 2' "$work/always/sensor-head-service.toml"

# run NAME CONFIG_DIR: starts the lab, settles, measures, stops it; writes $work/NAME.csv.
run() {
    local name=$1 config=$2 instance="idle$$${1}"
    HMCTR_CONFIG_DIR=$config HMCTR_INSTANCE=$instance HMCTR_LOG=warn \
        ./target/release/hmctl up >"$work/$name.log" 2>&1 &
    local up=$!
    sleep 8
    python3 scripts/bench-idle.py measure "$up" "$SECONDS_PER_RUN" >"$work/$name.csv"
    kill -INT "$up"
    wait "$up" || true
}
run on-demand "$ROOT/config"
run always "$work/always"
python3 scripts/bench-idle.py table "$SECONDS_PER_RUN" "$work/on-demand.csv" "$work/always.csv"
