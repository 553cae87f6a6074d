"""Export a trained checkpoint to ONNX (decode baked in, YOLOv5 layout) and check it.

  python training/export.py --ckpt training/runs/main/best.pt --out models/landmark-detector.onnx \
      --check-data /work/datasets/val

Input "images" float32 [1, 3, H, W] (RGB, /255, letterboxed); output "output0" float32
[1, N, 7]: cx, cy, w, h (input px), objectness, score drone, score jackal-UGV (sigmoids; the
detection score is objectness x class score, as YOLOv5 and agent/src/perception/decode.rs).
The check runs torch and ONNX Runtime on a few letterboxed frames and prints the max abs diff.
"""
import argparse
import json
import os
import sys

import numpy as np
import torch
import torch.nn as nn

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import CLASSES, OURS, Letterbox, load_rgb, read_dataset  # noqa: E402
from evaluate import load_torch, ort_session  # noqa: E402


class Exported(nn.Module):
    def __init__(self, m):
        super().__init__()
        self.m = m

    def forward(self, images):
        return self.m(images, decode=True)


def export_onnx(m, out, opset=17, description=None, extra_meta=None):
    """Exports `m` (a Detector) with the decode baked in as `images` [1,3,H,W] -> `output0`,
    checks the file and writes the metadata the card and the fine-tuner read (names, ours,
    anchors, ...). Returns the Exported wrapper (eval mode) for comparisons."""
    import onnx
    h, w = m.input_hw
    e = Exported(m).eval()
    x = torch.zeros(1, 3, h, w)
    torch.onnx.export(e, (x,), out, input_names=["images"], output_names=["output0"],
                      opset_version=opset, do_constant_folding=True, dynamo=False)
    mp = onnx.load(out)
    onnx.checker.check_model(mp)
    meta = {"names": json.dumps({i: n for i, n in enumerate(CLASSES)}), "ours": json.dumps(OURS),
            "imgsz": json.dumps([h, w]), "layout": "yolov5", "stride": json.dumps(list(m.strides)),
            "anchors": json.dumps(m.anchors.tolist()),
            "description": description or "advswarm landmark detector (trained from scratch on simulator renders)"}
    meta.update(extra_meta or {})
    for k, v in meta.items():
        p = mp.metadata_props.add()
        p.key, p.value = k, v
    onnx.save(mp, out)
    return e


def compare_with_ort(e, sess, frames):
    """Max abs torch-vs-ORT difference over frames ([1,3,H,W] tensors): (all outputs, obj*cls)."""
    worst, worst_score = 0.0, 0.0
    for f in frames:
        with torch.no_grad():
            t = e(f).numpy()
        o = sess.run(None, {sess.get_inputs()[0].name: f.numpy()})[0]
        worst = max(worst, float(np.abs(t - o).max()))
        st, so = t[0, :, 4:5] * t[0, :, 5:], o[0, :, 4:5] * o[0, :, 5:]
        worst_score = max(worst_score, float(np.abs(st - so).max()))
    return worst, worst_score


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", required=True)
    ap.add_argument("--out", default="models/landmark-detector.onnx")
    ap.add_argument("--opset", type=int, default=17)
    ap.add_argument("--check-data", help="dataset dir whose first --check-n frames are compared")
    ap.add_argument("--check-n", type=int, default=8)
    args = ap.parse_args()
    torch.set_num_threads(2)
    m, ck = load_torch(args.ckpt)
    h, w = ck["input_hw"]
    e = export_onnx(m, args.out, args.opset)
    sess = ort_session(args.out)
    print("inputs", [(i.name, i.shape) for i in sess.get_inputs()], "outputs", [(o.name, o.shape) for o in sess.get_outputs()])
    if args.check_data:
        dmeta, items = read_dataset(args.check_data)
        lb = Letterbox(dmeta.get("width", 640), dmeta.get("height", 480), w, h)
        frames = [lb.apply_uint8(load_rgb(ip)) for ip, _ in items[:args.check_n]]
    else:
        g = torch.Generator().manual_seed(0)
        frames = [torch.rand(1, 3, h, w, generator=g) for _ in range(args.check_n)]
    worst, worst_score = compare_with_ort(e, sess, frames)
    print(f"torch vs onnxruntime on {len(frames)} frames: max abs diff {worst:.3g} (all outputs, px for boxes), "
          f"{worst_score:.3g} (scores obj*cls)")
    print(f"wrote {args.out} ({os.path.getsize(args.out)} bytes)")


if __name__ == "__main__":
    main()
