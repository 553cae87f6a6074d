"""Test of finetune.py on a tiny YOLO folder this test draws itself (no rendered data needed).

  training/.venv/bin/python training/test_finetune.py      (or training/test)

The folder: N_GOOD 640x480 frames of a textured floor with one orange box-shaped "landmark" at a
random place and size (user class 0, named in data.yaml), plus four bad images: a malformed label
line, no label file, an out-of-range coordinate, and an image file that is not an image. The
fine-tune runs a few steps on one thread through the command line (as a user runs it) and the
test checks what could go wrong: the rebuilt torch model matches ONNX Runtime (and a corrupted
weight is caught), the export has the shipped file's input/output names and shapes, the loss on
the tiny set goes down, each bad file is counted under its reason, the shipped model is left as
it was, and user errors end in a message, not a traceback. Prints 'N passed, N failed'.
"""
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
import traceback

import numpy as np
from PIL import Image

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
SHIPPED = os.path.join(os.path.dirname(HERE), "models", "landmark-detector.onnx")
N_GOOD = 16
STEPS = 40


def draw_frame(rng, w=640, h=480):
    """A tiled, noisy floor and one orange box with a dark top band; returns (rgb, YOLO row)."""
    tile = int(rng.integers(40, 90))
    yy, xx = np.mgrid[0:h, 0:w]
    check = ((yy // tile + xx // tile) % 2).astype(np.float32)
    base = rng.uniform(70, 140, 3)
    img = base[None, None] + check[..., None] * rng.uniform(-30, 30, 3)[None, None]
    img += rng.normal(0, 8, (h, w, 3))
    bw = int(rng.integers(50, 190))
    bh = int(bw * rng.uniform(0.5, 0.7))
    x0 = int(rng.integers(0, w - bw))
    y0 = int(rng.integers(h // 4, h - bh))
    colour = np.array([230, 140, 30]) * rng.uniform(0.8, 1.1)
    img[y0:y0 + bh, x0:x0 + bw] = colour
    img[y0:y0 + bh // 4, x0:x0 + bw] = colour * 0.35
    img[y0:y0 + bh, x0:x0 + bw] += rng.normal(0, 6, (bh, bw, 3))
    row = (0, (x0 + bw / 2) / w, (y0 + bh / 2) / h, bw / w, bh / h)
    return np.clip(img, 0, 255).astype(np.uint8), row


def make_folder(root, n_good=N_GOOD, seed=0):
    """A flat YOLO folder: images/, labels/, data.yaml; returns the expected skip counts."""
    rng = np.random.default_rng(seed)
    os.makedirs(os.path.join(root, "images"))
    os.makedirs(os.path.join(root, "labels"))
    with open(os.path.join(root, "data.yaml"), "w") as f:
        f.write("path: .\ntrain: images\nnames:\n  0: my-landmark\n")

    def put(stem, ext, label_text):
        rgb, row = draw_frame(rng)
        Image.fromarray(rgb).save(os.path.join(root, "images", stem + ext))
        if label_text is not None:
            with open(os.path.join(root, "labels", stem + ".txt"), "w") as f:
                f.write(label_text if isinstance(label_text, str) else label_text(row))
    for i in range(n_good):
        put(f"frame{i:03d}", ".jpg" if i % 4 == 0 else ".png", lambda r: "%d %.6f %.6f %.6f %.6f\n" % r)
    put("bad_malformed", ".png", "0 0.5 0.5 0.2\n")
    put("bad_missing", ".png", None)
    put("bad_range", ".png", "0 1.4 0.5 0.2 0.1\n")
    with open(os.path.join(root, "images", "bad_unreadable.png"), "wb") as f:
        f.write(b"this is not a png")
    with open(os.path.join(root, "labels", "bad_unreadable.txt"), "w") as f:
        f.write("0 0.5 0.5 0.1 0.1\n")
    return {"malformed label": 1, "missing label file": 1, "out-of-range coordinates": 1, "unreadable image": 1}


def sha(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def run_cli(args, timeout=300):
    return subprocess.run([sys.executable, os.path.join(HERE, "finetune.py")] + args,
                          capture_output=True, text=True, timeout=timeout)


class Ctx:
    tmp = None
    data = None
    expected_skips = None
    report = None
    cli = None
    cli_seconds = None


def setup():
    Ctx.tmp = tempfile.mkdtemp(prefix="advswarm-finetune-test-")
    Ctx.data = os.path.join(Ctx.tmp, "mine")
    Ctx.expected_skips = make_folder(Ctx.data)
    shipped_before = sha(SHIPPED)
    out = os.path.join(Ctx.tmp, "out", "mine.onnx")
    t0 = time.time()
    Ctx.cli = run_cli(["--data", Ctx.data, "--out", out, "--max-steps", str(STEPS), "--epochs", "1000", "--batch", "8",
                       "--lr", "2e-3", "--threads", "1", "--minutes", "3"])
    Ctx.cli_seconds = time.time() - t0
    print(Ctx.cli.stdout)
    if Ctx.cli.returncode != 0:
        print(Ctx.cli.stderr)
    rp = out[:-len(".onnx")] + ".finetune.json"
    Ctx.report = json.load(open(rp)) if os.path.exists(rp) else None
    Ctx.shipped_unchanged = sha(SHIPPED) == shipped_before
    Ctx.out = out


def test_cli_ran():
    assert Ctx.cli.returncode == 0, f"finetune.py exited {Ctx.cli.returncode}: {Ctx.cli.stderr[-2000:]}"
    assert Ctx.report is not None, "no report JSON"
    assert Ctx.report["training"]["steps"] == STEPS, Ctx.report["training"]["steps"]


def test_load_reproduces_ort():
    import torch
    from onnx_init import OnnxLoadError, load_detector_from_onnx, verify_against_ort
    torch.set_num_threads(1)
    m, info = load_detector_from_onnx(SHIPPED)
    assert info["convs_loaded"] == 27 and info["nc"] == 2, info
    frames = [torch.rand(1, 3, *info["input_hw"], generator=torch.Generator().manual_seed(k)) for k in range(2)]
    res = verify_against_ort(m, SHIPPED, frames)
    assert res["max_abs_diff_boxes_px"] <= res["atol_px"] and res["max_abs_diff_probs"] <= res["atol_prob"], res
    # The check must be able to fail: one slightly wrong conv weight.
    with torch.no_grad():
        m.s16[0][0].weight[0, 0, 0, 0] += 0.05
    try:
        verify_against_ort(m, SHIPPED, frames)
    except OnnxLoadError:
        pass
    else:
        raise AssertionError("a corrupted weight went unnoticed")
    # ... and the CLI ran the same check on user frames and on its export.
    for k in ("load_check", "export_check"):
        c = Ctx.report[k]
        assert c["frames"] >= 2 and c["max_abs_diff_boxes_px"] <= c["atol_px"], c


def test_export_matches_shipped_io():
    import onnxruntime as ort
    a = ort.InferenceSession(SHIPPED, providers=["CPUExecutionProvider"])
    b = ort.InferenceSession(Ctx.out, providers=["CPUExecutionProvider"])
    sig = lambda s: ([(i.name, i.shape, i.type) for i in s.get_inputs()],  # noqa: E731
                     [(o.name, o.shape, o.type) for o in s.get_outputs()])
    assert sig(a) == sig(b), (sig(a), sig(b))
    x = np.random.default_rng(0).random((1, 3, 256, 320), dtype=np.float32)
    ya, yb = a.run(None, {"images": x})[0], b.run(None, {"images": x})[0]
    assert ya.shape == yb.shape and np.isfinite(yb).all()
    assert np.abs(ya - yb).max() > 0, "the exported model is the shipped one: nothing was trained"
    meta = b.get_modelmeta().custom_metadata_map
    assert json.loads(meta["ours"]) == [80, 81] and "fine-tuned" in meta["description"], meta
    # The result can itself be fine-tuned again: it rebuilds and matches ORT like the shipped one.
    import torch
    from onnx_init import load_detector_from_onnx, verify_against_ort
    m, _ = load_detector_from_onnx(Ctx.out)
    verify_against_ort(m, Ctx.out, [torch.from_numpy(x)])


def test_loss_goes_down():
    loss = Ctx.report["loss"]["train"]
    assert loss["after"] < 0.9 * loss["before"], loss
    log = Ctx.report["training"]["log"]
    assert len(log) >= 2, log


def test_bad_files_counted():
    r = Ctx.report["data_report"]
    assert r["skipped_count"] == Ctx.expected_skips, r["skipped_count"]
    assert r["images_found"] == N_GOOD + 4 and r["images_used"] == N_GOOD, r
    assert r["class_names"] == ["my-landmark"], r["class_names"]
    assert r["boxes_used"] == {"drone": 0, "jackal-UGV": N_GOOD}, r["boxes_used"]
    assert "bad_malformed.txt:1" in r["skipped"]["malformed label"][0]
    s = Ctx.report["split"]
    assert s["train"] + s["val"] == N_GOOD and s["val"] >= 1, s
    ev = Ctx.report["evaluation_held_out"]
    for k in ("before", "after"):
        assert ev[k]["images"] == s["val"] and ev[k]["gt_per_class"]["jackal-UGV"] == s["val"], ev[k]


def test_shipped_model_untouched():
    assert Ctx.shipped_unchanged, "models/landmark-detector.onnx changed"


def test_user_errors_are_messages():
    out = os.path.join(Ctx.tmp, "err.onnx")
    cases = [
        (["--data", os.path.join(Ctx.tmp, "nope"), "--out", out], "no such folder"),
        (["--data", Ctx.data, "--out", out, "--class-map", "0=cat"], "not one of our classes"),
        (["--data", Ctx.data, "--out", out, "--class-map", "rover=jackal-UGV"], "known: my-landmark"),
        (["--data", Ctx.data, "--out", out, "--strict"], "--strict"),
        (["--data", Ctx.data, "--out", out, "--init", os.path.join(Ctx.data, "data.yaml")], "cannot load as ONNX"),
    ]
    for args, want in cases:
        p = run_cli(args, timeout=120)
        assert p.returncode == 2, (args, p.returncode, p.stderr[-1500:])
        assert "Traceback" not in p.stderr and want in p.stderr, (args, p.stderr[-1500:])
    assert not os.path.exists(out), "a failed run left an output file"


def test_ultralytics_layout():
    from yolo_data import scan
    root = os.path.join(Ctx.tmp, "ultra")
    for split, stems in (("train", range(0, 12)), ("val", range(12, 16))):
        os.makedirs(os.path.join(root, "images", split))
        os.makedirs(os.path.join(root, "labels", split))
        for i in stems:
            for sub, ext in (("images", ".jpg" if i % 4 == 0 else ".png"), ("labels", ".txt")):
                src = os.path.join(Ctx.data, sub, f"frame{i:03d}{ext}")
                shutil.copy(src, os.path.join(root, sub, split, os.path.basename(src)))
    with open(os.path.join(root, "classes.txt"), "w") as f:
        f.write("rover\ndrone\n")
    splits, _, r = scan(root, "rover=jackal-UGV,drone=80")
    assert r["layout"] == "ultralytics" and len(splits["train"]) == 12 and len(splits["val"]) == 4, r
    assert r["class_map"] == {"0 (rover)": "jackal-UGV (model 1, ours 81)", "1 (drone)": "drone (model 0, ours 80)"}, r


def test_label_and_names_parsing():
    from yolo_data import LabelError, _parse_yaml_names, read_labels
    assert _parse_yaml_names("nc: 2\nnames: [a, 'b c']\n", "d") == ["a", "b c"]
    assert _parse_yaml_names("names:\n  - a  # first\n  - b\ntrain: x\n", "d") == ["a", "b"]
    assert _parse_yaml_names("names:\n  0: x\n  1: y\n", "d") == ["x", "y"]
    p = os.path.join(Ctx.tmp, "one.txt")
    cases = {"": (0, None), "0 0.98 0.5 0.1 0.1\n": (1, None), "\n0 0.5 0.5 0.2 0.2\n\n": (1, None),
             "0 0.5 0.5 0.2 0.2 0.3 0.3": (0, "malformed label"), "0.5 0.5 0.5 0.2 0.2": (0, "malformed label"),
             "0 nan 0.5 0.1 0.1": (0, "malformed label"), "1 0.5 0.5 0.1 0.1": (0, "malformed label"),
             "0 0.5 0.5 0 0.1": (0, "out-of-range coordinates"), "0 0.5 -0.2 0.1 0.1": (0, "out-of-range coordinates")}
    for text, (n, reason) in cases.items():
        with open(p, "w") as f:
            f.write(text)
        try:
            rows, clipped = read_labels(p, n_user=1)
            assert reason is None and len(rows) == n, (text, rows)
            assert (rows[:, 1:] >= 0).all() and (rows[:, 1] + rows[:, 3] / 2 <= 1 + 1e-9).all(), (text, rows)
        except LabelError as e:
            assert e.reason == reason, (text, e.reason, str(e))


def main():
    t0 = time.time()
    setup()
    tests = [v for k, v in globals().items() if k.startswith("test_")]
    passed = failed = 0
    for t in tests:
        try:
            t()
            passed += 1
            print(f"ok   {t.__name__}")
        except Exception:
            failed += 1
            print(f"FAIL {t.__name__}")
            traceback.print_exc()
    r = Ctx.report or {}
    if r:
        lt, ev = r["loss"]["train"], r["evaluation_held_out"]
        print(f"fine-tune CLI: {Ctx.cli_seconds:.1f} s ({r['training']['steps']} steps in "
              f"{60 * r['training']['minutes']:.1f} s); train loss {lt['before']:.4f} -> {lt['after']:.4f}; "
              f"held-out landmark AP@0.5 {ev['before']['mAP50']['jackal-UGV']} -> {ev['after']['mAP50']['jackal-UGV']}")
    print(f"total {time.time() - t0:.1f} s")
    if failed == 0:
        shutil.rmtree(Ctx.tmp, ignore_errors=True)
    else:
        print(f"kept {Ctx.tmp} for a look")
    print(f"{passed} passed, {failed} failed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
