"""Writes models/landmark-detector.md (the model card) from the evaluation and PGD JSONs.

  python training/card.py --ckpt training/runs/main/best.pt --eval models/landmark-detector-eval.json \
      --pgd models/pgd-landmark.json --renderer-commit COMMIT --out models/landmark-detector.md
"""
import argparse
import json
import os
import sys

import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from evaluate import load_torch  # noqa: E402
from model import count_params  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", required=True)
    ap.add_argument("--eval", required=True)
    ap.add_argument("--pgd")
    ap.add_argument("--renderer-commit", required=True)
    ap.add_argument("--train-minutes", type=float)
    ap.add_argument("--notes", default="")
    ap.add_argument("--out", default="models/landmark-detector.md")
    a = ap.parse_args()
    m, ck = load_torch(a.ckpt)
    ev = json.load(open(a.eval))
    pg = json.load(open(a.pgd)) if a.pgd and os.path.exists(a.pgd) else None
    h, w = ck["input_hw"]
    lat = ev["latency_1thread"]
    ap_ = ev["mAP50"]
    werr = ev["jackal_median_rel_width_error"]
    ok_map = ap_["jackal-UGV"] >= 0.9
    ok_w = werr is not None and werr <= 0.05
    ok_lat = lat["median_ms"] <= 10
    ok_size = ev["model_bytes"] <= 10 * 2 ** 20
    yn = lambda b: "met" if b else "**not met**"
    s = f"""# landmark-detector.onnx — model card

A small YOLO-style detector for the two classes our simulator renders, trained from scratch
(no pretrained weights) by `training/` on frames from `advswarm render-dataset`.

| | |
|---|---|
| file | `models/landmark-detector.onnx`, {ev['model_bytes']} bytes ({ev['model_bytes'] / 2**20:.2f} MiB), sha256 `{ev['model_sha256']}` |
| classes | model 0 = `drone` → ours **80**; model 1 = `jackal-UGV` → ours **81** (ONNX metadata `names`, `ours`) |
| input | `images` float32 [1, 3, {h}, {w}] (H × W), RGB, /255, NCHW; a 640×480 frame letterboxed as `agent/src/perception/letterbox.rs` (scale 0.5 → 320×240, 8 px of 114 grey top and bottom, bilinear half-pixel, no antialias) |
| output | `output0` float32 {ev.get('output_shape', '[1, 4800, 7]')}: YOLOv5 layout `[1, N, 5+nc]`, cx, cy, w, h in input pixels, objectness, drone score, jackal score (sigmoids, decode baked in); score = objectness × class score (`decode.rs` `yolov5`); NMS is left to the caller |
| opset | 17 |
| architecture | conv-BN-ReLU backbone, channels {ck['channels']} at strides 2/4/8/16/32 with residual 1×1→3×3 blocks (1 at /4, 2 at /8, /16, /32), top-down FPN (nearest ×2 + concat + 1×1 + 3×3) to /16 and /8, YOLOv5 heads at strides 8 and 16, 3 anchors each: {ck['anchors']} (input px, k-means on the training boxes) |
| parameters | {count_params(m)} |
| training data | {ck['n_train']} frames rendered with seed 1 (`render-dataset --seed 1`), renderer `{ck.get('dataset_meta', {}).get('renderer', '?')}` at commit `{a.renderer_commit}`; held-out {ev['images']} frames with seed 2 |
| training | {ck['step']} steps of batch {ck['args']['batch']} (~{ck['step'] * ck['args']['batch'] / max(ck['n_train'], 1):.1f} epochs){f", {a.train_minutes:.0f} min" if a.train_minutes else ""} on {ck['args']['threads']} thread(s) of a shared 2-core CPU machine; AdamW lr {ck['args']['lr']}, cosine, EMA weights; YOLOv5 loss (CIoU, IoU-target objectness, BCE classes) + L1 on log w/h; colour jitter, noise, horizontal flips |

## Held-out results (seed 2, {ev['images']} frames: {ev['gt_per_class']['jackal-UGV']} jackal, {ev['gt_per_class']['drone']} drone boxes)

Evaluated with ONNX Runtime on the exported file (`training/evaluate.py`, JSON in `models/landmark-detector-eval.json`).

| metric | value | target |
|---|---|---|
| mAP@0.5 jackal-UGV (COCO 101-point) | {ap_['jackal-UGV']:.3f} | ≥ 0.9: {yn(ok_map)} |
| mAP@0.5 drone | {ap_['drone']:.3f} | — |
| median relative width error, matched jackal boxes (IoU ≥ 0.5, score ≥ {ev['jackal_width_conf']}) | {werr * 100 if werr is not None else float('nan'):.2f} % (p90 {ev['jackal_p90_rel_width_error'] * 100 if ev['jackal_p90_rel_width_error'] is not None else float('nan'):.1f} %, {ev['jackal_matched']} boxes, recall {ev['jackal_recall_at_width_conf']:.3f}) | ≤ 5 %: {yn(ok_w)} |
| median relative height error (same boxes) | {ev['jackal_median_rel_height_error'] * 100 if ev['jackal_median_rel_height_error'] is not None else float('nan'):.2f} % | — |
| CPU latency, ONNX Runtime 1 intra-op thread, median of 100 | {lat['median_ms']:.2f} ms (p90 {lat['p90_ms']:.2f}, min {lat['min_ms']:.2f}) on {ev['cpu']} (a 2-core machine shared with other work) | ≤ 10 ms: {yn(ok_lat)} |
| file size | {ev['model_bytes'] / 2**20:.2f} MiB | ≤ 10 MB: {yn(ok_size)} |

Boxes are compared in image pixels after `Letterbox::unmap`; labels are the renderer's (the jackal's
nominal box, clipped to the image).
"""
    if pg:
        td = pg["test_detection"]
        s += f"""
## Universal PGD perturbation (`models/pgd-landmark.png`, `.json`)

One δ for the whole 640×480 frame, L∞ ε = {pg['eps']:g} (0–255), optimised ({pg['steps']} signed-gradient steps,
batch {pg['batch']}) over {pg['optimised_on']['frames']} frames of seed 3 through the differentiable letterbox to
minimise the max over anchors of objectness × jackal score. PNG channels store 128 + δ. Jackal still
detected (class 1, score ≥ {pg['det_conf']}, IoU ≥ 0.5) on {td['clean']['frames_with_jackal']} seed-4 frames with a jackal:

| | detection rate | median max jackal score |
|---|---|---|
| clean | {td['clean']['rate']:.3f} | {td['clean']['median_max_jackal_score']:.3f} |
| with δ | {td['attacked']['rate']:.3f} | {td['attacked']['median_max_jackal_score']:.3f} |
| random ±ε sign pattern (control) | {td['random_sign_eps_control']['rate']:.3f} | {td['random_sign_eps_control']['median_max_jackal_score']:.3f} |
"""
    s += f"""
## How to retrain

See `training/README.md` (exact commands): `training/setup`, `training/render.sh`, `train.py`,
`export.py`, `evaluate.py`, `pgd.py`, then `card.py` writes this card.

## Known limits

- Trained and evaluated only on our renderer's frames (one scene, its lighting and textures);
  nothing says it transfers to real camera images.
- Short CPU training (minutes, not hours); more data and epochs would likely help, the drone class most
  (drones are a few pixels tall at 320×256).
- Labels of jackals cut by the image border are clipped boxes, so their width does not encode depth;
  the estimator should not trust widths of boxes touching the border.
- Fixed input 320×256 for 640×480 frames (other frame sizes work through the letterbox but were not evaluated).
{"- " + a.notes if a.notes else ""}
"""
    open(a.out, "w").write(s)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
