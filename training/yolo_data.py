"""Reading a user's labelled images in YOLO format, for finetune.py.

Accepted layouts (the first that fits wins):

  DIR/images/{train,val}/*.jpg|jpeg|png + DIR/labels/{train,val}/<stem>.txt   (Ultralytics)
  DIR/{train,valid,val}/images/*  + DIR/{train,valid,val}/labels/<stem>.txt   (Roboflow export)
  DIR/images/*                    + DIR/labels/<stem>.txt                       (flat)

A label file has one line per box, `class cx cy w h`, the centre and size normalised by the
image's width and height. An empty label file marks an image with nothing in it (a negative);
a missing one is skipped and reported, because an unlabelled image may well show the landmark
and training on it as a negative would teach the model to miss it. Class names come from
DIR/data.yaml (`names:`) or DIR/classes.txt (one a line), when there; they are only used to
name classes in messages and in --class-map.

User-data problems never raise out of here as tracebacks: a problem with the folder as a whole
is a DataError with a message for the user; a problem with one image or label file skips that
image and is counted, by reason, in the scan report (an image is skipped whole rather than one
bad line dropped, since a dropped box would turn a real landmark into a negative).
"""
import os
import re

import numpy as np
from PIL import Image, ImageOps

from common import CLASSES, OURS

IMAGE_EXTS = (".jpg", ".jpeg", ".png")
# Slack on the [0, 1] range: label tools write rounded values such as 1.0000001.
EPS = 1e-6

# Skip reasons, as the report names them.
MISSING = "missing label file"
MALFORMED = "malformed label"
OUT_OF_RANGE = "out-of-range coordinates"
UNREADABLE = "unreadable image"
DUPLICATE = "duplicate image stem"


class DataError(Exception):
    """The folder as a whole cannot be used; the message says why and what was expected."""


class LabelError(Exception):
    def __init__(self, reason, msg):
        super().__init__(msg)
        self.reason = reason


def _dir(*p):
    d = os.path.join(*p)
    return d if os.path.isdir(d) else None


def find_splits(root):
    """Returns (layout name, {split: (images dir, labels dir)}); splits are 'train', 'val'
    or, for the flat layout, 'all' (finetune.py then holds out a part itself)."""
    if not os.path.isdir(root):
        raise DataError(f"{root}: no such folder")
    im, lab = _dir(root, "images"), _dir(root, "labels")
    if im and lab:
        sub = {s: (os.path.join(im, s), os.path.join(lab, s)) for s in ("train", "val")
               if _dir(im, s) and _dir(lab, s)}
        if sub:
            return "ultralytics", sub
        if _dir(im, "train") or _dir(im, "val"):
            raise DataError(f"{root}: images/train or images/val found but not the matching "
                            f"labels/train, labels/val")
        return "flat", {"all": (im, lab)}
    rf = {}
    for s, name in (("train", "train"), ("val", "valid"), ("val", "val")):
        if s not in rf and _dir(root, name, "images") and _dir(root, name, "labels"):
            rf[s] = (os.path.join(root, name, "images"), os.path.join(root, name, "labels"))
    if rf:
        return "roboflow", rf
    if im and not lab:
        raise DataError(f"{root}: images/ found but no labels/ beside it (one <stem>.txt per image)")
    raise DataError(f"{root}: expected images/ and labels/ (YOLO format: images/NAME.jpg with "
                    f"labels/NAME.txt), or images/{{train,val}} and labels/{{train,val}}")


def _parse_yaml_names(text, path):
    """The `names:` of a data.yaml, in its three common spellings: `names: [a, b]`,
    a block list (`- a`) or a block mapping (`0: a`). A tiny parser, so that the env needs no
    YAML package; anything else is a DataError, not a guess."""
    lines = text.splitlines()
    for i, line in enumerate(lines):
        m = re.match(r"^names\s*:\s*(.*?)\s*(#.*)?$", line)
        if not m:
            continue
        rest = m.group(1)
        unq = lambda s: s.strip().strip("'\"")  # noqa: E731
        if rest.startswith("["):
            if not rest.endswith("]"):
                raise DataError(f"{path}: names: [...] must be on one line")
            return [unq(s) for s in rest[1:-1].split(",") if unq(s)]
        if rest.startswith("{"):
            if not rest.endswith("}"):
                raise DataError(f"{path}: names: {{...}} must be on one line")
            pairs = [p.split(":", 1) for p in rest[1:-1].split(",") if p.strip()]
            return _names_from_pairs(pairs, path)
        if rest:
            raise DataError(f"{path}: cannot read `names: {rest}`")
        items, pairs = [], []
        for sub in lines[i + 1:]:
            if not sub.strip() or sub.strip().startswith("#"):
                continue
            if not sub[:1].isspace() and not sub.startswith("-"):
                break
            s = re.sub(r"\s+#.*$", "", sub.strip())
            if s.startswith("-"):
                items.append(unq(s[1:]))
            elif ":" in s:
                pairs.append(s.split(":", 1))
            else:
                raise DataError(f"{path}: cannot read the names line {s!r}")
        if items and pairs:
            raise DataError(f"{path}: names mixes a list and a mapping")
        return items if items else _names_from_pairs(pairs, path)
    return None


def _names_from_pairs(pairs, path):
    try:
        d = {int(k.strip()): v.strip().strip("'\"") for k, v in pairs}
    except ValueError:
        raise DataError(f"{path}: names mapping keys must be class numbers 0, 1, ...") from None
    if sorted(d) != list(range(len(d))):
        raise DataError(f"{path}: names mapping must number classes 0..{len(d) - 1}, got {sorted(d)}")
    return [d[k] for k in range(len(d))]


def read_class_names(root):
    """User class names (index = class number) from data.yaml/data.yml or classes.txt, or None."""
    for n in ("data.yaml", "data.yml"):
        p = os.path.join(root, n)
        if os.path.isfile(p):
            with open(p, encoding="utf-8", errors="replace") as f:
                names = _parse_yaml_names(f.read(), p)
            if names is not None:
                return names
    p = os.path.join(root, "classes.txt")
    if os.path.isfile(p):
        with open(p, encoding="utf-8", errors="replace") as f:
            return [line.strip() for line in f if line.strip()]
    return None


def _model_class(tok):
    """Our side of a --class-map pair: a model index (0, 1), our id (80, 81) or a name."""
    if tok in CLASSES:
        return CLASSES.index(tok)
    if tok.isdigit():
        v = int(tok)
        if v < len(CLASSES):
            return v
        if v in OURS:
            return OURS.index(v)
    raise DataError(f"--class-map: {tok!r} is not one of our classes: "
                    + ", ".join(f"{n} (model {i}, ours {o})" for i, (n, o) in enumerate(zip(CLASSES, OURS))))


def parse_class_map(spec, user_names):
    """'user=ours,...' -> {user class index: model class index}. The user side is a class
    number or a name from data.yaml/classes.txt. Default: user class 0 is our landmark
    (jackal-UGV, ours 81: the class the agent's localization uses), other user classes ignored."""
    if not spec:
        return {0: CLASSES.index("jackal-UGV")}
    out = {}
    for pair in spec.split(","):
        if "=" not in pair:
            raise DataError(f"--class-map: {pair!r} is not user=ours (e.g. 0=jackal-UGV,1=drone)")
        u, o = (s.strip() for s in pair.split("=", 1))
        if u.isdigit():
            ui = int(u)
        elif user_names and u in user_names:
            ui = user_names.index(u)
        else:
            known = f" (known: {', '.join(user_names)})" if user_names else " (no data.yaml or classes.txt names)"
            raise DataError(f"--class-map: user class {u!r} is neither a number nor a class name{known}")
        if ui in out:
            raise DataError(f"--class-map: user class {u} is mapped twice")
        out[ui] = _model_class(o)
    return out


def read_labels(path, n_user=None):
    """[n,5] class cx cy w h (user classes) and the number of boxes clipped to the image.
    Raises LabelError(reason, 'file:line: what') on the first bad line."""
    rows, clipped = [], 0
    try:
        with open(path, encoding="utf-8") as f:
            lines = f.read().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise LabelError(MALFORMED, f"{path}: cannot read: {e}") from None
    for ln, line in enumerate(lines, 1):
        p = line.split()
        if not p:
            continue
        where = f"{path}:{ln}"
        if len(p) != 5:
            extra = " (segmentation polygons are not supported)" if len(p) > 5 else ""
            raise LabelError(MALFORMED, f"{where}: expected 5 fields `class cx cy w h`, got {len(p)}{extra}")
        try:
            v = [float(s) for s in p]
        except ValueError:
            raise LabelError(MALFORMED, f"{where}: not numbers: {line.strip()!r}") from None
        if not all(np.isfinite(v)):
            raise LabelError(MALFORMED, f"{where}: non-finite value in {line.strip()!r}")
        c = v[0]
        if c < 0 or c != int(c):
            raise LabelError(MALFORMED, f"{where}: class {p[0]!r} is not a class number 0, 1, ...")
        if n_user is not None and c >= n_user:
            raise LabelError(MALFORMED, f"{where}: class {int(c)} but only {n_user} class names are given")
        cx, cy, w, h = v[1:]
        if not all(-EPS <= x <= 1 + EPS for x in (cx, cy, w, h)) or w <= 0 or h <= 0:
            raise LabelError(OUT_OF_RANGE, f"{where}: cx cy w h must be in [0, 1] (normalised by the image "
                                           f"size) with w, h > 0, got {cx:g} {cy:g} {w:g} {h:g}")
        x0, x1 = np.clip([cx - w / 2, cx + w / 2], 0, 1)
        y0, y1 = np.clip([cy - h / 2, cy + h / 2], 0, 1)
        if x1 - x0 <= EPS or y1 - y0 <= EPS:
            raise LabelError(OUT_OF_RANGE, f"{where}: the box lies outside the image")
        if abs((x1 - x0) - w) > EPS or abs((y1 - y0) - h) > EPS:
            clipped += 1
        rows.append([c, (x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0])
    return np.array(rows, np.float64).reshape(-1, 5), clipped


def load_image(path):
    """HxWx3 uint8 RGB as shown by label tools (EXIF orientation applied, as Ultralytics does)."""
    with Image.open(path) as im:
        return np.asarray(ImageOps.exif_transpose(im).convert("RGB"))


class Item:
    """One usable image: path, (width, height), labels [n,5] in model classes (normalised)."""

    def __init__(self, path, size, labels):
        self.path, self.size, self.labels = path, size, labels


def scan(root, class_map_spec=None, prepare=None):
    """Reads and checks the whole folder. prepare(rgb, path) is called on every readable image
    (finetune.py letterboxes and caches it there, so each image is decoded once).

    Returns (splits {split: [Item]}, prepared {path: result}, report dict)."""
    layout, dirs = find_splits(root)
    names = read_class_names(root)
    cmap = parse_class_map(class_map_spec, names)
    if names is not None:
        bad = [u for u in cmap if u >= len(names)]
        if bad:
            raise DataError(f"--class-map: user class {bad[0]} but only {len(names)} class names are given")
    uname = lambda u: f"{u} ({names[u]})" if names and u < len(names) else str(u)  # noqa: E731
    skipped = {}
    ignored, used = {}, {n: 0 for n in CLASSES}
    splits, prepared = {}, {}
    n_found = clipped = background = orphans = 0
    for split, (idir, ldir) in dirs.items():
        files = sorted(f for f in os.listdir(idir) if f.lower().endswith(IMAGE_EXTS))
        stems = {}
        items = []
        for f in files:
            n_found += 1
            path = os.path.join(idir, f)
            stem = os.path.splitext(f)[0]
            try:
                if stem in stems:
                    raise LabelError(DUPLICATE, f"{path}: same stem as {stems[stem]}, so the label "
                                                f"{stem}.txt is ambiguous")
                stems[stem] = f
                lp = os.path.join(ldir, stem + ".txt")
                if not os.path.isfile(lp):
                    raise LabelError(MISSING, f"{path}: no {lp} (write an empty file for an image "
                                              f"with no objects)")
                lab, nclip = read_labels(lp, len(names) if names else None)
                try:
                    rgb = load_image(path)
                except Exception as e:  # PIL raises many kinds for broken files
                    raise LabelError(UNREADABLE, f"{path}: {type(e).__name__}: {e}") from None
            except LabelError as e:
                skipped.setdefault(e.reason, []).append(str(e))
                continue
            keep = np.array([int(c) in cmap for c in lab[:, 0]], bool)
            for c in lab[~keep, 0]:
                ignored[uname(int(c))] = ignored.get(uname(int(c)), 0) + 1
            lab = lab[keep]
            lab[:, 0] = [cmap[int(c)] for c in lab[:, 0]]
            for c in lab[:, 0]:
                used[CLASSES[int(c)]] += 1
            clipped += nclip
            background += len(lab) == 0
            h, w = rgb.shape[:2]
            if prepare is not None:
                prepared[path] = prepare(rgb, path)
            items.append(Item(path, (w, h), lab))
        label_stems = {os.path.splitext(f)[0] for f in os.listdir(ldir) if f.endswith(".txt")}
        orphans += len(label_stems - set(stems))
        splits[split] = items
    report = {
        "data": os.path.abspath(root), "layout": layout, "splits_found": sorted(dirs),
        "class_names": names,
        "class_map": {uname(u): f"{CLASSES[m]} (model {m}, ours {OURS[m]})" for u, m in sorted(cmap.items())},
        "images_found": n_found, "images_used": sum(len(v) for v in splits.values()),
        "skipped_count": {k: len(v) for k, v in skipped.items()}, "skipped": skipped,
        "boxes_used": used, "boxes_ignored_unmapped_class": ignored, "boxes_clipped_to_image": clipped,
        "background_images": background, "label_files_without_image": orphans,
    }
    return splits, prepared, report


def print_report(r, out, examples=5):
    p = lambda s="": print(s, file=out)  # noqa: E731
    p(f"data {r['data']}: layout {r['layout']} ({', '.join(r['splits_found'])}), "
      f"{r['images_found']} images, {r['images_used']} used")
    p(f"  class map: {', '.join(f'{u} -> {o}' for u, o in r['class_map'].items())}")
    p(f"  boxes used: {r['boxes_used']}; background images {r['background_images']}; "
      f"clipped to the image {r['boxes_clipped_to_image']}")
    if r["boxes_ignored_unmapped_class"]:
        p(f"  boxes ignored (class not in --class-map): {r['boxes_ignored_unmapped_class']}")
    if r["label_files_without_image"]:
        p(f"  label files without an image: {r['label_files_without_image']}")
    for reason, msgs in r["skipped"].items():
        p(f"  skipped, {reason}: {len(msgs)}")
        for m in msgs[:examples]:
            p(f"    {m}")
        if len(msgs) > examples:
            p(f"    ... ({len(msgs) - examples} more in the report JSON)")
