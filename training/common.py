"""Shared pieces: the letterbox (as agent/src/perception/letterbox.rs), dataset reading, NMS, IoU.

The letterbox here is the Rust one: r = min(W/w, H/h), resized sides round(w*r), round(h*r)
(Python's round, half-to-even, as Rust's round_ties_even), centred with the odd pixel going
right/bottom (pad = (W - rw) // 2), grey 114, bilinear with half-pixel centres and no antialias
(OpenCV INTER_LINEAR), computed in float, RGB, /255, NCHW.
"""
import json
import os

import numpy as np
import torch
import torch.nn.functional as F
from PIL import Image

PAD_VALUE = 114
CLASSES = ["drone", "jackal-UGV"]
OURS = [80, 81]


class Letterbox:
    def __init__(self, image_w, image_h, input_w, input_h):
        self.image_w, self.image_h = image_w, image_h
        self.input_w, self.input_h = input_w, input_h
        self.scale = min(input_w / image_w, input_h / image_h)
        self.resized_w = min(max(round(image_w * self.scale), 1), input_w)
        self.resized_h = min(max(round(image_h * self.scale), 1), input_h)
        self.pad_left = (input_w - self.resized_w) // 2
        self.pad_top = (input_h - self.resized_h) // 2

    def apply(self, img):
        """img: float tensor [B, 3, h, w] in 0..255 (differentiable). Returns [B, 3, H, W] in 0..1."""
        x = img
        if (self.resized_h, self.resized_w) != (self.image_h, self.image_w):
            x = F.interpolate(x, size=(self.resized_h, self.resized_w), mode="bilinear",
                              align_corners=False, antialias=False)
        pr = self.input_w - self.resized_w - self.pad_left
        pb = self.input_h - self.resized_h - self.pad_top
        x = F.pad(x, (self.pad_left, pr, self.pad_top, pb), value=float(PAD_VALUE))
        return x / 255.0

    def apply_uint8(self, rgb):
        """rgb: HxWx3 uint8 numpy -> [1,3,H,W] float32 tensor in 0..1."""
        t = torch.from_numpy(np.array(rgb, copy=True)).permute(2, 0, 1)[None].float()
        return self.apply(t)

    def map_xyxy(self, b):
        """Image px -> input px (numpy [...,4])."""
        b = np.asarray(b, np.float64).copy()
        sx, sy = self.resized_w / self.image_w, self.resized_h / self.image_h
        b[..., [0, 2]] = b[..., [0, 2]] * sx + self.pad_left
        b[..., [1, 3]] = b[..., [1, 3]] * sy + self.pad_top
        return b

    def unmap_xyxy(self, b):
        """Input px -> image px, clipped to the image (as Letterbox::unmap)."""
        b = np.asarray(b, np.float64).copy()
        sx, sy = self.resized_w / self.image_w, self.resized_h / self.image_h
        b[..., [0, 2]] = ((b[..., [0, 2]] - self.pad_left) / sx).clip(0, self.image_w)
        b[..., [1, 3]] = ((b[..., [1, 3]] - self.pad_top) / sy).clip(0, self.image_h)
        return b


def read_dataset(root):
    """Returns (meta, list of (image_path, labels [n,5] class,cx,cy,w,h normalised))."""
    meta = {}
    if os.path.exists(os.path.join(root, "dataset.json")):
        with open(os.path.join(root, "dataset.json")) as f:
            meta = json.load(f)
    names = sorted(n for n in os.listdir(os.path.join(root, "images")) if n.endswith(".png"))
    items = []
    for n in names:
        stem = n[:-4]
        lp = os.path.join(root, "labels", stem + ".txt")
        rows = []
        if os.path.exists(lp):
            with open(lp) as f:
                for line in f:
                    p = line.split()
                    if len(p) >= 5:
                        rows.append([float(v) for v in p[:5]])
        items.append((os.path.join(root, "images", n), np.array(rows, np.float64).reshape(-1, 5)))
    return meta, items


def load_rgb(path):
    return np.asarray(Image.open(path).convert("RGB"))


def labels_to_xyxy(lab, w, h):
    """[n,5] normalised -> (classes [n], xyxy image px [n,4])."""
    c = lab[:, 0].astype(np.int64)
    cx, cy, bw, bh = lab[:, 1] * w, lab[:, 2] * h, lab[:, 3] * w, lab[:, 4] * h
    return c, np.stack([cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], 1)


def box_iou(a, b):
    """a [n,4], b [m,4] xyxy numpy -> [n,m]."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.clip(rb - lt, 0, None).prod(2)
    aa = (a[:, 2:] - a[:, :2]).clip(0).prod(1)
    ab = (b[:, 2:] - b[:, :2]).clip(0).prod(1)
    return inter / np.maximum(aa[:, None] + ab[None] - inter, 1e-12)


def nms(boxes, scores, iou_thr):
    order = np.argsort(-scores, kind="stable")
    keep = []
    while order.size:
        i = order[0]
        keep.append(i)
        if order.size == 1:
            break
        ious = box_iou(boxes[i:i + 1], boxes[order[1:]])[0]
        order = order[1:][ious <= iou_thr]
    return np.array(keep, np.int64)


def postprocess(out, conf_thr=0.001, iou_thr=0.45, max_det=300):
    """out: [N, 5+nc] numpy (one image, YOLOv5 layout in input px). Class-aware NMS as the
    Rust side (score = obj * best class). Returns (xyxy [k,4], score [k], class [k])."""
    obj = out[:, 4]
    cls_scores = out[:, 5:]
    c = cls_scores.argmax(1)
    s = obj * cls_scores[np.arange(len(c)), c]
    m = s > conf_thr
    xywh, s, c = out[m, :4], s[m], c[m]
    xyxy = np.concatenate([xywh[:, :2] - xywh[:, 2:] / 2, xywh[:, :2] + xywh[:, 2:] / 2], 1)
    if len(s) == 0:
        return xyxy, s, c
    # class-aware via offset, as torchvision's batched_nms
    off = c[:, None].astype(np.float64) * 4096.0
    keep = nms(xyxy + off, s, iou_thr)[:max_det]
    return xyxy[keep], s[keep], c[keep]
