"""Evaluate a checkpoint (.pt) or the exported ONNX on a held-out rendered set.

  python training/evaluate.py --model models/landmark-detector.onnx --data /work/datasets/val --json out.json

Reports mAP@0.5 per class (COCO-style 101-point interpolated precision), the median relative
box-width error |w_pred - w_true| / w_true over jackal-UGV boxes matched at IoU >= 0.5 (greedy
by score, detections with score >= --width-conf), and the ONNX Runtime latency with one
intra-op thread (median of 100 runs, 640x480 frame letterboxed as the Rust side does it).
Boxes are compared in image pixels, mapped back as Letterbox::unmap does.
"""
import argparse
import json
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import CLASSES, Letterbox, box_iou, labels_to_xyxy, load_rgb, postprocess, read_dataset  # noqa: E402


def ap101(tp, conf, n_gt):
    """COCO-style AP: precision made monotone, sampled at recall 0, 0.01, ..., 1."""
    if n_gt == 0:
        return float("nan")
    if len(tp) == 0:
        return 0.0
    order = np.argsort(-conf, kind="stable")
    tp = np.asarray(tp, np.float64)[order]
    ctp, cfp = np.cumsum(tp), np.cumsum(1 - tp)
    rec = ctp / n_gt
    prec = ctp / np.maximum(ctp + cfp, 1e-12)
    mpre = np.concatenate([[1.0], prec, [0.0]])
    mrec = np.concatenate([[0.0], rec, [1.0]])
    mpre = np.flip(np.maximum.accumulate(np.flip(mpre)))
    x = np.linspace(0, 1, 101)
    # precision at the first recall >= x (as pycocotools' searchsorted, side='left')
    idx = np.searchsorted(mrec, x, side="left")
    q = np.where(idx < len(mpre), mpre[np.minimum(idx, len(mpre) - 1)], 0.0)
    return float(q.mean())


def match(det_xyxy, det_s, gt_xyxy, thr=0.5):
    """Greedy by score (as COCO): returns tp flags per det and matched gt index (-1)."""
    order = np.argsort(-det_s, kind="stable")
    tp = np.zeros(len(det_s))
    gi = -np.ones(len(det_s), np.int64)
    if len(gt_xyxy) == 0 or len(det_s) == 0:
        return tp, gi
    iou = box_iou(det_xyxy, gt_xyxy)
    used = np.zeros(len(gt_xyxy), bool)
    for d in order:
        cand = np.where(~used & (iou[d] >= thr))[0]
        if len(cand):
            g = cand[iou[d, cand].argmax()]
            used[g] = True
            tp[d] = 1
            gi[d] = g
    return tp, gi


def evaluate_outputs(items, outputs_fn, lb, width_conf=0.25, iou_nms=0.45):
    """items: (image path, labels [n,5] in model classes); outputs_fn(path) -> [N, 5+nc].
    lb: one Letterbox for all images, or a function path -> Letterbox for sets of mixed sizes
    (users' own images, finetune.py)."""
    nc = len(CLASSES)
    lb_for = lb if callable(lb) else (lambda _ip, fixed=lb: fixed)
    tps = [[] for _ in range(nc)]
    confs = [[] for _ in range(nc)]
    ngt = [0] * nc
    werr, herr = [], []
    found, total_j = 0, 0
    for k, (ip, lab) in enumerate(items):
        out = outputs_fn(ip)
        lbi = lb_for(ip)
        xyxy, s, c = postprocess(out, conf_thr=0.001, iou_thr=iou_nms)
        xyxy = lbi.unmap_xyxy(xyxy)
        gc, gxyxy = labels_to_xyxy(lab, lbi.image_w, lbi.image_h)
        for ci in range(nc):
            g = gxyxy[gc == ci]
            ngt[ci] += len(g)
            m = c == ci
            tp, gi = match(xyxy[m], s[m], g)
            tps[ci].extend(tp.tolist())
            confs[ci].extend(s[m].tolist())
            if ci == 1:
                total_j += len(g)
                hi = s[m] >= width_conf
                tp2, gi2 = match(xyxy[m][hi], s[m][hi], g)
                d = xyxy[m][hi]
                for di in np.where(tp2 > 0)[0]:
                    gt = g[gi2[di]]
                    wt, ht = gt[2] - gt[0], gt[3] - gt[1]
                    werr.append(abs((d[di, 2] - d[di, 0]) - wt) / wt)
                    herr.append(abs((d[di, 3] - d[di, 1]) - ht) / ht)
                    found += 1
    aps = {CLASSES[ci]: ap101(np.array(tps[ci]), np.array(confs[ci]), ngt[ci]) for ci in range(nc)}
    werr = np.array(werr)
    return {
        "images": len(items),
        "gt_per_class": dict(zip(CLASSES, ngt)),
        "mAP50": aps,
        "mAP50_mean": float(np.nanmean(list(aps.values()))),
        "jackal_width_conf": width_conf,
        "jackal_recall_at_width_conf": found / max(total_j, 1),
        "jackal_median_rel_width_error": float(np.median(werr)) if len(werr) else None,
        "jackal_p90_rel_width_error": float(np.percentile(werr, 90)) if len(werr) else None,
        "jackal_median_rel_height_error": float(np.median(herr)) if len(herr) else None,
        "jackal_matched": int(len(werr)),
    }


def load_torch(path):
    from model import Detector
    ck = torch.load(path, map_location="cpu", weights_only=False)
    h, w = ck["input_hw"]
    m = Detector(nc=2, width=ck["width"], anchors=ck["anchors"], input_hw=(h, w), channels=ck.get("channels"))
    m.load_state_dict(ck["model"] if "ema" not in ck else ck["ema"])
    return m.eval(), ck


def evaluate_torch(model, data, input_w, input_h, limit=0, width_conf=0.25):
    meta, items = read_dataset(data)
    if limit:
        items = items[:limit]
    lb = Letterbox(meta.get("width", 640), meta.get("height", 480), input_w, input_h)
    model.eval()

    def fn(ip):
        with torch.no_grad():
            return model(lb.apply_uint8(load_rgb(ip)), decode=True)[0].numpy()
    return evaluate_outputs(items, fn, lb, width_conf=width_conf)


def ort_session(path, threads=1):
    import onnxruntime as ort
    o = ort.SessionOptions()
    o.intra_op_num_threads = threads
    o.inter_op_num_threads = 1
    o.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    return ort.InferenceSession(path, o, providers=["CPUExecutionProvider"])


def latency(sess, input_hw, runs=100):
    x = np.random.default_rng(0).random((1, 3, *input_hw), dtype=np.float32)
    for _ in range(10):
        sess.run(None, {"images": x})
    t = []
    for _ in range(runs):
        t0 = time.perf_counter()
        sess.run(None, {"images": x})
        t.append(time.perf_counter() - t0)
    t = np.array(t) * 1000
    return {"median_ms": float(np.median(t)), "p90_ms": float(np.percentile(t, 90)), "min_ms": float(t.min()), "runs": runs}


def cpu_name():
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", required=True, help=".onnx (evaluated with ONNX Runtime) or .pt checkpoint")
    ap.add_argument("--data", required=True)
    ap.add_argument("--json", help="write the results here")
    ap.add_argument("--limit", type=int, default=0)
    ap.add_argument("--width-conf", type=float, default=0.25)
    args = ap.parse_args()
    torch.set_num_threads(2)
    res = {"model": args.model, "data": args.data}
    if args.model.endswith(".onnx"):
        import hashlib
        sess = ort_session(args.model)
        shp = sess.get_inputs()[0].shape
        input_hw = (int(shp[2]), int(shp[3]))
        meta, items = read_dataset(args.data)
        if args.limit:
            items = items[:args.limit]
        lb = Letterbox(meta.get("width", 640), meta.get("height", 480), input_hw[1], input_hw[0])

        def fn(ip):
            return sess.run(None, {"images": lb.apply_uint8(load_rgb(ip)).numpy()})[0][0]
        res.update(evaluate_outputs(items, fn, lb, width_conf=args.width_conf))
        res["latency_1thread"] = latency(sess, input_hw)
        res["cpu"] = cpu_name()
        res["model_bytes"] = os.path.getsize(args.model)
        res["model_sha256"] = hashlib.sha256(open(args.model, "rb").read()).hexdigest()
        res["input_hw"] = list(input_hw)
    else:
        m, ck = load_torch(args.model)
        h, w = ck["input_hw"]
        res.update(evaluate_torch(m, args.data, w, h, args.limit, args.width_conf))
        res["input_hw"] = [h, w]
    print(json.dumps(res, indent=1))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(res, f, indent=1)


if __name__ == "__main__":
    main()
