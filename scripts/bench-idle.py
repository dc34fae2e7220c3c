#!/usr/bin/env python3
"""CPU per process of a running lab, from /proc (used by scripts/bench-idle.sh).

measure PID SECONDS   -> CSV "name,cpu_percent" for every descendant of PID over SECONDS
table SECONDS A B     -> a Markdown table of two such files side by side
"""
import os
import sys
import time

TICK = os.sysconf("SC_CLK_TCK")


def children(pid):
    out = []
    try:
        for task in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{task}/children") as f:
                out += [int(c) for c in f.read().split()]
    except OSError:
        pass
    return out


def descendants(pid):
    found, todo = [], [pid]
    while todo:
        p = todo.pop()
        found.append(p)
        todo += children(p)
    return found


def name(pid):
    with open(f"/proc/{pid}/cmdline", "rb") as f:
        argv = f.read().split(b"\0")
    exe = os.path.basename(argv[0].decode())
    if exe == "hmctr-sim" and len(argv) > 1:
        exe += " " + argv[1].decode()
    return exe


def ticks(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])  # utime + stime


def measure(root, seconds):
    pids = descendants(root)
    start = {p: ticks(p) for p in pids}
    time.sleep(seconds)
    for p in pids:
        try:
            used = (ticks(p) - start[p]) / TICK
            print(f"{name(p)},{100.0 * used / seconds:.1f}")
        except OSError:
            print(f"pid {p} (exited),nan")


def table(seconds, a, b):
    def read(path):
        rows = {}
        for line in open(path):
            n, v = line.strip().rsplit(",", 1)
            rows[n] = float(v)
        return rows

    on, always = read(a), read(b)
    print(f"CPU % of one core, {seconds} s idle, release build\n")
    print("| process | on demand (shipped) | pairs at 2 Hz while idle |")
    print("|---|---:|---:|")
    for n in sorted(set(on) | set(always)):
        print(f"| {n} | {on.get(n, float('nan')):.1f} | {always.get(n, float('nan')):.1f} |")
    print(f"| **whole lab** | {sum(on.values()):.1f} | {sum(always.values()):.1f} |")


if __name__ == "__main__":
    if sys.argv[1] == "measure":
        measure(int(sys.argv[2]), float(sys.argv[3]))
    else:
        table(sys.argv[2], sys.argv[3], sys.argv[4])
