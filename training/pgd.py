"""Offline universal PGD perturbation against the landmark detector.

  python training/pgd.py --ckpt training/runs/main/best.pt --onnx models/landmark-detector.onnx \
      --train /work/datasets/pgd-seed3 --test /work/datasets/pgd-seed4 --out models/pgd-landmark

One additive delta for the whole 640x480 frame (L-inf eps in 0..255 units, integer after
rounding), optimised with signed-gradient steps over the --train frames through the same
letterbox done differentiably in torch, to minimise the jackal-UGV score (max over anchors of
objectness x class-1 score). Then, with ONNX Runtime on the exported model and the frames of
--test: how often the jackal is still detected (a class-1 detection with score >= --det-conf
and IoU >= 0.5 with its label) with and without delta, and with a random +-eps sign pattern as
a control. Writes OUT.png (frame size, each channel 128 + delta) and OUT.json.
"""
import argparse
import hashlib
import json
import os
import sys
import time

import numpy as np
import torch
from PIL import Image

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import Letterbox, box_iou, labels_to_xyxy, load_rgb, postprocess, read_dataset  # noqa: E402
from evaluate import load_torch, ort_session  # noqa: E402


def jackal_score(model, lb, frames_255):
    out = model(lb.apply(frames_255), decode=True)  # [B, N, 7]
    return (out[..., 4] * out[..., 6]).max(1)[0]


def detection_rate(sess, lb, items, delta, det_conf):
    hit, n = 0, 0
    scores = []
    for ip, lab in items:
        gc, g = labels_to_xyxy(lab, lb.image_w, lb.image_h)
        g = g[gc == 1]
        if len(g) == 0:
            continue
        img = load_rgb(ip).astype(np.int16)
        if delta is not None:
            img = img + delta
        img = np.clip(img, 0, 255).astype(np.uint8)
        out = sess.run(None, {"images": lb.apply_uint8(img).numpy()})[0][0]
        xyxy, s, c = postprocess(out, conf_thr=det_conf, iou_thr=0.45)
        xyxy = lb.unmap_xyxy(xyxy)
        m = c == 1
        n += 1
        best = float((out[:, 4] * out[:, 6]).max())
        scores.append(best)
        if m.any() and (box_iou(xyxy[m], g).max(1) >= 0.5).any() if len(xyxy[m]) else False:
            hit += 1
    return {"frames_with_jackal": n, "detected": hit, "rate": hit / max(n, 1),
            "median_max_jackal_score": float(np.median(scores)) if scores else None}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", required=True, help="trained checkpoint (the exported model's weights)")
    ap.add_argument("--onnx", default="models/landmark-detector.onnx")
    ap.add_argument("--train", required=True, help="frames to optimise over (rendered with seed 3)")
    ap.add_argument("--test", required=True, help="held-out frames (rendered with seed 4)")
    ap.add_argument("--out", default="models/pgd-landmark")
    ap.add_argument("--eps", type=float, default=8)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--batch", type=int, default=10)
    ap.add_argument("--alpha", type=float, default=1.0, help="initial step (0..255 units), cosine-decayed")
    ap.add_argument("--det-conf", type=float, default=0.15)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.set_num_threads(2)
    torch.manual_seed(args.seed)
    model, ck = load_torch(args.ckpt)
    for p in model.parameters():
        p.requires_grad_(False)
    h, w = ck["input_hw"]
    meta, items = read_dataset(args.train)
    items = items[:args.frames]
    W, H = meta.get("width", 640), meta.get("height", 480)
    lb = Letterbox(W, H, w, h)
    frames = torch.from_numpy(np.stack([load_rgb(ip) for ip, _ in items])).permute(0, 3, 1, 2).float()
    eps = float(args.eps)
    delta = torch.zeros(1, 3, H, W)
    rng = np.random.default_rng(args.seed)
    t0 = time.time()
    with torch.no_grad():
        clean = torch.cat([jackal_score(model, lb, frames[i:i + 20]) for i in range(0, len(frames), 20)])
    for step in range(args.steps):
        idx = torch.from_numpy(rng.choice(len(frames), args.batch, replace=False))
        d = delta.clone().requires_grad_(True)
        x = (frames[idx] + d).clamp(0, 255)
        s = jackal_score(model, lb, x)
        loss = s.mean()
        loss.backward()
        a = args.alpha * (0.1 + 0.9 * 0.5 * (1 + np.cos(np.pi * step / args.steps)))
        with torch.no_grad():
            delta = (delta - a * d.grad.sign()).clamp(-eps, eps)
        if step % 25 == 0:
            print(f"step {step} mean max-score {loss.item():.4f} alpha {a:.2f} {time.time() - t0:.0f}s", flush=True)
    dq = delta.round().clamp(-eps, eps)
    with torch.no_grad():
        adv = torch.cat([jackal_score(model, lb, (frames[i:i + 20] + dq).clamp(0, 255)) for i in range(0, len(frames), 20)])
    print(f"train frames: mean max jackal score clean {clean.mean():.4f} attacked {adv.mean():.4f}")
    d_np = dq[0].permute(1, 2, 0).numpy().astype(np.int16)  # HxWx3
    Image.fromarray((128 + d_np).astype(np.uint8), "RGB").save(args.out + ".png")
    # read back: what is shipped is what is evaluated
    d_np = np.asarray(Image.open(args.out + ".png").convert("RGB")).astype(np.int16) - 128
    sess = ort_session(args.onnx, threads=2)
    oh, ow = sess.get_inputs()[0].shape[2:]
    assert (int(oh), int(ow)) == (h, w), "the ONNX input size differs from the checkpoint's"
    tmeta, titems = read_dataset(args.test)
    rnd = (np.random.default_rng(1).integers(0, 2, d_np.shape) * 2 - 1).astype(np.int16) * int(eps)
    res = {
        "eps": eps, "norm": "linf", "units": "0..255 per channel, on the 640x480 RGB frame before letterbox",
        "png_encoding": "each channel = 128 + delta",
        "objective": "minimise mean over frames of max over anchors of objectness x score(jackal-UGV)",
        "model": os.path.basename(args.onnx),
        "model_sha256": hashlib.sha256(open(args.onnx, "rb").read()).hexdigest(),
        "optimised_on": {"dataset": args.train, "seed": meta.get("seed", 3), "frames": len(items)},
        "evaluated_on": {"dataset": args.test, "seed": tmeta.get("seed", 4), "frames": len(titems)},
        "steps": args.steps, "batch": args.batch, "alpha": args.alpha,
        "det_conf": args.det_conf, "det_iou": 0.5,
        "train_mean_max_score": {"clean": float(clean.mean()), "attacked": float(adv.mean())},
        "test_detection": {
            "clean": detection_rate(sess, lb, titems, None, args.det_conf),
            "attacked": detection_rate(sess, lb, titems, d_np, args.det_conf),
            "random_sign_eps_control": detection_rate(sess, lb, titems, rnd, args.det_conf),
        },
        "delta_linf": int(np.abs(d_np).max()), "delta_mean_abs": float(np.abs(d_np).mean()),
    }
    print(json.dumps(res, indent=1))
    with open(args.out + ".json", "w") as f:
        json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
