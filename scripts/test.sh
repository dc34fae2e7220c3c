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

# Nothing may be left behind (issue #13): every test stops its processes and removes its
# instance's iceoryx2 files, even when it fails. Checked against what was there before.
leftovers() {
  { ls /dev/shm; find /tmp/iceoryx2 -type f -printf '%f\n' 2>/dev/null; } \
    | grep -E '^hmctr[^_]' | sort || true
}
before=$(mktemp)
trap 'rm -f "$before"' EXIT
leftovers >"$before"
status=0
cargo nextest run --workspace --exclude hmctr-benches --no-fail-fast "$@" || status=$?
new_files=$(leftovers | comm -13 "$before" - | wc -l)
stray=$(pgrep -f '/hmctr-test-' || true)
if [ "$new_files" -gt 0 ] || [ -n "$stray" ]; then
  echo "tests left behind: $new_files iceoryx2 files ($(leftovers | comm -13 "$before" - \
    | sed 's/_.*//' | sort -u | head -5 | tr '\n' ' ')…), processes: ${stray:-none}" >&2
  [ -n "$stray" ] && ps -o pid,args -p $(echo $stray | tr ' ' ',') >&2
  [ "$status" -ne 0 ] || status=1
fi
exit "$status"
