#!/usr/bin/env bash
# Every figure of BENCHMARKS.md, regenerated in one run, each with its same-run baseline, into
# one dated report (bench-reports/YYYY-MM-DD.md). BENCHMARKS.md quotes such a report.
#
#   scripts/bench.sh [NAME...]      (default: all, about 25 minutes on the 2-core lab VM)
#
# NAME is one of: servo ik reader chain assist estop linkhog idle stereo recognition accuracy.
# Each runs the command its BENCHMARKS.md section names; its output goes into the report under
# its name.
# Exit status: non-zero if any bench failed (the report says which; the others still run).
set -uo pipefail
cd "$(dirname "$0")/.."

all=(servo ik reader chain assist estop linkhog idle stereo recognition accuracy)
names=("$@")
[ ${#names[@]} -eq 0 ] && names=("${all[@]}")

command_of() {
  case "$1" in
    servo) echo "scripts/bench-servo.sh --duration 60" ;;
    ik) echo "cargo bench -p hmctr-benches --bench ik -- --warm-up-time 1 --measurement-time 3" ;;
    reader) echo "cargo bench -p hmctr-minimaster --bench reader_latency" ;;
    chain) echo "cargo bench -p hmctr-benches --bench chain" ;;
    assist) echo "scripts/bench-assist.sh --samples 4000" ;;
    estop) echo "scripts/bench-estop.sh 1000" ;;
    linkhog) echo "scripts/bench-link-hog.sh 25" ;;
    idle) echo "scripts/bench-idle.sh 30" ;;
    stereo) echo "scripts/bench-stereo.sh 10" ;;
    recognition) echo "scripts/bench-recognition.sh 50" ;;
    accuracy) echo "cargo run --release -p hmctr-sensor-head --example accuracy" ;;
    *) return 1 ;;
  esac
}

for n in "${names[@]}"; do
  command_of "$n" >/dev/null || { echo "bench.sh: unknown bench '$n' (one of: ${all[*]})" >&2; exit 2; }
done

mkdir -p bench-reports
# One report a run: a second run on the same day gets the time in its name.
report="bench-reports/$(date -u +%F).md"
[ -e "$report" ] && report="bench-reports/$(date -u +%F-%H%M).md"
{
  echo "# HMCTR benchmarks, $(date -u '+%F %H:%M UTC')"
  echo
  echo "Host: $(uname -srm), $(nproc) CPUs; commit $(git rev-parse --short HEAD 2>/dev/null || echo '?')$(git diff --quiet 2>/dev/null || echo ' (with local changes)')."
} >"$report"
failed=()
for n in "${names[@]}"; do
  cmd=$(command_of "$n")
  echo "[bench] $n: $cmd" >&2
  out=$(mktemp)
  start=$(date +%s)
  if bash -c "$cmd" >"$out" 2>&1; then status=ok; else status="FAILED ($?)"; failed+=("$n"); fi
  {
    echo
    echo "## $n"
    echo
    echo "Command: \`$cmd\` — $status, $(( $(date +%s) - start )) s"
    echo
    echo '```'
    # Criterion and cargo chatter is long: the lines that carry figures.
    grep -vE '^\s*(Compiling|Downloaded|Downloading|Updating|Locking|Adding|Blocking|Finished|Running|Gnuplot|Benchmarking .*: (Warming|Collecting|Analyzing))' "$out"
    echo '```'
  } >>"$report"
  rm -f "$out"
done
echo "[bench] report: $report" >&2
if [ ${#failed[@]} -gt 0 ]; then
  echo "[bench] failed: ${failed[*]}" >&2
  exit 1
fi
