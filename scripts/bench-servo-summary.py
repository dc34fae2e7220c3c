#!/usr/bin/env python3
"""Markdown report for scripts/bench-servo.sh.

usage: bench-servo-summary.py WORKDIR

WORKDIR is the bench script's temp dir: `meta` (key=value), and one directory per run:
servo-alone/ and servo-hog/ (servo.out with the SERVO_TIMING line, servo.log, sim.log,
proc with the /proc samples), ct-alone/ and ct-hog/ (ct.out: cyclictest's -h output).

Percentiles of cyclictest's histogram use the servo's own rule (hmctr-servo rt.rs): the
value of the first 1 us bin at which the running count reaches ceil(p * n), n counting the
overflows too; a rank that falls among the overflows is reported as ">= bins".
"""

import math
import re
from datetime import datetime
import sys
from pathlib import Path

PERIOD_US = 1000
# The servo's lateness histogram is 20000 bins of 1 us (services/servo/src/rt.rs); a
# percentile that falls beyond it is printed as 20000.
SERVO_BINS = 20000
PERCENTILES = (("p50", 0.50), ("p99", 0.99), ("p999", 0.999))


class Val:
    """A latency in us; `floor` means "at least this" (the rank fell past the histogram)."""

    def __init__(self, us, floor=False):
        self.us = float(us)
        self.floor = floor

    def __str__(self):
        text = f"{self.us:.1f}" if self.us != int(self.us) else f"{int(self.us)}"
        return f"≥{text}" if self.floor else text


def read_kv(path):
    out = {}
    for line in Path(path).read_text().splitlines():
        if "=" in line:
            k, v = line.split("=", 1)
            out[k.strip()] = v.strip()
    return out


def fields(text):
    """key=value pairs anywhere in a line of text."""
    return dict(re.findall(r"(\w+)=(\S+)", text))


def servo_run(d):
    line = next(
        (l for l in (d / "servo.out").read_text().splitlines() if l.startswith("SERVO_TIMING ")),
        None,
    )
    if line is None:
        raise SystemExit(f"{d}/servo.out: no SERVO_TIMING line")
    f = fields(line)
    r = {
        "samples": int(f["cycles"]),
        "max": Val(f["max_us"]),
        "late": int(f["late_over_period"]),
        "worst_cycle_us": float(f["worst_cycle_us"]),
    }
    for key, _ in PERCENTILES:
        us = float(f[f"{key}_us"])
        r[key] = Val(us, floor=us >= SERVO_BINS)

    proc = read_kv(d / "proc")
    r["proc"] = proc
    status = dict(re.findall(r"(Vm\w+): (\d+) kB", proc.get("status", "")))
    r["rss_kb"] = int(status["VmRSS"]) if "VmRSS" in status else None
    r["hwm_kb"] = int(status["VmHWM"]) if "VmHWM" in status else None
    r["sched"] = fields(proc.get("sched", ""))

    log = (d / "servo.log").read_text() if (d / "servo.log").exists() else ""
    stopped = next((l for l in log.splitlines() if "servo stopped" in l), "")
    # Periods that had no cycle: the servo, like cyclictest, skips the deadlines it missed
    # (a stall in the sleep or in the cycle's compute). Expected cycles = time from its
    # "servo cycling" log line (realtime clock, us) to the SIGTERM, in periods.
    r["skipped"] = None
    cycling = next((l for l in log.splitlines() if "servo cycling" in l), "")
    m = re.match(r"^(\S+Z)\s", cycling)
    if m and "term_us" in proc:
        try:
            start_us = datetime.fromisoformat(m.group(1).replace("Z", "+00:00")).timestamp() * 1e6
            expected = int((int(proc["term_us"]) - start_us) // PERIOD_US)
            r["skipped"] = expected - r["samples"]
        except ValueError:
            pass
    r["link"] = fields(stopped)
    r["warnings"] = [re.sub(r"^\S+\s+", "", l).strip() for l in log.splitlines()
                     if re.match(r"^\S+\s+(WARN|ERROR)\s", l)]
    sim = (d / "sim.log").read_text() if (d / "sim.log").exists() else ""
    exiting = next((l for l in sim.splitlines() if "titan sim exiting" in l), "")
    r["sim"] = fields(exiting)
    return r


def cyclictest_run(d, maxbins):
    text = (d / "ct.out").read_text()
    bins = [0] * maxbins
    seen_bins = 0
    header = {}
    for line in text.splitlines():
        m = re.match(r"^(\d+)\s+(\d+)\s*$", line)
        if m:
            i, c = int(m.group(1)), int(m.group(2))
            if i >= maxbins:
                raise SystemExit(f"{d}/ct.out: bin {i} beyond the {maxbins} asked for")
            bins[i] += c
            seen_bins += 1
            continue
        m = re.match(r"^# ([A-Za-z ]+):\s*(.*)$", line)
        if m:
            header[m.group(1).strip()] = m.group(2).strip()
    if seen_bins == 0 or "Max Latencies" not in header:
        raise SystemExit(f"{d}/ct.out: no cyclictest histogram")
    overflows = int(header.get("Histogram Overflows", "0").split()[0])
    in_bins = sum(bins)
    n = in_bins + overflows
    total = int(header["Total"].split()[0]) if "Total" in header else None

    def pct(p):
        rank = max(1, math.ceil(p * n))
        run = 0
        for us, c in enumerate(bins):
            run += c
            if run >= rank:
                return Val(us)
        return Val(maxbins, floor=True)

    r = {
        "samples": n,
        "max": Val(int(header["Max Latencies"].split()[0])),
        # Bins are whole us (truncated): bin 1000 holds 1000.000..1000.999 us, so ">= 1000"
        # matches the servo's "late_ns > 1_000_000" (up to an exact-nanosecond tie).
        "late": sum(bins[PERIOD_US:]) + overflows,
        "overflows": overflows,
        "total_line": total,
        "in_bins": in_bins,
        "bins_printed": seen_bins,
        "min": header.get("Min Latencies"),
        "avg": header.get("Avg Latencies"),
    }
    for key, p in PERCENTILES:
        r[key] = pct(p) if n else Val(0)
    return r


def ratio(servo, ct):
    if ct.us == 0:
        return "n/a (cyclictest p99.9 is 0 µs)"
    text = f"{servo.us / ct.us:.2f}"
    if servo.floor and ct.floor:
        return f"undetermined (both ≥ {int(ct.us)} µs, past the histograms)"
    if servo.floor:
        return f"≥ {text}"
    if ct.floor:
        return f"≤ {text}"
    return text


def goal_p999(servo, ct):
    limit = 1.5 * ct.us
    if servo.floor and ct.floor:
        verdict = "UNDETERMINED (both p99.9 past the histograms)"
    elif ct.floor:  # servo is exact and below the histogram end <= ct
        verdict = "PASS"
    elif servo.floor:
        verdict = "FAIL" if servo.us > limit else "UNDETERMINED (servo p99.9 past its histogram)"
    else:
        verdict = "PASS" if servo.us <= limit else "FAIL"
    return f"{verdict}: servo {servo} µs vs 1.5 × {ct} = {limit:g} µs"


def goal_late(servo_late, ct_late):
    verdict = "PASS" if servo_late <= ct_late else "FAIL"
    return f"{verdict}: servo {servo_late} vs cyclictest {ct_late}"


def cpu_counters(path):
    """/proc/stat cpu lines -> {name: (busy, total, steal)} in ticks, and the load average."""
    cpus, load = {}, "?"
    for line in Path(path).read_text().splitlines():
        parts = line.split()
        if parts[0] == "loadavg":
            load = parts[1]
        elif parts[0].startswith("cpu"):
            v = [int(x) for x in parts[1:9]] + [0] * (8 - len(parts[1:9]))
            user, nice, system, idle, iowait, irq, softirq, steal = v
            busy = user + nice + system + irq + softirq
            cpus[parts[0]] = (busy, busy + idle + iowait + steal, steal)
    return cpus, load


def conditions(d, clk_tck, cpu):
    """Load average at the start; busy % and steal of CPU `cpu` and of all CPUs over the run."""
    try:
        c0, load = cpu_counters(d / "stat0")
        c1, _ = cpu_counters(d / "stat1")
    except (OSError, ValueError, IndexError):
        return ["?"] * 5
    out = [load]
    for name in (f"cpu{cpu}", "cpu"):
        if name not in c0 or name not in c1:
            out += ["?", "?"]
            continue
        busy, total, steal = (b - a for a, b in zip(c0[name], c1[name]))
        out.append(f"{100 * busy / total:.0f} %" if total > 0 else "?")
        out.append(f"{1000 * steal / clk_tck:.0f} ms")
    return out


def mib(kb):
    return "?" if kb is None else f"{kb / 1024:.1f} MiB ({kb} kB)"


def cpu_share(r, clk_tck):
    p = r["proc"]
    try:
        wall = (int(p["t1_us"]) - int(p["t0_us"])) / 1e6
        cpu = (int(p["ticks1"]) - int(p["ticks0"])) / clk_tck
    except (KeyError, ValueError):
        return "?"
    if wall <= 0:
        return "?"
    return f"{100 * cpu / wall:.2f} % of one core ({cpu:.2f} s CPU in {wall:.2f} s)"


POLICIES = {"0": "SCHED_OTHER", "1": "SCHED_FIFO", "2": "SCHED_RR", "3": "SCHED_BATCH", "5": "SCHED_IDLE"}


def main():
    if len(sys.argv) != 2:
        raise SystemExit(__doc__)
    work = Path(sys.argv[1])
    meta = read_kv(work / "meta")
    maxbins = int(meta["maxbins"])
    clk_tck = int(meta.get("clk_tck", "100"))
    runs = {
        "servo alone": servo_run(work / "servo-alone"),
        "cyclictest alone": cyclictest_run(work / "ct-alone", maxbins),
        "servo + hog": servo_run(work / "servo-hog"),
        "cyclictest + hog": cyclictest_run(work / "ct-hog", maxbins),
    }
    sa, ca = runs["servo alone"], runs["cyclictest alone"]
    sh, ch = runs["servo + hog"], runs["cyclictest + hog"]

    o = []
    o.append("# hmctr-servo wake-up lateness vs cyclictest")
    o.append("")
    o.append(f"- command: `{meta['cmdline']}`")
    o.append(f"- date: {meta['date']}")
    o.append(f"- kernel: {meta['kernel']}; nproc: {meta['nproc']}; "
             f"sched_rt_runtime/period: {meta.get('sched_rt', '?')} µs; "
             f"load average at start: {meta.get('loadavg', '?')}")
    o.append(f"- tree: {meta.get('git', '?')}; {meta.get('cyclictest_version', '?')}; "
             f"{meta.get('stress_version', '?')}")
    o.append(f"- each run {meta['duration']} s, one after another. servo: `config/servo.toml` "
             f"(1000 Hz, SCHED_FIFO 80, CPU 1, mlockall) talking to `hmctr-sim titan`; "
             f"cyclictest: `{meta.get('ct_cmd', '?')}`; hog: `{meta.get('hog_cmd', '?')}` "
             f"(normal priority, for the whole run)")
    o.append("")
    o.append("| run | p50 (µs) | p99 (µs) | p99.9 (µs) | max (µs) | late > 1 period | samples |")
    o.append("|---|---:|---:|---:|---:|---:|---:|")
    for name, r in runs.items():
        o.append(f"| {name} | {r['p50']} | {r['p99']} | {r['p999']} | {r['max']} | "
                 f"{r['late']} | {r['samples']} |")
    o.append("")
    o.append("Wake-up lateness: actual wake-up minus the absolute deadline (CLOCK_MONOTONIC, "
             "1 µs bins). Late > 1 period: servo `late_over_period` (late > 1000 µs); "
             f"cyclictest: samples in bins ≥ {PERIOD_US} µs plus its histogram overflows "
             f"(≥ {maxbins} µs). Percentiles marked ≥ fell past the {maxbins}-bin histogram.")
    o.append("")
    o.append("## Conditions")
    o.append("")
    o.append("| run | load avg (1 min) at start | CPU 1 busy | CPU 1 steal | all CPUs busy | all CPUs steal |")
    o.append("|---|---:|---:|---:|---:|---:|")
    for name, d in (("servo alone", "servo-alone"), ("cyclictest alone", "ct-alone"),
                    ("servo + hog", "servo-hog"), ("cyclictest + hog", "ct-hog")):
        o.append(f"| {name} | " + " | ".join(conditions(work / d, clk_tck, 1)) + " |")
    o.append("")
    o.append("From /proc/stat over each measurement: busy = user+nice+system+irq+softirq "
             "(includes the measured task and the hog); steal = time the hypervisor ran something "
             "else. The host is shared: a busy CPU 1 in an \"alone\" run means other work ran there.")
    o.append("")
    o.append("## Servo / cyclictest")
    o.append("")
    o.append(f"- p99.9 ratio, alone: {ratio(sa['p999'], ca['p999'])}")
    o.append(f"- p99.9 ratio, with hog: {ratio(sh['p999'], ch['p999'])}")
    o.append("- goal (i) servo p99.9 ≤ 1.5 × cyclictest p99.9:")
    o.append(f"  - alone: {goal_p999(sa['p999'], ca['p999'])}")
    o.append(f"  - with hog: {goal_p999(sh['p999'], ch['p999'])}")
    o.append("- goal (ii) servo late-over-period count ≤ cyclictest late-over-1000 µs count:")
    o.append(f"  - alone: {goal_late(sa['late'], ca['late'])}")
    o.append(f"  - with hog: {goal_late(sh['late'], ch['late'])}")
    o.append("")
    o.append("## Servo resources")
    o.append("")
    o.append("| run | VmRSS | VmHWM | CPU share | worst cycle compute (µs) |")
    o.append("|---|---:|---:|---:|---:|")
    for name, r in (("servo alone", sa), ("servo + hog", sh)):
        o.append(f"| {name} | {mib(r['rss_kb'])} | {mib(r['hwm_kb'])} | "
                 f"{cpu_share(r, clk_tck)} | {r['worst_cycle_us']:g} |")
    o.append("")
    o.append("VmRSS/VmHWM from /proc/PID/status 0.5 s before the end; CPU share = "
             "Δ(utime+stime) of /proc/PID/stat (all threads, "
             f"{clk_tck} ticks/s) over the wall time from the first cycle to just before SIGTERM.")
    o.append("")
    o.append("## Checks")
    o.append("")
    for name, r in (("servo alone", sa), ("servo + hog", sh)):
        s = r["sched"]
        policy = POLICIES.get(s.get("policy", ""), s.get("policy", "?"))
        link, sim = r["link"], r["sim"]
        o.append(f"- {name}: cycle thread {policy} priority {s.get('rt_priority', '?')} on CPU "
                 f"{s.get('cpu', '?')}; frames_sent={link.get('frames_sent', '?')} "
                 f"writes_dropped={link.get('writes_dropped', '?')} "
                 f"bad_frames={link.get('bad_frames', '?')}; sim setpoints_ok="
                 f"{sim.get('setpoints_ok', '?')} setpoints_dropped={sim.get('setpoints_dropped', '?')}"
                 f" bad_frames={sim.get('bad_frames', '?')}; servo warnings: {len(r['warnings'])}")
        for w in r["warnings"][:5]:
            o.append(f"  - `{w}`")
        if len(r["warnings"]) > 5:
            o.append(f"  - … and {len(r['warnings']) - 5} more")
    duration = int(meta["duration"])
    for name, r in (("servo alone", sa), ("servo + hog", sh)):
        if r["skipped"] is not None:
            o.append(f"- {name}: ≈ {max(r['skipped'], 0)} periods had no cycle (missed deadlines "
                     "skipped after a stall in the sleep or in the compute; ±2 from the clocks); worst cycle "
                     f"compute {r['worst_cycle_us']:g} µs")
    for name, r in (("cyclictest alone", ca), ("cyclictest + hog", ch)):
        o.append(f"- {name}: ≈ {max(duration * 1_000_000 // PERIOD_US - r['samples'], 0)} "
                 "periods had no sample (it too skips missed deadlines; includes its start-up)")
    for name, r in (("cyclictest alone", ca), ("cyclictest + hog", ch)):
        total = r["total_line"]
        agree = "" if total is None or total == r["in_bins"] else \
            f" (MISMATCH: '# Total' says {total}, bins sum to {r['in_bins']})"
        o.append(f"- {name}: {r['in_bins']} samples in {r['bins_printed']} bins + "
                 f"{r['overflows']} overflows; min/avg/max {r['min']}/{r['avg']}/{r['max']} µs"
                 f"{agree}")
    print("\n".join(o))


if __name__ == "__main__":
    main()
