"""Train the detector from scratch on a rendered dataset (YOLO labels), resumable.

  python training/train.py --data /work/datasets/train --val /work/datasets/val --out training/runs/main

The schedule (cosine LR, warm-up) runs on the larger of step progress and wall-clock progress
(--minutes), so a run always ends on time; a killed run resumes from OUT/last.pt.
"""
import argparse
import json
import math
import os
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import Letterbox, read_dataset, load_rgb, labels_to_xyxy  # noqa: E402
from model import Detector, count_params  # noqa: E402


def cache_dataset(root, input_w, input_h):
    """Letterboxed uint8 images [n,3,H,W] (memmap in ROOT/cache_WxH.npy) and boxes in input px."""
    meta, items = read_dataset(root)
    w, h = meta.get("width", 640), meta.get("height", 480)
    lb = Letterbox(w, h, input_w, input_h)
    path = os.path.join(root, f"cache_{input_w}x{input_h}.npy")
    n = len(items)
    done = path + ".done"
    if not os.path.exists(done):
        arr = np.lib.format.open_memmap(path, mode="w+", dtype=np.uint8, shape=(n, 3, input_h, input_w))
        t0 = time.time()
        for i, (ip, _) in enumerate(items):
            x = lb.apply_uint8(load_rgb(ip))[0] * 255.0
            arr[i] = x.round().clamp(0, 255).to(torch.uint8).numpy()
            if i % 1000 == 0:
                print(f"cache {root}: {i}/{n} {time.time() - t0:.0f}s", flush=True)
        arr.flush()
        del arr
        open(done, "w").write("ok")
    arr = np.load(path, mmap_mode="r")
    targets = []
    for _, lab in items:
        c, xyxy = labels_to_xyxy(lab, w, h)
        b = lb.map_xyxy(xyxy)
        targets.append(np.concatenate([c[:, None].astype(np.float64), b], 1).astype(np.float32))
    return arr, targets, lb, meta


def kmeans_anchors(targets, k=6, iters=50, seed=0):
    wh = np.concatenate([t[:, 3:5] - t[:, 1:3] for t in targets if len(t)], 0)
    wh = wh[(wh > 1).all(1)]
    rng = np.random.default_rng(seed)
    cent = wh[rng.choice(len(wh), k, replace=False)]
    for _ in range(iters):
        # 1 - IoU of co-centred boxes
        inter = np.minimum(wh[:, None], cent[None]).prod(2)
        iou = inter / (wh.prod(1)[:, None] + cent.prod(1)[None] - inter)
        a = iou.argmax(1)
        for j in range(k):
            if (a == j).any():
                cent[j] = np.median(wh[a == j], 0)
    cent = cent[np.argsort(cent.prod(1))]
    return cent.round(1).tolist()


def augment(imgs, tgts, rng):
    """imgs uint8 numpy [B,3,H,W] -> float tensor 0..1; photometric jitter, noise, h-flip."""
    x = torch.from_numpy(np.ascontiguousarray(imgs)).float() / 255.0
    B, _, H, W = x.shape
    out_t = []
    gain = torch.from_numpy(rng.uniform(0.65, 1.35, (B, 1, 1, 1))).float()
    cgain = torch.from_numpy(rng.uniform(0.88, 1.12, (B, 3, 1, 1))).float()
    contrast = torch.from_numpy(rng.uniform(0.7, 1.3, (B, 1, 1, 1))).float()
    mean = x.mean((1, 2, 3), keepdim=True)
    x = ((x - mean) * contrast + mean) * gain * cgain
    sat = torch.from_numpy(rng.uniform(0.5, 1.5, (B, 1, 1, 1))).float()
    grey = x.mean(1, keepdim=True)
    x = grey + (x - grey) * sat
    sigma = torch.from_numpy(rng.uniform(0, 0.03, (B, 1, 1, 1)) * (rng.random((B, 1, 1, 1)) < 0.7)).float()
    x = x + torch.randn_like(x) * sigma
    flip = rng.random(B) < 0.5
    for i in range(B):
        t = tgts[i].copy()
        if flip[i]:
            x[i] = x[i].flip(-1)
            x0 = W - t[:, 3]
            x1 = W - t[:, 1]
            t[:, 1], t[:, 3] = x0, x1
        out_t.append(t)
    return x.clamp(0, 1), out_t


def bbox_ciou(b1, b2, eps=1e-7):
    """b1, b2: [n,4] cx,cy,w,h -> CIoU [n]."""
    b1x1, b1x2 = b1[:, 0] - b1[:, 2] / 2, b1[:, 0] + b1[:, 2] / 2
    b1y1, b1y2 = b1[:, 1] - b1[:, 3] / 2, b1[:, 1] + b1[:, 3] / 2
    b2x1, b2x2 = b2[:, 0] - b2[:, 2] / 2, b2[:, 0] + b2[:, 2] / 2
    b2y1, b2y2 = b2[:, 1] - b2[:, 3] / 2, b2[:, 1] + b2[:, 3] / 2
    inter = (torch.min(b1x2, b2x2) - torch.max(b1x1, b2x1)).clamp(0) * \
            (torch.min(b1y2, b2y2) - torch.max(b1y1, b2y1)).clamp(0)
    w1, h1, w2, h2 = b1[:, 2], b1[:, 3] + eps, b2[:, 2], b2[:, 3] + eps
    union = w1 * h1 + w2 * h2 - inter + eps
    iou = inter / union
    cw = torch.max(b1x2, b2x2) - torch.min(b1x1, b2x1)
    ch = torch.max(b1y2, b2y2) - torch.min(b1y1, b2y1)
    c2 = cw ** 2 + ch ** 2 + eps
    rho2 = ((b2[:, 0] - b1[:, 0]) ** 2 + (b2[:, 1] - b1[:, 1]) ** 2)
    v = (4 / math.pi ** 2) * (torch.atan(w2 / h2) - torch.atan(w1 / h1)) ** 2
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps))
    return iou - (rho2 / c2 + v * alpha)


class YoloLoss:
    """YOLOv5's loss: anchors matched by w/h ratio < 4, the centre cell and its two nearest
    neighbours positive, CIoU box loss, objectness target = IoU, BCE class loss; plus an L1
    on log width/height of positives, since the box width encodes depth."""

    def __init__(self, model, anchor_t=4.0, w_box=0.05, w_obj=1.0, w_cls=0.3, w_log=0.5):
        self.m = model
        self.anchor_t = anchor_t
        self.w_box, self.w_obj, self.w_cls, self.w_log = w_box, w_obj, w_cls, w_log
        self.balance = [4.0, 1.0]
        self.bce = nn.BCEWithLogitsLoss()

    def __call__(self, preds, tgts):
        dev = preds[0].device
        # targets: [M, 6] image, class, cx, cy, w, h in input px
        rows = []
        for i, t in enumerate(tgts):
            if len(t):
                tt = torch.from_numpy(t)
                cxcywh = torch.stack([(tt[:, 1] + tt[:, 3]) / 2, (tt[:, 2] + tt[:, 4]) / 2,
                                      tt[:, 3] - tt[:, 1], tt[:, 4] - tt[:, 2]], 1)
                rows.append(torch.cat([torch.full((len(t), 1), float(i)), tt[:, :1], cxcywh], 1))
        T = torch.cat(rows, 0).to(dev) if rows else torch.zeros(0, 6, device=dev)
        lbox = torch.zeros((), device=dev)
        lobj = torch.zeros((), device=dev)
        lcls = torch.zeros((), device=dev)
        llog = torch.zeros((), device=dev)
        npos = 0
        for li, p in enumerate(preds):
            B, na, H, W, no = p.shape
            s = self.m.strides[li]
            anchors = self.m.anchors[li]  # [na,2] input px
            tobj = torch.zeros(B, na, H, W, device=dev)
            if len(T):
                g = T[:, 2:6] / s  # grid units
                ag = anchors / s
                r = g[None, :, 2:4] / ag[:, None]  # [na, M, 2]
                ok = torch.max(r, 1 / r).max(2)[0] < self.anchor_t  # [na, M]
                ai, ti = ok.nonzero(as_tuple=True)
                gxy = g[ti, :2]
                gxi = torch.tensor([W, H], device=dev) - gxy
                j, k = ((gxy % 1 < 0.5) & (gxy > 1)).T
                l, m = ((gxi % 1 < 0.5) & (gxi > 1)).T
                sel = torch.stack([torch.ones_like(j), j, k, l, m])
                off = torch.tensor([[0, 0], [1, 0], [0, 1], [-1, 0], [0, -1]], device=dev).float() * 0.5
                ai5 = ai.repeat(5, 1)[sel]
                ti5 = ti.repeat(5, 1)[sel]
                offs = (torch.zeros_like(gxy)[None] + off[:, None])[sel]
                gxy5 = g[ti5, :2]
                gij = (gxy5 - offs).long()
                gi = gij[:, 0].clamp(0, W - 1)
                gj = gij[:, 1].clamp(0, H - 1)
                b = T[ti5, 0].long()
                c = T[ti5, 1].long()
                ps = p[b, ai5, gj, gi]
                if len(ps):
                    pxy = ps[:, :2].sigmoid() * 2 - 0.5
                    pwh = (ps[:, 2:4].sigmoid() * 2) ** 2 * ag[ai5]
                    pbox = torch.cat([pxy, pwh], 1)
                    tbox = torch.cat([gxy5 - gij.float(), g[ti5, 2:4]], 1)
                    iou = bbox_ciou(pbox, tbox)
                    lbox = lbox + (1 - iou).mean()
                    llog = llog + (torch.log(pwh + 1e-6) - torch.log(tbox[:, 2:4])).abs().mean()
                    tobj[b, ai5, gj, gi] = iou.detach().clamp(0).to(tobj.dtype)
                    tc = torch.zeros(len(ps), self.m.nc, device=dev)
                    tc[torch.arange(len(ps)), c] = 1.0
                    lcls = lcls + self.bce(ps[:, 5:], tc)
                    npos += len(ps)
            lobj = lobj + self.bce(p[..., 4], tobj) * self.balance[li]
        bs = preds[0].shape[0]
        loss = (self.w_box * lbox + self.w_obj * lobj + self.w_cls * lcls + self.w_log * llog) * bs
        return loss, torch.stack([lbox, lobj, lcls, llog]).detach()


class EMA:
    def __init__(self, model, decay=0.9995, tau=1000):
        import copy
        self.ema = copy.deepcopy(model).eval()
        for p in self.ema.parameters():
            p.requires_grad_(False)
        self.decay, self.tau, self.updates = decay, tau, 0

    def update(self, model):
        self.updates += 1
        d = self.decay * (1 - math.exp(-self.updates / self.tau))
        with torch.no_grad():
            msd = model.state_dict()
            for k, v in self.ema.state_dict().items():
                if v.dtype.is_floating_point:
                    v.mul_(d).add_(msd[k].detach(), alpha=1 - d)
                else:
                    v.copy_(msd[k])


def make_optimizer(model, lr, wd):
    """AdamW, weight decay on the conv weights only (not on BN affine parameters or biases)."""
    decay, no_decay = [], []
    for name, p in model.named_parameters():
        if p.requires_grad:
            (no_decay if p.ndim <= 1 else decay).append(p)
    return torch.optim.AdamW([{"params": decay, "weight_decay": wd},
                              {"params": no_decay, "weight_decay": 0.0}], lr=lr, betas=(0.9, 0.999))


def lr_at(base_lr, step, warm, prog):
    """Linear warm-up over `warm` steps, then cosine from base_lr to 5 % of it over progress 0..1."""
    return base_lr * (step / warm if step < warm else 0.5 * (1 + math.cos(math.pi * prog)) * 0.95 + 0.05)


def train_step(model, opt, ema, loss_fn, x, t):
    """One optimiser step on an augmented batch (x, targets); returns the loss parts
    [box, obj, cls, logwh]. Shared by train.py and finetune.py so both train the same way."""
    preds = model(x)
    loss, parts = loss_fn(preds, t)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
    opt.step()
    ema.update(model)
    return parts


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True, help="training dataset dir (images/, labels/, dataset.json)")
    ap.add_argument("--val", help="held-out dataset dir, evaluated at the end")
    ap.add_argument("--out", default="training/runs/main")
    ap.add_argument("--input-w", type=int, default=320)
    ap.add_argument("--input-h", type=int, default=256)
    ap.add_argument("--width", type=int, default=8, help="channel width multiplier of the model (channels w x 1, 2, 4, 8, 16)")
    ap.add_argument("--channels", help="channels at strides 2,4,8,16,32, e.g. 8,16,32,64,128 (overrides --width)")
    ap.add_argument("--epochs", type=float, default=30)
    ap.add_argument("--minutes", type=float, default=30, help="wall-clock budget; the LR schedule ends by then")
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--lr", type=float, default=3e-3)
    ap.add_argument("--wd", type=float, default=5e-4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--max-steps", type=int, default=0, help="stop after this many steps (smoke tests)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    os.makedirs(args.out, exist_ok=True)

    imgs, tgts, lb, meta = cache_dataset(args.data, args.input_w, args.input_h)
    n = len(tgts)
    last = os.path.join(args.out, "last.pt")
    ck = torch.load(last, map_location="cpu", weights_only=False) if os.path.exists(last) else None
    anchors = ck["anchors"] if ck else kmeans_anchors(tgts)
    print("anchors", anchors, flush=True)
    channels = [int(v) for v in args.channels.split(",")] if args.channels else None
    model = Detector(nc=2, width=args.width, anchors=anchors, input_hw=(args.input_h, args.input_w), channels=channels)
    print("params", count_params(model), flush=True)
    opt = make_optimizer(model, args.lr, args.wd)
    ema = EMA(model)
    steps_per_epoch = max(n // args.batch, 1)
    total = int(args.epochs * steps_per_epoch)
    step, elapsed_prev = 0, 0.0
    rng = np.random.default_rng(args.seed)
    if ck:
        model.load_state_dict(ck["model"])
        ema.ema.load_state_dict(ck["ema"])
        ema.updates = ck["ema_updates"]
        opt.load_state_dict(ck["opt"])
        step, elapsed_prev = ck["step"], ck["elapsed"]
        rng = np.random.default_rng(args.seed + step)
        print(f"resumed at step {step}, {elapsed_prev / 60:.1f} min", flush=True)
    loss_fn = YoloLoss(model)
    budget = args.minutes * 60
    t_start = time.time()
    warm = min(100, total // 10)

    def save(path):
        torch.save({"model": model.state_dict(), "ema": ema.ema.state_dict(), "ema_updates": ema.updates,
                    "opt": opt.state_dict(), "step": step, "elapsed": elapsed_prev + time.time() - t_start,
                    "anchors": anchors, "width": args.width, "channels": model.channels, "input_hw": [args.input_h, args.input_w],
                    "args": vars(args), "dataset_meta": meta, "n_train": n}, path + ".tmp")
        os.replace(path + ".tmp", path)

    model.train()
    log = open(os.path.join(args.out, "train.log"), "a")
    perm = rng.permutation(n)
    pi = 0
    last_save = time.time()
    smooth = None
    while True:
        elapsed = elapsed_prev + time.time() - t_start
        prog = max(step / max(total, 1), elapsed / budget)
        if prog >= 1 or (args.max_steps and step >= args.max_steps):
            break
        lr = lr_at(args.lr, step, warm, prog)
        for g in opt.param_groups:
            g["lr"] = lr
        if pi + args.batch > n:
            perm, pi = rng.permutation(n), 0
        idx = np.sort(perm[pi:pi + args.batch])
        pi += args.batch
        x, t = augment(imgs[idx], [tgts[i] for i in idx], rng)
        parts = train_step(model, opt, ema, loss_fn, x, t).numpy()
        step += 1
        smooth = parts if smooth is None else 0.95 * smooth + 0.05 * parts
        if step % 20 == 0:
            msg = (f"step {step}/{total} ep {step / steps_per_epoch:.2f} prog {prog:.3f} lr {lr:.5f} "
                   f"box {smooth[0]:.4f} obj {smooth[1]:.4f} cls {smooth[2]:.4f} logwh {smooth[3]:.4f} "
                   f"{(time.time() - t_start) / 60:.1f}min")
            print(msg, flush=True)
            log.write(msg + "\n")
            log.flush()
        if time.time() - last_save > 120:
            save(last)
            last_save = time.time()
    save(last)
    final = {"model": ema.ema.state_dict(), "anchors": anchors, "width": args.width, "channels": model.channels,
             "input_hw": [args.input_h, args.input_w], "step": step, "args": vars(args),
             "dataset_meta": meta, "n_train": n}
    torch.save(final, os.path.join(args.out, "best.pt"))
    print(f"done: {step} steps, saved {os.path.join(args.out, 'best.pt')}", flush=True)
    if args.val:
        import evaluate
        res = evaluate.evaluate_torch(ema.ema, args.val, args.input_w, args.input_h)
        print(json.dumps(res, indent=1))
        with open(os.path.join(args.out, "val.json"), "w") as f:
            json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
