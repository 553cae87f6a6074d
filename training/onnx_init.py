"""The torch Detector of model.py rebuilt from an exported ONNX file (no .pt is shipped).

export.py exports in eval mode with constant folding, so each conv-BN pair of the network is one
ONNX Conv with a bias: W' = W * g / sqrt(v + eps), b' = beta - mean * g / sqrt(v + eps). The
BN statistics are gone, so the rebuilt model keeps the folded conv weights and puts b' into a BN
that is the identity apart from its bias (gamma 1, mean 0, var 1 - eps). That model computes the
same function only while its BNs stay in eval mode, which is what fine-tuning wants anyway (a
few dozen user images give poor batch statistics): see freeze_bn.

Conv nodes are matched to modules by the scope in their node names (torch's exporter names
them `/m/<module path>/Conv`, e.g. `/m/s8/s8.0/s8.0.0/Conv`), and every weight must have the
module's shape. Anchors and strides come from the file's metadata (export.py writes them). The
result is checked against ONNX Runtime (verify_against_ort) before it is used.
"""
import json

import numpy as np
import torch
import torch.nn as nn

from model import Detector


class OnnxLoadError(Exception):
    """The ONNX file is not an export of model.py's Detector, or the rebuilt model disagrees."""


def _module_name(node):
    """'/m/s8/s8.1/a/a.0/Conv' -> 's8.1.a.0': each scope segment is the module's name relative
    to its parent, written with the parent's segment in front when the parent is a Sequential."""
    parts = node.name.strip("/").split("/")
    if len(parts) < 3 or parts[0] != "m" or not parts[-1].startswith("Conv"):
        return None
    cur, last = "", ""
    for seg in parts[1:-1]:
        if last and seg.startswith(last + "."):
            cur += seg[len(last):]
        else:
            cur = f"{cur}.{seg}" if cur else seg
        last = seg
    return cur


def load_detector_from_onnx(path):
    """Returns (Detector in eval mode, info dict). Raises OnnxLoadError with the reason."""
    import onnx
    from onnx import numpy_helper
    try:
        mp = onnx.load(path)
    except Exception as e:  # a missing or non-ONNX file: say so, not a protobuf traceback
        raise OnnxLoadError(f"{path}: cannot load as ONNX: {e}") from None
    g = mp.graph
    meta = {p.key: p.value for p in mp.metadata_props}
    if "anchors" not in meta or "stride" not in meta:
        raise OnnxLoadError(f"{path}: no anchors/stride metadata; only files written by training/export.py "
                            f"(this project's detector) can be fine-tuned here")
    bn_nodes = [n.name for n in g.node if n.op_type == "BatchNormalization"]
    if bn_nodes:
        raise OnnxLoadError(f"{path}: has BatchNormalization nodes ({bn_nodes[0]}, ...); expected the BN "
                            f"folded into the convs, as export.py writes it")
    inits = {i.name: numpy_helper.to_array(i).copy() for i in g.initializer}
    ins = [i for i in g.input if i.name not in inits]
    dims = lambda v: [d.dim_value if d.HasField("dim_value") else -1 for d in v.type.tensor_type.shape.dim]  # noqa: E731
    if len(ins) != 1 or len(g.output) < 1:
        raise OnnxLoadError(f"{path}: expected one image input and an output, got {len(ins)} inputs")
    in_shape, out_shape = dims(ins[0]), dims(g.output[0])
    if len(in_shape) != 4 or min(in_shape) <= 0 or len(out_shape) != 3 or out_shape[2] < 6:
        raise OnnxLoadError(f"{path}: input {in_shape} / output {out_shape}: expected static "
                            f"[1,3,H,W] -> [1,N,5+nc]")
    nc = out_shape[2] - 5
    input_hw = (in_shape[2], in_shape[3])
    convs = {}
    for n in g.node:
        if n.op_type != "Conv":
            continue
        name = _module_name(n)
        if name is None or name in convs:
            raise OnnxLoadError(f"{path}: Conv node {n.name!r} does not name a module of model.py")
        w = inits.get(n.input[1])
        b = inits.get(n.input[2]) if len(n.input) > 2 else None
        if w is None:
            raise OnnxLoadError(f"{path}: Conv node {n.name!r} has no constant weight")
        convs[name] = (w, b)
    try:
        channels = [int(convs[k][0].shape[0]) for k in ("stem.0.0", "stem.1.0", "s8.0.0", "s16.0.0", "s32.0.0")]
        anchors = np.array(json.loads(meta["anchors"]), np.float32).reshape(-1, 2).tolist()
        strides = tuple(json.loads(meta["stride"]))
    except (KeyError, ValueError) as e:
        raise OnnxLoadError(f"{path}: not the layout of model.py's Detector ({e})") from None
    m = Detector(nc=nc, anchors=anchors, input_hw=input_hw, channels=channels)
    if tuple(m.strides) != strides or len(anchors) != 6:
        raise OnnxLoadError(f"{path}: strides {strides} / {len(anchors)} anchors; model.py has "
                            f"{m.strides} and 6")
    modules = dict(m.named_modules())
    torch_convs = {k for k, v in modules.items() if isinstance(v, nn.Conv2d)}
    if set(convs) != torch_convs:
        miss, extra = sorted(torch_convs - set(convs)), sorted(set(convs) - torch_convs)
        raise OnnxLoadError(f"{path}: convs do not match model.py (missing {miss[:3]}, unknown {extra[:3]})")
    with torch.no_grad():
        for name, (w, b) in convs.items():
            conv = modules[name]
            if tuple(w.shape) != tuple(conv.weight.shape):
                raise OnnxLoadError(f"{path}: {name} weight {tuple(w.shape)}, model.py has {tuple(conv.weight.shape)}")
            conv.weight.copy_(torch.from_numpy(w))
            b = np.zeros(w.shape[0], np.float32) if b is None else b
            if conv.bias is not None:
                conv.bias.copy_(torch.from_numpy(b))
                continue
            parent = modules[name.rsplit(".", 1)[0]]
            bn = parent[1] if isinstance(parent, nn.Sequential) and len(parent) > 1 else None
            if not isinstance(bn, nn.BatchNorm2d):
                raise OnnxLoadError(f"{path}: {name} has no bias and no BN after it in model.py")
            bn.weight.fill_(1.0)
            bn.bias.copy_(torch.from_numpy(b))
            bn.running_mean.zero_()
            bn.running_var.fill_(1.0 - bn.eps)  # so that sqrt(var + eps) is 1
    info = {"onnx": path, "input_hw": list(input_hw), "nc": nc, "channels": channels, "anchors": anchors,
            "convs_loaded": len(convs), "input_name": ins[0].name, "output_name": g.output[0].name,
            "input_shape": in_shape, "output_shape": out_shape, "metadata": meta}
    return m.eval(), info


def freeze_bn(model):
    """BN layers to eval mode (running statistics, which for a model rebuilt from ONNX are the
    identity): call after every model.train(). Their affine parameters still train."""
    for mod in model.modules():
        if isinstance(mod, nn.BatchNorm2d):
            mod.eval()
    return model


def verify_against_ort(model, path, frames, threads=1, atol_px=1e-2, atol_prob=1e-4):
    """Runs the torch model (decode baked in) and ONNX Runtime on the frames ([1,3,H,W] in 0..1);
    returns the max abs differences, and raises OnnxLoadError when the boxes (input px) differ
    by more than atol_px or the objectness/class probabilities by more than atol_prob."""
    from evaluate import ort_session
    from export import Exported
    sess = ort_session(path, threads)
    e = Exported(model).eval()
    box = prob = score = 0.0
    for f in frames:
        with torch.no_grad():
            t = e(f).numpy()[0]
        r = sess.run(None, {sess.get_inputs()[0].name: f.numpy()})[0][0]
        box = max(box, float(np.abs(t[:, :4] - r[:, :4]).max()))
        prob = max(prob, float(np.abs(t[:, 4:] - r[:, 4:]).max()))
        score = max(score, float(np.abs(t[:, 4:5] * t[:, 5:] - r[:, 4:5] * r[:, 5:]).max()))
    res = {"frames": len(frames), "max_abs_diff_boxes_px": box, "max_abs_diff_probs": prob,
           "max_abs_diff_scores": score, "atol_px": atol_px, "atol_prob": atol_prob}
    if not (box <= atol_px and prob <= atol_prob):  # also catches NaN
        raise OnnxLoadError(f"the torch model rebuilt from {path} does not reproduce ONNX Runtime on "
                            f"{len(frames)} frames: boxes differ by up to {box:.3g} px (tolerance "
                            f"{atol_px}), probabilities by {prob:.3g} (tolerance {atol_prob})")
    return res
