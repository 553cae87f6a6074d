#!/usr/bin/env python3
"""Where a run's cores sat idle while work waited: from `perf sched timehist -w`, every stretch in
which a thread was runnable (woken, not yet running) on one core while another core was idle,
summed per thread name (BENCHMARKS.md, "Lockstep on two cores").

    perf sched record -o sched.data -- target/release/advswarm run exp01-peer.toml --out /tmp/o
    perf sched timehist -i sched.data -w > timehist.txt
    benches/sched_waste.py timehist.txt
"""
import bisect
import collections
import sys


def parse(path):
    """(switch-out time s, cpu, task, scheduling delay s, run time s) of each timehist line."""
    rows = []
    with open(path) as f:
        for line in f:
            p = line.split()
            if len(p) < 6:
                continue
            try:
                t, delay, run = float(p[0]), float(p[4]), float(p[5])
            except ValueError:
                continue  # headers, wakeup lines
            rows.append((t, p[1], p[2], delay / 1000, run / 1000))
    return rows


def main():
    if len(sys.argv) != 2:
        sys.exit("usage: sched_waste.py TIMEHIST_FILE")
    rows = parse(sys.argv[1])
    idle = collections.defaultdict(list)
    for t, cpu, task, _, run in rows:
        if task == "<idle>":
            idle[cpu].append((t - run, t))
    for spans in idle.values():
        spans.sort()

    def idle_within(cpu, a, b):
        spans, total = idle[cpu], 0.0
        i = bisect.bisect_left(spans, (a - 0.01, 0.0))
        while i < len(spans) and spans[i][0] < b:
            x, y = spans[i]
            total += max(0.0, min(b, y) - max(a, x))
            i += 1
        return total

    waste, times = collections.defaultdict(float), collections.Counter()
    for t, cpu, task, delay, _ in rows:
        if task == "<idle>" or delay <= 0:
            continue
        lost = sum(idle_within(c, t - delay, t) for c in idle if c != cpu)
        if lost > 1e-4:
            name = task.split("[")[0]
            waste[name] += lost
            times[name] += 1
    print(f"runnable while another core idled: {sum(waste.values()) * 1000:.0f} ms")
    for name, lost in sorted(waste.items(), key=lambda kv: -kv[1])[:10]:
        print(f"  {name:20} {lost * 1000:8.1f} ms  {times[name]} times")


if __name__ == "__main__":
    main()
