#!/usr/bin/env python3
"""Network-lab benchmarks for BENCHMARKS.md (needs root; uses target/release/advswarm).

1. State-message latency between two namespace hosts through one lab router: Exp. 1 (2 robots)
   in realtime, 1500 ticks, each agent in its own namespace; p50/p99 of the neighbour latency
   (publish -> receipt, both in agent-<robot>.stats.json) against the same run on one host.
2. Lockstep ticks/s for N = 5 (configs/scenarios/five-drone-switching.toml) across hosts (two
   routers, 3 + 2 robots) against one host.

Usage: benches/netlab_bench.py [--repeat 3]
"""
import argparse, json, pathlib, statistics, subprocess, tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
EXE = ROOT / "target" / "release" / "advswarm"

TWO_HOSTS = """
[netlab]
routers = [{ name = "hub" }]
hosts = [{ name = "r1", router = "hub" }, { name = "r2", router = "hub" }]
"""
FIVE_HOSTS = """
[netlab]
routers = [{ name = "site-a" }, { name = "site-b", links = ["site-a"] }]
hosts = [{ name = "r1", router = "site-a" }, { name = "r2", router = "site-a" }, { name = "r3", router = "site-a" },
         { name = "r4", router = "site-b" }, { name = "r5", router = "site-b" }]
"""


def run(text, tmp, name):
    cfg = pathlib.Path(tmp) / f"{name}.toml"
    cfg.write_text(text)
    out = pathlib.Path(tmp) / name
    subprocess.run([str(EXE), "run", str(cfg), "--out", str(out)], check=True, stderr=subprocess.DEVNULL)
    return json.loads((out / "summary.json").read_text())["run"]["stats"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    exp01 = (ROOT / "configs/paper/exp01.toml").read_text()
    rt = exp01.replace('clock = "lockstep"', 'clock = "realtime"').replace("ticks = 1000", "ticks = 1500")
    five = (ROOT / "configs/scenarios/five-drone-switching.toml").read_text()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for label, text in [("one host", rt), ("two namespace hosts, one router", rt + TWO_HOSTS)]:
            p50s, p99s = [], []
            for i in range(args.repeat):
                stats = run(text, tmp, f"lat{i}")
                for r in ("r1", "r2"):
                    lat = stats[f"agent-{r}"]["neighbour_latency_us"]
                    p50s.append(lat["p50"]); p99s.append(lat["p99"])
            rows.append(f"| state latency, {label} | p50 {statistics.median(p50s):.0f} µs | p99 {statistics.median(p99s):.0f} µs |")
        for label, text in [("one host", five), ("5 namespace hosts, two routers", five + FIVE_HOSTS)]:
            tps = [run(text, tmp, f"ls{i}")["sim"]["ticks_per_s"] for i in range(args.repeat)]
            rows.append(f"| lockstep N = 5, {label} | {statistics.median(tps):.0f} ticks/s | (runs: {', '.join(f'{t:.0f}' for t in tps)}) |")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
