#!/usr/bin/env bash
# The arm link under a CPU hog (issue #13): `hmctl up` with one busy loop per CPU at normal
# priority, counting the servo's "arm controller link lost" lines, twice in one run: with the
# kernel's unbound workers (kworker/u*, which carry every tty byte) left at normal priority
# (realtime.kernel_workers_priority = 0), and as shipped (the servo raises them to FIFO 60).
#
#   scripts/bench-link-hog.sh [SECONDS] [LOOPS]   (default 25 s per variant, one busy loop per CPU; root)
#
# The workers keep a raised priority until reboot: the script puts them back to normal before
# the first variant and after the second.
set -euo pipefail
cd "$(dirname "$0")/.."
secs="${1:-25}"
loops="${2:-$(nproc)}"
cargo build -q -p hmctl -p hmctr-servo -p hmctr-sim -p hmctr-executive -p hmctr-assist-service \
  -p hmctr-sensor-head -p hmctr-minimaster -p hmctr-autoscan-service
workers_normal() {
  for t in $(ps -eLo tid,comm | awk '$2 ~ /^kworker\/u[0-9]/ {print $1}'); do
    chrt -o -p 0 "$t" 2>/dev/null || true
  done
}
hogs=()
lab=""
cleanup() {
  [ ${#hogs[@]} -gt 0 ] && kill "${hogs[@]}" 2>/dev/null || true
  [ -n "$lab" ] && kill "$lab" 2>/dev/null && wait "$lab" 2>/dev/null || true
  rm -rf "${cfg:-}"
  workers_normal
}
trap cleanup EXIT
run() { # $1 = kernel_workers_priority
  cfg=$(mktemp -d)
  cp -r config/. "$cfg/"
  sed -i "s/^kernel_workers_priority = .*/kernel_workers_priority = $1/" "$cfg/servo.toml"
  workers_normal
  local inst="linkhog$1-$$"
  HMCTR_INSTANCE="$inst" HMCTR_CONFIG_DIR="$cfg" target/debug/hmctl up >/dev/null 2>&1 &
  lab=$!
  local log="/tmp/hmctr-$inst/hmctr-servo.log"
  for _ in $(seq 150); do grep -qs "ready: arm controller link up" "$log" && break; sleep 0.2; done
  sleep 3
  local before; before=$(grep -c "link lost" "$log" || true)
  hogs=()
  for _ in $(seq "$loops"); do sh -c 'while :; do :; done' & hogs+=($!); done
  sleep "$secs"
  kill "${hogs[@]}"; hogs=()
  local after; after=$(grep -c "link lost" "$log" || true)
  kill "$lab"; wait "$lab" 2>/dev/null || true; lab=""
  rm -rf "$cfg" "/tmp/hmctr-$inst"
  echo "kernel workers at priority $1 (0 = left normal): $((after - before)) arm link losses in $secs s with $loops busy loops"
}
run 0
run 60
