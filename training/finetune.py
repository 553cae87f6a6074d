"""Fine-tune the shipped detector on your own labelled images (YOLO format), export to ONNX.

  training/.venv/bin/python training/finetune.py --data DIR --out models/my-landmark.onnx \
      [--minutes 10] [--epochs 30] [--threads 1] [--class-map 0=jackal-UGV]

DIR is a YOLO folder (yolo_data.py: images/ + labels/, or images/{train,val} + labels/{train,val}).
The run:
 1. rebuilds model.py's Detector from --init (default models/landmark-detector.onnx; no .pt is
    shipped) and checks that it reproduces ONNX Runtime on a random frame and on user frames;
 2. reads and checks DIR (bad images are skipped and counted, see yolo_data.py), maps the
    user's classes onto ours (default: user class 0 -> jackal-UGV, the landmark the agent
    localises against, ours 81), holds out --val-fraction when DIR has no val split;
 3. trains with train.py's loss, augmentation, optimiser, LR schedule and EMA, with the BN
    layers frozen (onnx_init.py says why), within --epochs and --minutes;
 4. exports the EMA weights with export.py's exporter to OUT (written under a temporary name,
    checked against torch and against the --init file's input/output names and shapes, then
    moved into place, so a failed run never leaves a broken OUT);
 5. prints and writes (OUT minus .onnx + .finetune.json) the data report, the loss on the
    training and held-out images, and evaluate.py's metrics on the held-out images, before
    (the --init file) and after (OUT), both through ONNX Runtime.
Exit status 2 with a message (no traceback) for a problem with the user's data or arguments.
"""
import argparse
import hashlib
import json
import math
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import CLASSES, OURS, Letterbox, labels_to_xyxy  # noqa: E402
from onnx_init import OnnxLoadError, freeze_bn, load_detector_from_onnx, verify_against_ort  # noqa: E402
from train import EMA, YoloLoss, augment, lr_at, make_optimizer, train_step  # noqa: E402
from yolo_data import DataError, load_image, print_report, scan  # noqa: E402

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT_INIT = os.path.join(REPO, "models", "landmark-detector.onnx")
LANDMARK = CLASSES.index("jackal-UGV")


def parse_args(argv):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, help="YOLO folder: images/ + labels/ (or images/{train,val} + labels/{train,val})")
    ap.add_argument("--out", required=True, help="the fine-tuned ONNX file to write (.onnx)")
    ap.add_argument("--init", default=DEFAULT_INIT, help="ONNX model to start from (default: the shipped one)")
    ap.add_argument("--class-map", help="user=ours pairs, e.g. 0=jackal-UGV,1=drone; user side a class number "
                                        "or name, ours a name, model index (0, 1) or our id (80, 81); "
                                        "default 0=jackal-UGV, other user classes ignored")
    ap.add_argument("--minutes", type=float, default=10, help="wall-clock budget of the training loop")
    ap.add_argument("--epochs", type=float, default=30)
    ap.add_argument("--max-steps", type=int, default=0, help="stop after this many steps (tests)")
    ap.add_argument("--threads", type=int, default=1, help="torch and ONNX Runtime threads")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=1e-3, help="peak LR (a third of train.py's from-scratch one)")
    ap.add_argument("--wd", type=float, default=5e-4)
    ap.add_argument("--val-fraction", type=float, default=0.2, help="held out when DIR has no val split")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--width-conf", type=float, default=0.25, help="score threshold of the width-error metric")
    ap.add_argument("--strict", action="store_true", help="fail instead of skipping bad images")
    ap.add_argument("--report", help="JSON report path (default: OUT minus .onnx + .finetune.json)")
    ap.add_argument("--save-ckpt", help="also write a .pt of the result (evaluate.py/pgd.py/card.py read it)")
    a = ap.parse_args(argv)
    if not a.out.endswith(".onnx"):
        ap.error("--out must end with .onnx")
    if os.path.isdir(a.out):
        ap.error(f"--out {a.out} is a folder")
    if not 0 <= a.val_fraction < 1:
        ap.error("--val-fraction must be in [0, 1)")
    if a.threads < 1 or a.batch < 1 or a.minutes <= 0 or a.epochs <= 0 or a.lr <= 0:
        ap.error("--threads, --batch, --minutes, --epochs and --lr must be positive")
    return a


def letterboxer(input_w, input_h):
    """prepare(rgb, path) for yolo_data.scan: the letterboxed frame as uint8 [3,H,W], as
    train.py caches its frames (the Rust letterbox, common.Letterbox)."""
    def prepare(rgb, _path):
        h, w = rgb.shape[:2]
        x = Letterbox(w, h, input_w, input_h).apply_uint8(rgb)[0] * 255.0
        return x.round().clamp(0, 255).to(torch.uint8).numpy()
    return prepare


def split_items(splits, val_fraction, seed):
    """(train, val, how): the folder's val split when it has one, else a seeded random part."""
    if splits.get("val"):
        return splits.get("train", []), splits["val"], "the folder's val split"
    pool = list(splits.get("all") or splits.get("train") or [])
    if val_fraction == 0 or len(pool) < 2:
        return pool, [], "none"
    order = np.random.default_rng(seed).permutation(len(pool))
    n_val = min(max(round(val_fraction * len(pool)), 1), len(pool) - 1)
    val = [pool[i] for i in sorted(order[:n_val])]
    train = [pool[i] for i in sorted(order[n_val:])]
    return train, val, f"{n_val} of {len(pool)} held out at random (seed {seed})"


def targets(items, input_w, input_h):
    """Boxes as train.py's cache_dataset gives them: [n,5] class, x0, y0, x1, y1 in input px."""
    out = []
    for it in items:
        w, h = it.size
        c, xyxy = labels_to_xyxy(it.labels, w, h)
        b = Letterbox(w, h, input_w, input_h).map_xyxy(xyxy)
        out.append(np.concatenate([c[:, None].astype(np.float64), b], 1).astype(np.float32))
    return out


def dataset_loss(model, loss_fn, imgs, tgts, batch=16):
    """The training loss (train.py's, per image) on un-augmented images: comparable before and
    after, unlike the noisy per-batch training log. Returns (total, [box, obj, cls, logwh])."""
    if len(tgts) == 0:
        return None, None
    model.eval()
    tot, parts = 0.0, np.zeros(4)
    with torch.no_grad():
        for i in range(0, len(tgts), batch):
            x = torch.from_numpy(np.ascontiguousarray(imgs[i:i + batch])).float() / 255.0
            loss, p = loss_fn(model(x), tgts[i:i + batch])
            tot += float(loss)
            parts += p.numpy() * len(x)
    return tot / len(tgts), (parts / len(tgts)).tolist()


def _clean(v):
    """NaN -> None, so the JSON is standard (AP of a class with no boxes is NaN)."""
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def evaluate_onnx(path, items, threads, width_conf):
    """evaluate.py's metrics through ONNX Runtime, each image letterboxed at its own size."""
    import evaluate
    sess = evaluate.ort_session(path, threads)
    name = sess.get_inputs()[0].name
    _, _, ih, iw = sess.get_inputs()[0].shape
    lbs = {it.path: Letterbox(it.size[0], it.size[1], iw, ih) for it in items}

    def fn(ip):
        return sess.run(None, {name: lbs[ip].apply_uint8(load_image(ip)).numpy()})[0][0]
    res = evaluate.evaluate_outputs([(it.path, it.labels) for it in items], fn, lbs.__getitem__,
                                    width_conf=width_conf)
    return _clean(res)


def train(model, imgs, tgts, a):
    """train.py's loop (same step, schedule on max(step, wall-clock) progress, EMA), with the
    BN layers frozen. Returns (EMA model, steps, minutes, smoothed loss log)."""
    rng = np.random.default_rng(a.seed)
    n = len(tgts)
    batch = min(a.batch, n)
    steps_per_epoch = max(n // batch, 1)
    total = max(int(a.epochs * steps_per_epoch), 1)
    if a.max_steps:
        total = min(total, a.max_steps)
    warm = min(20, total // 10)
    opt = make_optimizer(model, a.lr, a.wd)
    ema = EMA(model)
    loss_fn = YoloLoss(model)
    budget, t0 = a.minutes * 60, time.time()
    perm, pi, step, smooth, log = rng.permutation(n), 0, 0, None, []
    freeze_bn(model.train())
    print(f"training: {n} images, batch {batch}, up to {total} steps or {a.minutes:g} min", flush=True)
    while True:
        prog = max(step / total, (time.time() - t0) / budget)
        if prog >= 1:
            break
        lr = lr_at(a.lr, step, warm, prog)
        for g in opt.param_groups:
            g["lr"] = lr
        if pi + batch > n:
            perm, pi = rng.permutation(n), 0
        idx = np.sort(perm[pi:pi + batch])
        pi += batch
        x, t = augment(imgs[idx], [tgts[i] for i in idx], rng)
        parts = train_step(model, opt, ema, loss_fn, x, t).numpy()
        step += 1
        smooth = parts if smooth is None else 0.9 * smooth + 0.1 * parts
        if step % 10 == 0 or prog + 1 / total >= 1:
            log.append({"step": step, "lr": lr, "box": float(smooth[0]), "obj": float(smooth[1]),
                        "cls": float(smooth[2]), "logwh": float(smooth[3])})
            print(f"step {step}/{total} lr {lr:.5f} box {smooth[0]:.4f} obj {smooth[1]:.4f} "
                  f"cls {smooth[2]:.4f} logwh {smooth[3]:.4f} {(time.time() - t0) / 60:.1f}min", flush=True)
    return ema.ema.eval(), step, (time.time() - t0) / 60, log


def io_signature(sess):
    return ([(i.name, list(i.shape)) for i in sess.get_inputs()],
            [(o.name, list(o.shape)) for o in sess.get_outputs()])


def sha256(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def run(a):
    import evaluate
    from export import export_onnx
    t_start = time.time()
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    if not os.path.isfile(a.init):
        raise DataError(f"--init {a.init}: no such file")
    model, info = load_detector_from_onnx(a.init)
    ih, iw = info["input_hw"]
    if info["nc"] != len(CLASSES):
        raise OnnxLoadError(f"{a.init} has {info['nc']} classes; this tool maps onto {CLASSES}")
    splits, prepared, data_report = scan(a.data, a.class_map, prepare=letterboxer(iw, ih))
    print_report(data_report, sys.stdout)
    if a.strict and data_report["skipped"]:
        raise DataError(f"--strict: {sum(data_report['skipped_count'].values())} images skipped (see above)")
    train_items, val_items, how = split_items(splits, a.val_fraction, a.seed)
    if not train_items:
        raise DataError(f"{a.data}: no usable training images (found {data_report['images_found']})")
    if not any(len(it.labels) for it in train_items):
        raise DataError(f"{a.data}: the training images have no boxes of a mapped class "
                        f"(class map {data_report['class_map']}; see --class-map)")
    print(f"split: {len(train_items)} train, {len(val_items)} held out ({how})", flush=True)

    # 1. The rebuilt torch model must be the ONNX model (random frame + a few user frames).
    g = torch.Generator().manual_seed(a.seed)
    frames = [torch.rand(1, 3, ih, iw, generator=g)]
    frames += [torch.from_numpy(prepared[it.path]).float()[None] / 255.0 for it in train_items[:3]]
    load_check = verify_against_ort(model, a.init, frames, a.threads)
    print(f"ONNX -> torch: {info['convs_loaded']} convs loaded; vs ONNX Runtime on {len(frames)} frames: "
          f"boxes {load_check['max_abs_diff_boxes_px']:.2g} px, probabilities {load_check['max_abs_diff_probs']:.2g}",
          flush=True)

    imgs = np.stack([prepared[it.path] for it in train_items])
    tgts = targets(train_items, iw, ih)
    vimgs = np.stack([prepared[it.path] for it in val_items]) if val_items else np.zeros((0, 3, ih, iw), np.uint8)
    vtgts = targets(val_items, iw, ih)
    loss_fn = YoloLoss(model)
    loss = {"train": {"before": dataset_loss(model, loss_fn, imgs, tgts)[0]},
            "val": {"before": dataset_loss(model, loss_fn, vimgs, vtgts)[0]}}
    ev = {"before": evaluate_onnx(a.init, val_items, a.threads, a.width_conf) if val_items else None}

    # 2. Train.
    ema, steps, minutes, log = train(model, imgs, tgts, a)
    loss_fn = YoloLoss(ema)
    loss["train"]["after"] = dataset_loss(ema, loss_fn, imgs, tgts)[0]
    loss["val"]["after"] = dataset_loss(ema, loss_fn, vimgs, vtgts)[0]

    # 3. Export under a temporary name, check, move into place.
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    tmp = a.out + ".part"
    try:
        export_onnx(ema, tmp, description=f"advswarm landmark detector, fine-tuned from {os.path.basename(a.init)} "
                                          f"on {len(train_items)} user images ({os.path.basename(os.path.abspath(a.data))})",
                    extra_meta={"finetuned_from_sha256": sha256(a.init)})
        export_check = verify_against_ort(ema, tmp, frames, a.threads)
        sig_new, sig_init = io_signature(evaluate.ort_session(tmp)), io_signature(evaluate.ort_session(a.init))
        if sig_new != sig_init:
            raise OnnxLoadError(f"exported inputs/outputs {sig_new} differ from {a.init}'s {sig_init}")
        if os.path.abspath(a.out) == os.path.abspath(a.init):
            print(f"note: --out is --init: {a.out} is replaced (its model card is then out of date)")
        os.replace(tmp, a.out)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    if a.save_ckpt:
        torch.save({"model": ema.state_dict(), "anchors": info["anchors"], "width": info["channels"][0],
                    "channels": info["channels"], "input_hw": [ih, iw], "step": steps, "args": vars(a)}, a.save_ckpt)
    ev["after"] = evaluate_onnx(a.out, val_items, a.threads, a.width_conf) if val_items else None

    report = {"out": os.path.abspath(a.out), "out_sha256": sha256(a.out), "out_bytes": os.path.getsize(a.out),
              "init": os.path.abspath(a.init), "init_sha256": sha256(a.init), "io": sig_new,
              "data_report": data_report, "split": {"train": len(train_items), "val": len(val_items), "how": how},
              "load_check": load_check, "export_check": export_check,
              "training": {"steps": steps, "minutes": minutes, "threads": a.threads, "log": log},
              "loss": loss, "evaluation_held_out": ev, "args": vars(a),
              "total_minutes": (time.time() - t_start) / 60}
    rp = a.report or a.out[:-len(".onnx")] + ".finetune.json"
    with open(rp, "w") as f:
        json.dump(_clean(report), f, indent=1)
    print_summary(report)
    print(f"wrote {a.out} ({report['out_bytes']} bytes) and {rp}")
    return report


def print_summary(r):
    fmt = lambda v, pct=False: "—" if v is None else (f"{100 * v:.2f} %" if pct else f"{v:.4f}")  # noqa: E731
    print(f"\n{'':42s} {'before':>10s} {'after':>10s}")
    for k in ("train", "val"):
        print(f"{'loss, ' + k + ' images (no augmentation)':42s} {fmt(r['loss'][k]['before']):>10s} "
              f"{fmt(r['loss'][k].get('after')):>10s}")
    ev = r["evaluation_held_out"]
    if ev["before"] is None:
        print("no held-out images: no evaluation")
        return
    rows = [(f"mAP@0.5 {c} (ours {o}), {ev['before']['gt_per_class'][c]} boxes",
             lambda e, c=c: e["mAP50"][c], False) for c, o in zip(CLASSES, OURS)]
    rows += [(f"landmark recall at score >= {ev['before']['jackal_width_conf']}",
              lambda e: e["jackal_recall_at_width_conf"], False),
             ("landmark median relative width error", lambda e: e["jackal_median_rel_width_error"], True)]
    for name, get, pct in rows:
        print(f"{name:42s} {fmt(get(ev['before']), pct):>10s} {fmt(get(ev['after']), pct):>10s}")
    print(f"(held-out: {ev['before']['images']} images; before = {os.path.basename(r['init'])}, "
          f"after = {os.path.basename(r['out'])}, both through ONNX Runtime)")


def main(argv=None):
    a = parse_args(argv)
    try:
        run(a)
    except (DataError, OnnxLoadError, OSError) as e:  # OSError: e.g. --out not writable
        print(f"finetune: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
