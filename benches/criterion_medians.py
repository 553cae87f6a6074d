#!/usr/bin/env python3
"""Prints the median of every criterion benchmark under target/criterion as a Markdown table
(criterion's console line shows a confidence interval of the mean; BENCHMARKS.md quotes medians).

    cargo bench --bench iteration && python3 benches/criterion_medians.py [GROUP ...]
"""
import json
import os
import sys

# criterion writes under the cargo target directory: CARGO_TARGET_DIR when set, else target/.
ROOT = os.path.join(
    os.environ.get("CARGO_TARGET_DIR")
    or os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "target"),
    "criterion",
)


def pretty(ns):
    for unit, scale in (("s", 1e9), ("ms", 1e6), ("µs", 1e3)):
        if ns >= scale:
            return f"{ns / scale:.3g} {unit}"
    return f"{ns:.3g} ns"


def main():
    groups = sys.argv[1:] or sorted(os.listdir(ROOT))
    print("| benchmark | median | median abs. dev. |")
    print("|---|---|---|")
    for group in groups:
        for dirpath, _, files in sorted(os.walk(os.path.join(ROOT, group))):
            if os.path.basename(dirpath) == "new" and "estimates.json" in files:
                with open(os.path.join(dirpath, "benchmark.json")) as f:
                    name = json.load(f)["full_id"]
                with open(os.path.join(dirpath, "estimates.json")) as f:
                    est = json.load(f)
                print(f"| {name} | {pretty(est['median']['point_estimate'])} "
                      f"| {pretty(est['median_abs_dev']['point_estimate'])} |")


if __name__ == "__main__":
    main()
