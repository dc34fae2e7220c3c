#!/usr/bin/env bash
# The long fault storm (issue #13): B-14 runs back to back through the simulated lab while
# every process but the servo and the simulated hardware, and a running `hmctl record`, is
# SIGKILLed and SIGSTOPped at seeded random moments, and both serial lines get bursts of
# garbage and of truncated replies. Each run must finish with every step exactly once and no
# arm link loss; the servo's late cycles and p99.9 lateness under the storm are compared with
# its own no-fault baseline of the same run; the operator is told of every kill; the
# recording has no gap outside the recorder's own faults. Then the same storm (a third as
# long) beside e-stop trials at the wire, against trials before it; then the time from the
# death of the active command source to hold (the same test as in CI).
# Prints the table of faults per process, the servo's timing, the e-stop latencies and the
# times to hold.
#
#   scripts/soak.sh [FAULTS] [SEED]
#
# FAULTS: kills and stops of each process (default 50: 600 signals and 200 bursts on the
# lines, about 40 + 13 minutes). SEED: the fault moments (default: from the clock); printed, and the same
# seed replays the same storm. The CI runs the same test with one of each
# (tests/faults.rs).
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --workspace --exclude hmctr-benches --bins --tests
export HMCTR_FAULTS="${1:-50}"
if [ -n "${2:-}" ]; then export HMCTR_FAULT_SEED="$2"; fi
# The soak profile (.config/nextest.toml) lets the one test run for up to two hours. The whole
# workspace, as the build above: `-p` alone would resolve features anew and rebuild.
exec cargo nextest run --profile soak --workspace --exclude hmctr-benches --no-capture \
  -E 'test(/faults::(the_demo_finishes_through_kills|the_estop_reaches_the_wire_through|the_servo_holds_within)/)'
