#!/usr/bin/env bash
# bench-servo.sh: wake-up lateness of hmctr-servo compared with cyclictest, alone and under
# a CPU hog on every core; also the servo's memory and CPU share.
#
#   scripts/bench-servo.sh [--duration SECONDS] [--out FILE]
#
# Four runs of --duration seconds each (default 60), one after another:
#   a. servo alone      hmctr-sim titan + hmctr-servo (config/servo.toml: 1 kHz, FIFO 80, CPU 1)
#   b. cyclictest alone cyclictest -m -p 80 -i 1000 -a 1 -t 1 (same interval, priority, CPU)
#   c. servo + hog      as a, with stress-ng --cpu $(nproc) --cpu-method matrixprod
#   d. cyclictest + hog as b, with the same hog
# The Markdown report goes to stdout (and to FILE with --out); progress goes to stderr.
# Installs rt-tests and stress-ng with apt-get if they are missing, builds the release
# binaries (cargo decides whether they are outdated). Needs root (SCHED_FIFO, mlockall).
# Exit status: 0 when all four measurements completed (whether or not the goals hold).
set -euo pipefail

readonly MAXBINS=20000     # cyclictest histogram bins (1 us each), as the servo's 20 ms histogram
readonly CT_PRIO=80 CT_INTERVAL_US=1000 CT_CPU=1
readonly START_TIMEOUT_S=60 STOP_TIMEOUT_S=10

ROOT=$(cd -- "$(dirname -- "${BASH_SOURCE[0]}")/.." && pwd)
SUMMARY="$ROOT/scripts/bench-servo-summary.py"
CMDLINE=$(printf '%q ' "$0" "$@")
CMDLINE=${CMDLINE% }

log() { printf '[bench-servo] %s\n' "$*" >&2; }
die() { printf '[bench-servo] error: %s\n' "$*" >&2; exit 1; }

usage() {
    cat >&2 <<EOF
usage: $0 [--duration SECONDS] [--out FILE]
  --duration SECONDS  length of each of the four measurements (integer, default 60)
  --out FILE          also write the Markdown report to FILE
EOF
    exit 2
}

duration=60
out=""
while (($#)); do
    case $1 in
        --duration) (($# >= 2)) || usage; duration=$2; shift 2 ;;
        --duration=*) duration=${1#*=}; shift ;;
        --out) (($# >= 2)) || usage; out=$2; shift 2 ;;
        --out=*) out=${1#*=}; shift ;;
        -h | --help) usage ;;
        *) printf 'unknown argument: %s\n' "$1" >&2; usage ;;
    esac
done
if ! [[ $duration =~ ^[0-9]{1,6}$ ]] || ((10#$duration < 1)); then
    die "--duration must be a whole number of seconds >= 1 (got '$duration')"
fi
duration=$((10#$duration))
if [[ -n $out ]]; then
    [[ $out == /* ]] || out="$PWD/$out"
    [[ -d $(dirname -- "$out") ]] || die "--out: directory $(dirname -- "$out") does not exist"
fi

# --- processes we start, and cleanup ---------------------------------------------------
# Every long-running child is started under setsid, so it leads its own process group
# (pgid == pid) and can be stopped together with its own children (stress-ng's workers).
children=()
work=""

alive() { # PID: running (a zombie is not)
    local st
    st=$(cat "/proc/$1/stat" 2>/dev/null) || return 1
    st=${st##*) }
    [[ ${st%% *} != Z ]]
}

forget() { # PID: drop from the list of children once reaped
    local keep=() p
    for p in "${children[@]}"; do [[ $p == "$1" ]] || keep+=("$p"); done
    children=("${keep[@]}")
}

signal() { # SIG PID: the child's process group if it leads one, else the child alone
    kill "-$1" -- "-$2" 2>/dev/null || kill "-$1" "$2" 2>/dev/null || true
}

stop_child() { # PID: SIGTERM, then SIGKILL after STOP_TIMEOUT_S; reaps it; returns its status
    local pid=$1 i rc=0
    if alive "$pid"; then
        signal TERM "$pid"
        for ((i = 0; i < STOP_TIMEOUT_S * 20; i++)); do
            alive "$pid" || break
            sleep 0.05
        done
        if alive "$pid"; then
            log "pid $pid ignored SIGTERM for ${STOP_TIMEOUT_S}s; killing it"
            signal KILL "$pid"
        fi
    fi
    # Workers of a group whose leader already exited.
    kill -0 -- "-$pid" 2>/dev/null && signal KILL "$pid"
    wait "$pid" 2>/dev/null || rc=$?
    forget "$pid"
    return "$rc"
}

cleanup() {
    local rc=$? i
    trap - EXIT INT TERM
    for ((i = ${#children[@]} - 1; i >= 0; i--)); do
        stop_child "${children[i]}" || true
    done
    [[ -n $work && -d $work ]] && rm -rf -- "$work"
    exit "$rc"
}
trap cleanup EXIT
trap 'log "interrupted"; exit 130' INT
trap 'log "terminated"; exit 143' TERM

start() { # LOG_PREFIX CMD...: starts CMD in its own session, stdout/stderr to LOG_PREFIX.{out,err}
    local prefix=$1
    shift
    setsid "$@" >"$prefix.out" 2>"$prefix.err" </dev/null &
    started=$!
    children+=("$started")
}

nap() { # SECONDS: a sleep that signals interrupt at once (bash runs traps only between commands)
    sleep "$1" &
    local p=$!
    children+=("$p")
    wait "$p" || true
    forget "$p"
}

snap() { # FILE: CPU counters and load average, to judge how quiet the machine was
    { grep -E "^cpu[0-9]* " /proc/stat; echo "loadavg $(cat /proc/loadavg)"; } >"$1"
}

strip_ansi() { sed 's/\x1b\[[0-9;]*m//g' "$@"; }

show_log() { # FILE: its last lines, on stderr
    [[ -s $1 ]] || return 0
    log "--- last lines of $1:"
    strip_ansi "$1" | tail -n 15 >&2
}

wait_for() { # FILE PATTERN PID WHAT: until FILE has PATTERN, while PID lives
    local file=$1 pattern=$2 pid=$3 what=$4 deadline=$((SECONDS + START_TIMEOUT_S))
    until grep -q -- "$pattern" "$file" 2>/dev/null; do
        if ! alive "$pid"; then
            show_log "${file%.*}.err"
            die "$what exited before it was ready"
        fi
        ((SECONDS < deadline)) || { show_log "${file%.*}.err"; die "$what not ready after ${START_TIMEOUT_S}s"; }
        sleep 0.05
    done
}

# --- preparation ------------------------------------------------------------------------
((EUID == 0)) || die "run as root (SCHED_FIFO priority 80, mlockall, apt-get)"
ncpu=$(nproc)
((ncpu >= 2)) || die "needs at least 2 CPUs (the servo and cyclictest are pinned to CPU $CT_CPU); nproc=$ncpu"
command -v python3 >/dev/null || die "python3 is needed for the summary"
[[ -f $SUMMARY ]] || die "missing $SUMMARY"

if ! command -v cyclictest >/dev/null || ! command -v stress-ng >/dev/null; then
    log "installing rt-tests and stress-ng"
    if ! { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq rt-tests stress-ng; } >&2; then
        die "apt-get install rt-tests stress-ng failed"
    fi
fi
for tool in cyclictest stress-ng setsid; do
    command -v "$tool" >/dev/null || die "$tool not found"
done

work=$(mktemp -d "${TMPDIR:-/tmp}/bench-servo.XXXXXX")

if ! command -v cargo >/dev/null && [[ -x ${CARGO_HOME:-$HOME/.cargo}/bin/cargo ]]; then
    PATH="${CARGO_HOME:-$HOME/.cargo}/bin:$PATH"
fi
command -v cargo >/dev/null || die "cargo not found"
log "building release binaries (cargo build --release -p hmctr-servo -p hmctr-sim)"
# In the background (and its own process group) so a signal stops the build at once.
start "$work/build" env -C "$ROOT" cargo build --release -p hmctr-servo -p hmctr-sim
build_pid=$started
build_rc=0
wait "$build_pid" || build_rc=$?
forget "$build_pid"
if ((build_rc != 0)); then
    tail -n 30 "$work/build.err" >&2
    die "cargo build failed (status $build_rc)"
fi
target_dir=$(cd "$ROOT" && cargo metadata --format-version 1 --no-deps 2>/dev/null |
    python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])') ||
    target_dir="$ROOT/target"
SERVO="$target_dir/release/hmctr-servo"
SIM="$target_dir/release/hmctr-sim"
[[ -x $SERVO && -x $SIM ]] || die "built binaries not found in $target_dir/release"
SERVO_CONFIG="$ROOT/config/servo.toml"
SIM_CONFIG="$ROOT/config/sim-titan.toml"
[[ -f $SERVO_CONFIG && -f $SIM_CONFIG ]] || die "missing config/servo.toml or config/sim-titan.toml"

{
    printf 'cmdline=%s\n' "$CMDLINE"
    printf 'date=%s\n' "$(date -u '+%Y-%m-%d %H:%M:%S UTC')"
    printf 'kernel=%s\n' "$(uname -r)"
    printf 'nproc=%s\n' "$ncpu"
    printf 'duration=%s\n' "$duration"
    printf 'maxbins=%s\n' "$MAXBINS"
    printf 'clk_tck=%s\n' "$(getconf CLK_TCK)"
    printf 'cyclictest_version=%s\n' "$(cyclictest --help 2>&1 | head -n 1 || true)"
    printf 'stress_version=%s\n' "$(stress-ng --version 2>&1 | head -n 1 || true)"
    printf 'git=%s\n' "$(git -C "$ROOT" describe --always --dirty 2>/dev/null || echo unknown)"
    printf 'sched_rt=%s/%s\n' "$(cat /proc/sys/kernel/sched_rt_runtime_us 2>/dev/null || echo '?')" \
        "$(cat /proc/sys/kernel/sched_rt_period_us 2>/dev/null || echo '?')"
    printf 'loadavg=%s\n' "$(cut -d' ' -f1-3 /proc/loadavg)"
    printf 'ct_cmd=cyclictest -m -p %s -i %s -a %s -t 1 -D %s -q -h %s\n' \
        "$CT_PRIO" "$CT_INTERVAL_US" "$CT_CPU" "$duration" "$MAXBINS"
    printf 'hog_cmd=stress-ng --cpu %s --cpu-method matrixprod\n' "$ncpu"
} >"$work/meta"

# --- the hog ----------------------------------------------------------------------------
hog_pid=""
start_hog() { # DIR
    # The timeout is only a safety net: the hog is stopped as soon as its run ends.
    start "$1/hog" stress-ng --cpu "$ncpu" --cpu-method matrixprod --timeout "$((duration + 120))s"
    hog_pid=$started
    nap 1 # let the workers spin up
    alive "$hog_pid" || { show_log "$1/hog.err"; die "stress-ng exited at once"; }
}
stop_hog() {
    [[ -n $hog_pid ]] || return 0
    stop_child "$hog_pid" || true
    hog_pid=""
}

# --- servo run ----------------------------------------------------------------------------
proc_cpu_ticks() { # PID: utime + stime, clock ticks
    local st f
    st=$(<"/proc/$1/stat")
    read -r -a f <<<"${st##*) }" # fields from 3 (state) on
    echo $((f[11] + f[12]))
}
proc_sched() { # PID: policy, priority and CPU the process last ran on
    local st f
    st=$(<"/proc/$1/stat")
    read -r -a f <<<"${st##*) }"
    echo "policy=${f[38]} rt_priority=${f[37]} cpu=${f[36]}"
}

run_servo() { # NAME HOG(0|1)
    local name=$1 hog=$2 dir="$work/$1" instance sim_pid servo_pid rc=0
    mkdir -p "$dir"
    instance="bench$$${name}${RANDOM}${RANDOM}"
    instance=${instance//[^A-Za-z0-9]/}
    log "run $name: hmctr-servo for ${duration}s$( ((hog)) && echo ' with the CPU hog')"
    ((hog)) && start_hog "$dir"

    start "$dir/sim" env HMCTR_INSTANCE="$instance" "$SIM" titan --config "$SIM_CONFIG" \
        --link "$dir/titan.tty" --control "$dir/titan.ctl"
    sim_pid=$started
    wait_for "$dir/sim.out" TITAN_SIM_READY "$sim_pid" hmctr-sim

    start "$dir/servo" env HMCTR_INSTANCE="$instance" "$SERVO" --config "$SERVO_CONFIG" --device "$dir/titan.tty"
    servo_pid=$started
    wait_for "$dir/servo.err" 'servo cycling' "$servo_pid" hmctr-servo
    local t0 ticks0 t1 ticks1 t_term status sched
    t0=${EPOCHREALTIME/[.,]/} # us, without a fork
    ticks0=$(proc_cpu_ticks "$servo_pid")
    snap "$dir/stat0"

    nap "$(awk -v d="$duration" 'BEGIN { print d - 0.5 }')"
    alive "$servo_pid" || { show_log "$dir/servo.err"; die "hmctr-servo died during the run"; }
    status=$(grep -E '^(VmRSS|VmHWM):' "/proc/$servo_pid/status" | tr -s ' \t' ' ' | tr '\n' ' ')
    sched=$(proc_sched "$servo_pid")
    nap 0.5
    ticks1=$(proc_cpu_ticks "$servo_pid")
    t1=${EPOCHREALTIME/[.,]/}
    snap "$dir/stat1"

    t_term=${EPOCHREALTIME/[.,]/}
    kill -TERM "$servo_pid" # builtin, right after the timestamp; stop_child waits for the exit
    stop_child "$servo_pid" || rc=$?
    ((rc == 0)) || { show_log "$dir/servo.err"; die "hmctr-servo exited with status $rc"; }
    grep -q '^SERVO_TIMING ' "$dir/servo.out" || { show_log "$dir/servo.err"; die "hmctr-servo printed no SERVO_TIMING line"; }
    stop_child "$sim_pid" || rc=$?
    ((rc == 0)) || log "warning: hmctr-sim exited with status $rc"
    stop_hog

    {
        echo "t0_us=$t0"
        echo "t1_us=$t1"
        echo "term_us=$t_term"
        echo "ticks0=$ticks0"
        echo "ticks1=$ticks1"
        echo "status=$status"
        echo "sched=$sched"
    } >"$dir/proc"
    strip_ansi "$dir/servo.err" >"$dir/servo.log"
    strip_ansi "$dir/sim.err" >"$dir/sim.log"
    log "  $(cat "$dir/servo.out")"
}

# --- cyclictest run -------------------------------------------------------------------------
run_cyclictest() { # NAME HOG(0|1)
    local name=$1 hog=$2 dir="$work/$1" ct_pid rc=0
    mkdir -p "$dir"
    log "run $name: cyclictest for ${duration}s$( ((hog)) && echo ' with the CPU hog')"
    ((hog)) && start_hog "$dir"
    snap "$dir/stat0"
    start "$dir/ct" cyclictest -m -p "$CT_PRIO" -i "$CT_INTERVAL_US" -a "$CT_CPU" -t 1 \
        -D "$duration" -q -h "$MAXBINS"
    ct_pid=$started
    wait "$ct_pid" || rc=$?
    forget "$ct_pid"
    snap "$dir/stat1"
    ((rc == 0)) || { show_log "$dir/ct.err"; die "cyclictest exited with status $rc"; }
    grep -q '^# Max Latencies' "$dir/ct.out" || { show_log "$dir/ct.err"; die "cyclictest printed no histogram"; }
    stop_hog
    log "  $(grep -E '^# (Total|Max Latencies|Histogram Overflows):' "$dir/ct.out" | tr -s ' ' | tr '\n' ' ')"
}

log "4 runs of ${duration}s each (about $((4 * duration + 15))s)"
run_servo servo-alone 0
nap 1
run_cyclictest ct-alone 0
nap 1
run_servo servo-hog 1
nap 1
run_cyclictest ct-hog 1

report=$(python3 "$SUMMARY" "$work")
printf '%s\n' "$report"
if [[ -n $out ]]; then
    printf '%s\n' "$report" >"$out"
    log "report written to $out"
fi
