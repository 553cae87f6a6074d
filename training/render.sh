#!/usr/bin/env bash
# Renders the detector's data sets with the simulator's renderer (the Rust binary):
#   train (seed 1), held-out val (seed 2), PGD optimisation frames (seed 3), PGD test frames (seed 4),
#   formation views (seed 5) and train-plus (train + formation, symlinked).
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
# Views as the formation experiments fly (in front of the landmark, heading along +y), then
# train-plus: the random training views and these together (symlinks), for the fine-tuning stage.
"$bin" render-dataset --out "$out/formation" --count 1600 --seed 5 --views formation
plus="$out/train-plus"
rm -rf "$plus"
mkdir -p "$plus/images" "$plus/labels"
cp "$out/train/dataset.json" "$plus/"
for set in train formation; do
  p="${set:0:1}"
  for f in "$out/$set"/images/*.png; do
    b="$(basename "$f" .png)"
    ln -s "$f" "$plus/images/$p-$b.png"
    if [ -f "$out/$set/labels/$b.txt" ]; then ln -s "$out/$set/labels/$b.txt" "$plus/labels/$p-$b.txt"; fi
  done
done
git -C "$root" rev-parse HEAD > "$out/renderer-commit.txt"
echo "rendered into $out (renderer commit $(cat "$out/renderer-commit.txt"))"
