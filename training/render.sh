#!/usr/bin/env bash
# Renders the detector's data sets with the simulator's renderer (the Rust binary):
#   train (seed 1), held-out val (seed 2), PGD optimisation frames (seed 3), PGD test frames (seed 4).
# Usage: training/render.sh [OUT_DIR=/work/datasets] [TRAIN_COUNT=3200] [VAL_COUNT=600]
# Each PNG is ~0.5 MB: 3200 + 600 + 300 frames are ~2.1 GB.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${1:-/work/datasets}"
train_count="${2:-3200}"
val_count="${3:-600}"
bin="$root/target/release/advswarm"
if [ ! -x "$bin" ]; then
  (cd "$root" && cargo build --release --bin advswarm)
fi
mkdir -p "$out"
"$bin" render-dataset --out "$out/train" --count "$train_count" --seed 1
"$bin" render-dataset --out "$out/val" --count "$val_count" --seed 2
"$bin" render-dataset --out "$out/pgd-seed3" --count 100 --seed 3
"$bin" render-dataset --out "$out/pgd-seed4" --count 200 --seed 4
git -C "$root" rev-parse HEAD > "$out/renderer-commit.txt"
echo "rendered into $out (renderer commit $(cat "$out/renderer-commit.txt"))"
