#!/usr/bin/env bash
# The e-stop latency at the wire (issue #13): from an e-stop request's publish (as `hmctl
# estop` and the mini-master's Estop key send it) to the first setpoint frame carrying BRAKE
# that the Titan II simulator reads off the arm's pty, in the simulated lab (`hmctl up`), alone
# and under a CPU storm (one busy loop per CPU at normal priority). Goal: p99 under 2 ms.
#
#   scripts/bench-estop.sh [TRIALS]      (default 1000 per run; release build)
#
# Prints both runs' count, p50/p99/max and trial rate (hmctr-estop-latency, whose trials are
# in tests/estop_latency.rs). Exit status: non-zero if a run failed or a trial timed out.
set -euo pipefail
ROOT=$(cd "$(dirname "$0")/.." && pwd)
TRIALS=${1:-1000}
[[ $TRIALS =~ ^[0-9]+$ ]] && ((TRIALS > 0)) || { echo "usage: $0 [TRIALS]" >&2; exit 2; }
cd "$ROOT"

cargo build --release -q -p hmctl -p hmctr-servo -p hmctr-sim -p hmctr-executive \
    -p hmctr-autoscan-service -p hmctr-assist-service -p hmctr-sensor-head -p hmctr-minimaster
cargo build --release -q -p hmctr-system-tests --bin hmctr-estop-latency
target=$(cargo metadata --format-version 1 --no-deps |
    python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')
bin=$target/release

export HMCTR_INSTANCE="estop$$" HMCTR_LOG=warn
run_dir=${TMPDIR:-/tmp}/hmctr-$HMCTR_INSTANCE
work=$(mktemp -d)
lab="" storm=()
stop_storm() {
    local p
    for p in "${storm[@]}"; do
        kill "$p" 2>/dev/null || true
        wait "$p" 2>/dev/null || true
    done
    storm=()
}
cleanup() {
    stop_storm
    if [[ -n $lab ]]; then
        kill -INT "$lab" 2>/dev/null || true
        wait "$lab" || true
    fi
    rm -rf "$work"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

"$bin/hmctl" up >"$work/lab.log" 2>&1 &
lab=$!
# Up once the servo reports (status 0 healthy or 2 degraded; 1 = no servo) and the sim listens.
for ((i = 0; ; i++)); do
    kill -0 "$lab" 2>/dev/null || { tail -n 20 "$work/lab.log" >&2; echo "the lab exited" >&2; exit 1; }
    rc=0
    "$bin/hmctl" status >/dev/null 2>&1 || rc=$?
    [[ $rc != 1 && -S $run_dir/titan.ctl ]] && break
    ((i < 600)) || { tail -n 20 "$work/lab.log" >&2; echo "the lab is not up after 60 s" >&2; exit 1; }
    sleep 0.1
done
sleep 2 # let the lab settle (the other services' start-up work)

status=0
measure() { # LABEL: one run of the bench, its line on stdout
    local out rc=0
    out=$("$bin/hmctr-estop-latency" "$TRIALS" --control "$run_dir/titan.ctl") || rc=$?
    printf '%-28s %s\n' "$1" "${out#e-stop latency at the wire: }"
    ((rc == 0)) || status=$rc
}
echo "e-stop latency at the wire, request publish -> first braking frame read by the sim:"
measure "alone:"
for ((i = 0; i < $(nproc); i++)); do
    sh -c 'while :; do :; done' &
    storm+=($!)
done
sleep 1
measure "storm ($(nproc) busy loops):"
stop_storm
exit "$status"
