#!/usr/bin/env bash
# Whole-run timings of Exp. 1 for BENCHMARKS.md ("Renderer engines"): configs/paper/exp01.toml as
# shipped (raster, client mode) and the same file with one field changed, each run back to back.
# Prints per run: wall time, the simulator's render time (sim.stats.json) and robot 2's
# ground-truth formation RMS (report.md).
#
#   benches/exp1_engines.sh raster-client raster-peer raycast-client oracle-client oracle-client
#
# Names: raster-client, raster-peer, raycast-client, oracle-client, oracle-peer, and
# raster-client-socket, raster-peer-socket (`[network] shared_memory = false`: frames through the
# socket, as before shared memory). Needs a release
# build (cargo build --release) and the project's .venv (scripts/python-env) for the detector.
# ADVSWARM_BIN=/path/to/advswarm runs another build (an older commit's, to compare in one window).
set -euo pipefail
cd "$(dirname "$0")/.."
bin=target/release/advswarm
[ -n "${CARGO_TARGET_DIR:-}" ] && bin="$CARGO_TARGET_DIR/release/advswarm"
bin="${ADVSWARM_BIN:-$bin}"
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
base=configs/paper/exp01.toml
peer='s/^mode = "client" /mode = "peer"   /'
raycast='s/^engine = "raster"  /engine = "raycast" /'
oracle='s/^source = "detector"  /source = "oracle"    /'
socket='s/^# shared_memory = false /shared_memory = false   /'
i=0
for name in "$@"; do
    case "$name" in
        raster-client) edits=() ;;
        raster-peer) edits=(-e "$peer") ;;
        raster-client-socket) edits=(-e "$socket") ;;
        raster-peer-socket) edits=(-e "$peer" -e "$socket") ;;
        raycast-client) edits=(-e "$raycast") ;;
        oracle-client) edits=(-e "$oracle") ;;
        oracle-peer) edits=(-e "$oracle" -e "$peer") ;;
        *) echo "unknown run $name" >&2; exit 2 ;;
    esac
    i=$((i + 1))
    config="$work/$name.toml"
    if [ "${#edits[@]}" -eq 0 ]; then cp "$base" "$config"; else sed "${edits[@]}" "$base" > "$config"; fi
    out="$work/out-$i"
    start=$(date +%s.%N)
    "$bin" run "$config" --out "$out" > /dev/null 2>&1
    end=$(date +%s.%N)
    python3 - "$name" "$start" "$end" "$out" <<'PY'
import json, sys
name, start, end, out = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
render = json.load(open(f"{out}/sim.stats.json")).get("render_s") or 0.0
rms = next(l.split("|")[8].strip() for l in open(f"{out}/report.md") if l.startswith("| r2 "))
print(f"{name:15} wall {end - start:6.2f} s  render {render:6.2f} s  r2 truth RMS {rms} m")
PY
done
