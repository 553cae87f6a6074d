#!/usr/bin/env python3
"""One agent iteration written the way the reference code (TelloSwarm, Python + numpy) writes it,
timed at m candidate boxes, for the ratio against `cargo bench --bench iteration`.

Same work as benches/iteration.rs: for every box, localization with the reference depth rule
(min over width and height after rotating the object extent into the camera frame), R_pos =
eye*(1-conf)*0.4 + 0.01, S = P_pos + R_pos, its inverse and sqrt(Mahalanobis) against 2.4476;
the minimum wins; Kalman predict and update (joint H = I6 on a position, else velocity only);
the observability ratio; consensus with four neighbours, tilt and the rc mapping. Boxes are
made by the same rule (one true box, m - 1 spurious with q = 0.75) outside the timing.

Run it through benches/python/run, which makes the project-local .venv with numpy:

    benches/python/run [--sizes 1,10,100,1000,10000] [--seconds 2]

Prints one JSON object per size: {"m", "median_us", "p10_us", "p90_us", "iterations"}.
"""
import argparse
import json
import math
import time

import numpy as np

FX, FY, CX, CY, W_IMG, H_IMG = 616.6350942, 616.51675477, 312.89515447, 238.21955117, 640, 480
W_OBJ, H_OBJ = 0.47, 0.28
P_TRUE = np.array([-2.2, 0.1, 0.75])
K_INV = np.linalg.inv(np.array([[FX, 0, CX], [0, FY, CY], [0, 0, 1.0]]))
PITCH = math.radians(11.0)
R_BC = np.array([[math.cos(PITCH), 0, math.sin(PITCH)], [0, 1, 0],
                 [-math.sin(PITCH), 0, math.cos(PITCH)]]) @ np.array([[0, 0, 1.0], [-1, 0, 0], [0, -1, 0]])
R_WC = R_BC  # level body, yaw 0
G, ALPHA, GAMMA = 9.81, 0.72828, 1.09242
TAU_P = 2.4476


def make_frame(m, rng):
    lc = -(R_WC.T @ P_TRUE)
    u, v = CX + FX * lc[0] / lc[2], CY + FY * lc[1] / lc[2]
    conf = rng.uniform(0.75, 0.95)
    nominal = [81, conf, u + rng.uniform(-1, 1), v + rng.uniform(-1, 1), FX * W_OBJ / lc[2], FY * H_OBJ / lc[2]]
    boxes = [nominal]
    x, y, w, h = nominal[2:]
    corners = np.array([x - w / 2, y - h / 2, x + w / 2, y + h / 2])
    limits = np.array([W_IMG, H_IMG, W_IMG, H_IMG])
    for _ in range(m - 1):
        c = np.clip(corners + rng.uniform(-0.75 * corners, 0.75 * corners), 0, limits)
        boxes.append([81, min(1.1 * conf, 0.99), (c[0] + c[2]) / 2, (c[1] + c[3]) / 2, c[2] - c[0], c[3] - c[1]])
    return boxes


def localize(box):
    """Reference localization: p = -depth R_WC K^-1 [x, y, 1] with the rotated-extent depth."""
    _, conf, x, y, w, h = box
    if w <= 0 or h <= 0:
        return None, None
    ray = K_INV @ np.array([x, y, 1.0])
    extent_c = np.abs(R_WC.T @ np.array([W_OBJ, W_OBJ, H_OBJ]))
    depth = min(FX * extent_c[0] / w, FY * extent_c[1] / h)
    p = -depth * (R_WC @ ray)
    r_pos = np.eye(3) * (1 - conf) * 0.4 + 0.01
    return p, r_pos


class Agent:
    def __init__(self):
        self.x = np.zeros(6)
        self.P = np.diag([1, 1, 1, 0.05, 0.05, 0.05])
        self.Q = np.diag([0.05] * 3 + [0.04] * 3)
        self.R_vel = 0.078 * np.eye(3)
        self.w_ad = np.zeros((2, 2))
        self.w_sd = np.zeros((2, 2))
        self.phi = np.eye(2)
        self.neighbours = [np.array([x - 2.2, y]) - np.array([x + 0.02, y - 0.01])
                           for x, y in [(-0.9, 0), (0.9, 0), (0, 0.9), (0, -0.9)]]

    def step(self, k, dt, boxes, y_vel):
        F = np.eye(6)
        F[0:3, 3:6] = dt * np.eye(3)
        x = F @ self.x
        P = F @ self.P @ F.T + self.Q
        best, best_d, best_r = None, None, None
        for box in boxes:
            if box[0] != 81:
                continue
            p, r_pos = localize(box)
            if p is None:
                continue
            S = P[0:3, 0:3] + r_pos
            e = p - x[0:3]
            d = math.sqrt(e @ np.linalg.inv(S) @ e)
            if d <= TAU_P and (best_d is None or d < best_d):
                best, best_d, best_r = p, d, r_pos
        if best is not None:
            H = np.eye(6)
            R = np.zeros((6, 6))
            R[0:3, 0:3], R[3:6, 3:6] = best_r, self.R_vel
            z = np.concatenate([best, y_vel])
        else:
            H = np.zeros((3, 6))
            H[:, 3:6] = np.eye(3)
            R, z = self.R_vel, y_vel
        Kg = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
        self.x = x + Kg @ (z - H @ x)
        self.P = (np.eye(6) - Kg @ H) @ P
        # Observability ratio, eq. obs_quality, per axis with the actual dt and beta.
        Fk = np.array([[1, dt], [0, 1.0]])
        C = np.diag([1.0 if best is not None else 0.0, 1.0])
        self.w_ad += self.phi.T @ C.T @ C @ self.phi
        self.w_sd += self.phi.T @ self.phi
        self.phi = Fk @ self.phi
        ratio = np.trace(self.w_ad) / np.trace(self.w_sd)
        # Consensus, eq. ctrl_pr, and the reference rc mapping.
        v_ref = np.array([0, 2 * math.pi * 0.1 * math.cos(2 * math.pi * k / 500)])
        v_ref_dot = np.array([0, -2 * math.pi * 0.1 * 2 * math.pi / 500 * math.sin(2 * math.pi * k / 500) / dt])
        U = sum(self.x[0:2] - pj for pj in self.neighbours)
        u = -ALPHA * U - GAMMA * (self.x[3:5] - v_ref) + v_ref_dot
        ux = float(np.clip(np.round(u[0] / G * 180 / math.pi * 10), -100, 100))
        uy = float(np.clip(np.round(u[1] / G * 180 / math.pi * 10), -100, 100))
        return best is not None, ratio, (-uy, ux)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="1,10,100,1000,10000")
    ap.add_argument("--seconds", type=float, default=2.0, help="time budget per size")
    args = ap.parse_args()
    rng = np.random.default_rng(7)
    for m in [int(s) for s in args.sizes.split(",")]:
        frames = [make_frame(m, rng) for _ in range(8)]
        agent = Agent()
        times, accepted, k, t_end = [], 0, 0, time.perf_counter() + args.seconds
        while k < 10 or (time.perf_counter() < t_end and k < 100_000):
            frame = frames[k % len(frames)]
            t0 = time.perf_counter()
            ok, _, _ = agent.step(k, 0.035, frame, np.zeros(3))
            times.append(time.perf_counter() - t0)
            accepted += ok
            k += 1
        us = np.array(times[len(times) // 10:]) * 1e6  # drop the first tenth: the filter settling
        print(json.dumps({"m": m, "median_us": round(float(np.median(us)), 2),
                          "p10_us": round(float(np.percentile(us, 10)), 2),
                          "p90_us": round(float(np.percentile(us, 90)), 2),
                          "iterations": len(times), "associated": accepted}), flush=True)


if __name__ == "__main__":
    main()
