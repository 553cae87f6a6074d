#!/usr/bin/env python3
"""What a secure bus costs, for BENCHMARKS.md (uses target/release/advswarm, or
$ADVSWARM_BIN).

Exp. 1 on the oracle camera (configs/scenarios/secure-exp01.toml with its [security] mode set to
each of none, usrpwd, tls; the modes interleaved, so a busy moment of the machine hits all alike):
1. lockstep, 1000 ticks: the simulator's ticks/s (sim.stats.json) and the command's wall time;
2. realtime, 1500 ticks at 50 Hz: neighbour state latency, publish -> receipt as each agent
   measured it (agent-<robot>.stats.json), p50 and p99, median over agents and runs.
"none, one thread" is the open bus with Zenoh's runtimes on one thread, as tls runs them.
Every secure run makes its credentials (CA, certificates, passwords) itself, as `advswarm run`
does; with tls, Zenoh's runtimes run on one thread (bus/src/security/mod.rs, TLS_ZENOH_RUNTIME).

Usage: benches/security_bench.py [--repeat 5]
"""
import argparse, json, os, pathlib, statistics, subprocess, tempfile, time

ROOT = pathlib.Path(__file__).resolve().parent.parent
EXE = os.environ.get("ADVSWARM_BIN") or ROOT / "target" / "release" / "advswarm"
# "none, one thread": the open bus with Zenoh's runtimes on one thread as tls runs them, which
# tells the cost of TLS itself from that of the thread layout.
MODES = ["none", "none, one thread", "usrpwd", "tls"]
ONE_THREAD = "(app: (worker_threads: 1), acc: (handover: app), tx: (handover: app), rx: (handover: app), net: (handover: app))"


def config(mode, realtime):
    mode = mode.split(",")[0]
    text = (ROOT / "configs/scenarios/secure-exp01.toml").read_text()
    old = 'mode = "tls"               #'
    assert text.count(old) == 1
    text = text.replace(old, f'mode = "{mode}"'.ljust(27) + "#", 1)
    if realtime:
        text = text.replace('clock = "lockstep" ', 'clock = "realtime" ', 1).replace("ticks = 1000 ", "ticks = 1500 ", 1)
    return text


def run(text, tmp, name, one_thread=False):
    cfg = pathlib.Path(tmp) / f"{name}.toml"
    cfg.write_text(text)
    out = pathlib.Path(tmp) / name
    env = dict(os.environ)
    env.pop("ZENOH_RUNTIME", None)
    if one_thread:
        env["ZENOH_RUNTIME"] = ONE_THREAD
    started = time.monotonic()
    subprocess.run([str(EXE), "run", str(cfg), "--out", str(out)], check=True, stderr=subprocess.DEVNULL, env=env)
    wall = time.monotonic() - started
    return wall, json.loads((out / "summary.json").read_text())["run"]["stats"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    tps = {m: [] for m in MODES}
    walls = {m: [] for m in MODES}
    p50 = {m: [] for m in MODES}
    p99 = {m: [] for m in MODES}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat):
            for m in MODES:
                one = m.endswith("one thread")
                tag = m.replace(", ", "-").replace(" ", "-")
                wall, stats = run(config(m, False), tmp, f"ls-{tag}-{i}", one)
                tps[m].append(stats["sim"]["ticks_per_s"])
                walls[m].append(wall)
                _, stats = run(config(m, True), tmp, f"rt-{tag}-{i}", one)
                for r in ("r1", "r2"):
                    lat = stats[f"agent-{r}"]["neighbour_latency_us"]
                    p50[m].append(lat["p50"])
                    p99[m].append(lat["p99"])
    med = statistics.median
    print("| mode | lockstep ticks/s (runs) | wall s | ratio to none | state latency p50 | p99 |")
    print("|---|---:|---:|---:|---:|---:|")
    for m in MODES:
        runs = ", ".join(f"{t:.0f}" for t in tps[m])
        print(f"| {m} | {med(tps[m]):.0f} ({runs}) | {med(walls[m]):.2f} | {med(tps[m]) / med(tps['none']):.2f} "
              f"| {med(p50[m]):.0f} µs | {med(p99[m]):.0f} µs |")


if __name__ == "__main__":
    main()
