#!/usr/bin/env bash
# bench-assist.sh: the assist pipeline's cost, in two parts:
#   1. the chain per operator sample (criterion): F + P + V task phase against P alone, and
#      the full procedure in its costliest (align) phase;
#   2. master sample → assisted twist across the real hmctr-assist process (two iceoryx2
#      hops), against an echo process in its place, in the same run.
#
#   scripts/bench-assist.sh [--samples N]     (default 5000 master samples at 200 Hz)
set -euo pipefail
ROOT=$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"
SAMPLES=5000
if [[ ${1:-} == --samples ]]; then SAMPLES=$2; fi
cargo bench -p hmctr-benches --bench chain 2>/dev/null | grep -E '^[a-z].*|time:'
cargo build --release -q -p hmctr-assist-service -p hmctr-benches \
  --bin hmctr-assist --bin hmctr-bench-assist-latency
HMCTR_LOG=warn ./target/release/hmctr-bench-assist-latency --samples "$SAMPLES"
