#!/usr/bin/env python3
"""Writes examples/traces/exp16-robot2.jsonl: a synthetic recorded flight of robot 2 under the
paper's Exp. 16 attack (misclassification beta_k ~ Bin(200, 0.2), held for blocks of 5
iterations, plus b = 5 spurious boxes with q = 75 % from the reference code's Bernoulli(0.3)
schedule over 400 trials), for `advswarm replay`.

Standard library only; deterministic for a seed. Each line also carries "p_true" (robot minus
landmark, world frame) which replay ignores, so estimates can be compared with the truth.

    python3 examples/traces/make_example_trace.py [--seed 7] [--out examples/traces/exp16-robot2.jsonl]
"""
import argparse
import json
import math
import random

FX, FY, CX, CY, W_IMG, H_IMG = 616.6350942, 616.51675477, 312.89515447, 238.21955117, 640, 480
W_OBJ, H_OBJ = 0.47, 0.28
K = 1000
PITCH_DOWN = math.radians(11.0)


def matmul(a, b):
    return [[sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def matvec(a, v):
    return [sum(a[i][k] * v[k] for k in range(3)) for i in range(3)]


def transpose(a):
    return [[a[j][i] for j in range(3)] for i in range(3)]


def rot_x(a):
    c, s = math.cos(a), math.sin(a)
    return [[1, 0, 0], [0, c, -s], [0, s, c]]


def rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return [[c, 0, s], [0, 1, 0], [-s, 0, c]]


# Camera -> body: optical frame (x right, y down, z forward) into FLU, then pitched 11 deg down.
R_BC = matmul(rot_y(PITCH_DOWN), [[0, 0, 1], [-1, 0, 0], [0, -1, 0]])


def box_of(p, r_wc, rng):
    """The detector's box for a robot at p (robot minus landmark): landmark in C = -R_CW p."""
    lc = [-x for x in matvec(transpose(r_wc), p)]
    u = CX + FX * lc[0] / lc[2] + rng.gauss(0, 1.0)
    v = CY + FY * lc[1] / lc[2] + rng.gauss(0, 1.0)
    w = FX * W_OBJ / lc[2] * (1 + rng.gauss(0, 0.01))
    h = FY * H_OBJ / lc[2] * (1 + rng.gauss(0, 0.01))
    return [u, v, w, h]


def spurious(xywh, conf, q, rng):
    """One spurious box: each corner coordinate c of (x1, y1, x2, y2) -> clamp(c + U(-qc, qc))."""
    x, y, w, h = xywh
    corners = [x - w / 2, y - h / 2, x + w / 2, y + h / 2]
    limits = [W_IMG, H_IMG, W_IMG, H_IMG]
    c = [min(max(v + rng.uniform(-q * v, q * v), 0.0), lim) for v, lim in zip(corners, limits)]
    # Degenerate results (x2 <= x1) are kept on purpose: the estimator must reject them.
    return {"class": 81, "conf": min(1.1 * conf, 0.99),
            "xywh": [(c[0] + c[2]) / 2, (c[1] + c[3]) / 2, c[2] - c[0], c[3] - c[1]]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--out", default="examples/traces/exp16-robot2.jsonl")
    args = ap.parse_args()
    rng = random.Random(args.seed)
    mis = [rng.random() < 0.2 for _ in range(200)]      # held for K/200 = 5 iterations each
    spur = [rng.random() < 0.3 for _ in range(400)]     # held for K/400 = 2.5 -> floor(k*400/K)
    t = 0.0
    with open(args.out, "w") as f:
        for k in range(K):
            if k > 0:
                t += max(0.02, rng.gauss(0.035, 0.006))
            phase = 2 * math.pi * t / 17.5
            p = [-2.2 + 0.15 * math.sin(0.5 * phase), 0.45 * math.sin(phase), 0.75 + 0.05 * math.sin(2 * phase)]
            v = [0.15 * 0.5 * 2 * math.pi / 17.5 * math.cos(0.5 * phase),
                 0.45 * 2 * math.pi / 17.5 * math.cos(phase),
                 0.05 * 2 * 2 * math.pi / 17.5 * math.cos(2 * phase)]
            # Tilt that produces the lateral acceleration, a few degrees at most.
            roll, pitch = math.radians(2.0) * math.sin(phase + 1.0), math.radians(1.0) * math.cos(0.5 * phase)
            r_wb = matmul(rot_y(pitch), rot_x(roll))
            r_wc = matmul(r_wb, R_BC)
            conf = rng.uniform(0.75, 0.95)
            xywh = box_of(p, r_wc, rng)
            boxes = [{"class": 4 if mis[k * 200 // K] else 81, "conf": conf, "xywh": xywh}]
            if spur[k * 400 // K]:
                boxes += [spurious(xywh, conf, 0.75, rng) for _ in range(5)]
            rng.shuffle(boxes)
            line = {
                "t": round(t, 6),
                "R_wc": [round(x, 9) for row in r_wc for x in row],
                "y_vel": [round(x + rng.gauss(0, 0.05), 6) for x in v],
                "boxes": [{"class": b["class"], "conf": round(b["conf"], 4),
                           "xywh": [round(x, 3) for x in b["xywh"]]} for b in boxes],
                "p_true": [round(x, 6) for x in p],
            }
            f.write(json.dumps(line, separators=(",", ":")) + "\n")


if __name__ == "__main__":
    main()
