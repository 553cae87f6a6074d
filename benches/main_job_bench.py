#!/usr/bin/env python3
"""What the authenticated default costs the main job, for BENCHMARKS.md (uses
target/release/advswarm, or $ADVSWARM_BIN).

The main job is `advswarm reproduce` over configs/paper (scripts/experiment: rendered frames, the
learned detector, over peer links where the bus allows them). This runs a slice of it, the same
experiments and seeds, on copies of configs/paper with `[security] mode` set to each of:
- none  — the open bus, over peer links (what the main job was before the bus was
          authenticated by default);
- usrpwd — the default: passwords and access control, through the router (an authenticated bus
          refuses peer links);
- tls   — mutual TLS, passwords and access control, through the router, Zenoh on one thread.
The modes are interleaved in every round, so a busy moment of the machine hits all alike; each
figure is reproduce's own wall time ("N runs in X s").

Usage: benches/main_job_bench.py [--repeat 3] [--only 1,8] [--seeds 1] [--jobs 2]
"""
import argparse, os, pathlib, re, shutil, statistics, subprocess, tempfile

ROOT = pathlib.Path(__file__).resolve().parent.parent
EXE = os.environ.get("ADVSWARM_BIN") or ROOT / "target" / "release" / "advswarm"
MODES = ["none", "usrpwd", "tls"]
DEFAULT = 'mode = "usrpwd"            #'


def configs(tmp, mode):
    """configs/paper with every file's [security] mode set to `mode`."""
    dst = pathlib.Path(tmp) / f"paper-{mode}"
    dst.mkdir()
    for f in (ROOT / "configs/paper").iterdir():
        if f.suffix == ".toml":
            text = f.read_text()
            assert text.count(DEFAULT) == 1, f
            text = text.replace(DEFAULT, f'mode = "{mode}"'.ljust(27) + "#", 1)
            (dst / f.name).write_text(text)
        elif f.suffix == ".csv":
            shutil.copy(f, dst / f.name)
    return dst


def reproduce(cfgs, out, args):
    cmd = [str(EXE), "reproduce", "--seeds", str(args.seeds), "--only", args.only, "--jobs", str(args.jobs),
           "--configs", str(cfgs), "--out", str(out), "--network-mode", "peer"]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{p.stderr[-2000:]}")
    m = re.search(r"\((\d+) runs in ([0-9.]+) s, (\d+) failed\)", p.stderr)
    if not m or m.group(3) != "0":
        raise SystemExit(f"no clean summary line:\n{p.stderr[-2000:]}")
    return float(m.group(2))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--only", default="1,8")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    walls = {m: [] for m in MODES}
    with tempfile.TemporaryDirectory() as tmp:
        dirs = {m: configs(tmp, m) for m in MODES}
        for r in range(args.repeat):
            for m in MODES:
                w = reproduce(dirs[m], pathlib.Path(tmp) / f"out-{m}-{r}", args)
                walls[m].append(w)
                print(f"round {r + 1}: {m}: {w:.1f} s", flush=True)
    base = statistics.median(walls["none"])
    print(f"\n--only {args.only} --seeds {args.seeds} --jobs {args.jobs}, {args.repeat} rounds")
    print("| bus | wall, median (runs) | vs open |\n|---|---:|---:|")
    for m in MODES:
        med = statistics.median(walls[m])
        runs = ", ".join(f"{w:.1f}" for w in walls[m])
        print(f"| {m} | {med:.1f} s ({runs}) | {med / base:.2f} |")


if __name__ == "__main__":
    main()
