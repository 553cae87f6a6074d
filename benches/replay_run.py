#!/usr/bin/env python3
"""Whole-run benchmark of `advswarm replay`: wall time and peak memory over repeated runs of a trace.

    cargo build --release && python3 benches/replay_run.py [--trace examples/traces/exp16-robot2.jsonl] [--runs 20]

Standard library only. Prints one JSON object: median and min wall time (ms), per-line time (µs),
and the largest peak resident set size (MiB) of the child processes, measured with os.wait4.
"""
import argparse
import json
import os
import statistics
import subprocess
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trace", default=os.path.join(ROOT, "examples/traces/exp16-robot2.jsonl"))
    ap.add_argument("--binary", default=os.path.join(ROOT, "target/release/advswarm"))
    ap.add_argument("--runs", type=int, default=20)
    args = ap.parse_args()
    if not os.path.exists(args.binary):
        raise SystemExit(f"{args.binary} not found: run `cargo build --release` first")
    with open(args.trace, "rb") as f:
        lines = sum(1 for line in f if line.strip())
    walls, rss = [], []
    for _ in range(args.runs):
        t0 = time.perf_counter()
        proc = subprocess.Popen([args.binary, "replay", "--trace", args.trace, "--out", os.devnull],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, status, usage = os.wait4(proc.pid, 0)
        walls.append(time.perf_counter() - t0)
        if os.waitstatus_to_exitcode(status) != 0:
            raise SystemExit(f"replay failed with status {status}")
        rss.append(usage.ru_maxrss / 1024)  # Linux reports KiB
    median = statistics.median(walls)
    print(json.dumps({"trace": os.path.relpath(args.trace, ROOT), "lines": lines, "runs": args.runs,
                      "median_ms": round(median * 1e3, 2), "min_ms": round(min(walls) * 1e3, 2),
                      "per_line_us": round(median / lines * 1e6, 2),
                      "peak_rss_mib": round(max(rss), 1)}))


if __name__ == "__main__":
    main()
