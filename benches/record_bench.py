#!/usr/bin/env python3
"""What the flight recorder costs, for BENCHMARKS.md (uses target/release/advswarm, or
$ADVSWARM_BIN).

Exp. 1 (configs/paper/exp01.toml, lockstep, 1000 ticks) on the oracle camera and on the learned
detector (two rendered 640x480 cameras, every frame recorded), each without and with --record,
interleaved so that a busy moment of the machine hits all alike. Per variant: the median wall
time of the whole command; with --record, the file's size and recorder.stats.json (messages,
payload bytes, the writer thread's CPU time: its throughput is messages and payload MB over
that CPU time).

Usage: benches/record_bench.py [--repeat 3] [--perception oracle detector]
"""
import argparse, json, os, pathlib, statistics, subprocess, tempfile, time

ROOT = pathlib.Path(__file__).resolve().parent.parent
EXE = os.environ.get("ADVSWARM_BIN") or ROOT / "target" / "release" / "advswarm"


def config(perception):
    text = (ROOT / "configs/paper/exp01.toml").read_text()
    if perception == "oracle":
        text = text.replace('source = "detector"', 'source = "oracle"', 1)
    return text


def run(text, tmp, name, record):
    cfg = pathlib.Path(tmp) / f"{name}.toml"
    cfg.write_text(text)
    out = pathlib.Path(tmp) / name
    args = [str(EXE), "run", str(cfg), "--out", str(out)] + (["--record"] if record else [])
    started = time.monotonic()
    subprocess.run(args, check=True, stderr=subprocess.DEVNULL, cwd=ROOT)
    wall = time.monotonic() - started
    stats = None
    if record:
        stats = json.loads((out / "recorder.stats.json").read_text())
        stats["file_bytes"] = (out / "run.mcap").stat().st_size
    return wall, stats


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--perception", nargs="+", default=["oracle", "detector"],
                    choices=["oracle", "detector"])
    args = ap.parse_args()
    walls = {}
    recs = {}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeat):
            for perception in args.perception:
                for record in [False, True]:
                    wall, stats = run(config(perception), tmp, f"{perception}-{record}", record)
                    walls.setdefault((perception, record), []).append(wall)
                    if stats:
                        recs.setdefault(perception, []).append(stats)
                    print(f"round {r + 1}: {perception:8} record={record!s:5} {wall:6.2f} s", flush=True)
    print()
    print("| Exp. 1 (1000 ticks) | wall, no recorder | wall, --record | overhead | file | per 1000 ticks | messages | writer CPU | writer: messages/s | writer: MB/s |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for perception in args.perception:
        a = statistics.median(walls[(perception, False)])
        b = statistics.median(walls[(perception, True)])
        s = recs[perception]
        ticks = 1000
        size = statistics.median(x["file_bytes"] for x in s)
        msgs = statistics.median(x["messages"] for x in s)
        rate = statistics.median(x["messages"] / x["cpu_s"] for x in s)
        mbs = statistics.median(x["payload_bytes"] / x["cpu_s"] / 1e6 for x in s)
        cpu = statistics.median(x["cpu_s"] for x in s)
        print(f"| {perception} | {a:.2f} s | {b:.2f} s | {100 * (b / a - 1):+.1f} % | {size / 1e6:.1f} MB | {size / 1e6 / ticks * 1000:.1f} MB | {msgs:.0f} | {cpu:.2f} s | {rate:,.0f} | {mbs:.0f} |")
    print()
    print("per round (s):", {f"{k[0]}{' rec' if k[1] else ''}": [round(w, 2) for w in v] for k, v in walls.items()})


if __name__ == "__main__":
    main()
