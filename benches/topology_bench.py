#!/usr/bin/env python3
"""The topology lab's scale: configs/topology/ring{10,50,100}.toml (lockstep, oracle camera,
1000 ticks), 3 runs each: the wall time of the whole `advswarm run` (start to exit, report
included) and the simulator's loop rate (run.stats.sim.ticks_per_s: ticks over the loop, the
processes' start left out), medians with min and max. Standard library only.

    cargo build --release && python3 benches/topology_bench.py [--runs R] [--sizes 10,50,100]
"""
import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BIN = os.environ.get("ADVSWARM_BIN") or os.path.join(ROOT, "target", "release", "advswarm")


def one(n, out):
    config = os.path.join(ROOT, "configs", "topology", f"ring{n}.toml")
    start = time.monotonic()
    subprocess.run([BIN, "run", config, "--out", out], check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.monotonic() - start
    with open(os.path.join(out, "summary.json")) as f:
        summary = json.load(f)
    return wall, summary["run"]["stats"]["sim"]["ticks_per_s"]


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=3)
    p.add_argument("--sizes", default="10,50,100")
    args = p.parse_args()
    rows = []
    for n in map(int, args.sizes.split(",")):
        walls, rates = [], []
        for r in range(args.runs):
            with tempfile.TemporaryDirectory() as tmp:
                wall, rate = one(n, os.path.join(tmp, "out"))
            walls.append(wall)
            rates.append(rate)
            print(json.dumps({"n": n, "run": r, "wall_s": wall, "ticks_per_s": rate}), flush=True)
        rows.append((n, walls, rates))
    print("| N | wall of 1000 ticks, s (median; min–max) | sim loop, ticks/s (median; min–max) | × real time (T_s = 35 ms) |")
    print("|---|---|---|---|")
    for n, walls, rates in rows:
        m = statistics.median(rates)
        print(
            f"| {n} | {statistics.median(walls):.1f} ({min(walls):.1f}–{max(walls):.1f}) "
            f"| {m:.0f} ({min(rates):.0f}–{max(rates):.0f}) | {m * 0.035:.2f} |"
        )


if __name__ == "__main__":
    main()
