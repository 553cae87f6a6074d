#!/usr/bin/env python3
"""A robot agent in Python that can stand in for `advswarm agent` for one robot of a lockstep run.

    agent.py --robot R --config EXP.toml --seed N --run-id N --out DIR --connect EP [--connect EP]
             [--credentials DIR] [--zenoh-config FILE]

One tick, as agent/src/pipeline.rs: localize the landmark boxes (eq. rel_localization,
unc_localization), gate them (eq. mahalanobis_dist), run the Kalman filter with intermittent
position measurements (eq. kalman_filter), track observability (eq. obs_quality), hover until the
first fix, then eq. ctrl_pr over the neighbours of the graph in force, the tilt of eq. ol_sys__
and its limit, the altitude PID and the Tello rc mapping. The schedule is
nodes/src/agent/lockstep.rs and links.rs: tick k runs once it holds detections(k), vio(k),
clock(k), the topology that clock names and state_j(k-1) of every neighbour j with a_ij > 0; it
publishes `state`, then `cmd`, and says both again byte for byte when the simulator repeats the
tick. Zenoh's callback threads only queue the samples; one thread judges them (run nonce, schema
1, robot, tick window, lockstep stamp) and runs the schedule, so the bytes sent do not depend on
the arrival order. The arithmetic is plain floats in the operation order of the Rust code
(nalgebra's sums left to right), so the states and commands are those of the built-in agent.

Only numpy, cbor2, eclipse-zenoh 1.10 and the standard library; nothing of this project. Not done
here (the Rust agent does them): `telemetry`, `alarm`, the run-log CSV and stats file (a launcher
logs an outside agent from the bus), `[defence]`, `[attack.compromised]`, `[network.links]`,
`[network.comm]`, `[[faults]]`, `[agent] overload_s_per_box`, the realtime clock and the learned
detector (`[perception] source = "oracle"` is required). With `[experiment] dt_jitter` the stamps
are not checked (their table is the Rust ChaCha8 generator's); a clock without `topology_tick`
falls back to the static `[topology] adjacency` (else the complete graph). SIGTERM/SIGINT end the
agent at once (exit 0 once its session is open).
"""

import argparse
import json
import math
import os
import queue
import signal
import sys
import time
import tomllib

import cbor2
import numpy as np

TAU, GRAVITY = 2.0 * math.pi, 9.81
DEG_PER_RAD = 57.2957795130823208767981548141051703  # Rust's f64::to_degrees
FUTURE_WINDOW = 64  # nodes/src/window.rs: inputs at most this far past the next tick are kept
TLS_RUNTIME = ("(app: (worker_threads: 1), acc: (handover: app), tx: (handover: app), "
               "rx: (handover: app), net: (handover: app))")  # bus/src/security/mod.rs

# The Rust defaults of every field this agent reads (agent/src/*, configs/paper/exp01.toml).
DEFAULTS = {
    "camera": dict(width=640, height=480, fx=616.6350942, fy=616.51675477, cx=312.89515447,
                   cy=238.21955117, pitch_down_deg=11.0),
    "localization": dict(model="paper", target_class=81, classes=82, eps_bar=0.4, eps_low=0.01,
                         object_sizes=[{"class": 80, "width": 0.175, "height": 0.041},
                                       {"class": 81, "width": 0.47, "height": 0.28}]),
    "filter": dict(x0=[0.0] * 6, p0_diag=[1.0, 1.0, 1.0, 0.05, 0.05, 0.05], q_pos=0.05,
                   q_vel=0.04, q_scale_with_dt=False, r_vel=0.078, min_dt=0.02, update="separate"),
    "gate": dict(tau=2.4476, max_candidates=65536, association="nearest"),
    "gains": dict(alpha=0.72828, gamma=1.09242),
    "reference": dict(frequency=0.1, period_iterations=500.0),
    "saturation": dict(max_abs_rad=math.radians(10.0)),
    "rc": dict(percent_per_degree=10.0, vertical_speed_full_scale_m_s=1.0,
               yaw_rate_full_scale_deg_s=100.0),
    "altitude": dict(target_m=0.7, kp=2.0, ki=0.2, kd=0.1, output_limit_m_s=0.5,
                     integral_limit_m_s=0.3, derivative_filter_tau_s=0.1),
}


def section(exp, parent, name):
    return {**DEFAULTS[name], **exp.get(parent, {}).get(name, {})}


def fail(msg):
    sys.exit(f"agent.py: error: {msg}")


# ---------------------------------------------------------------- linear algebra
# Matrices are lists of rows of floats; every sum runs left to right, as nalgebra's do.
def dot(a, b):
    s = a[0] * b[0]
    for x, y in zip(a[1:], b[1:]):
        s = s + x * y
    return s


def mat_vec(a, v):
    return [dot(row, v) for row in a]


def mat_mul(a, b):
    cols = transpose(b)
    return [[dot(row, col) for col in cols] for row in a]


def transpose(a):
    return [list(col) for col in zip(*a)]


def eye(n, d=1.0):
    return [[d if i == j else 0.0 for j in range(n)] for i in range(n)]


def finite(values):
    return all(math.isfinite(v) for v in values)


def cholesky_inverse(a):
    """(L Lᵀ)⁻¹ of a symmetric matrix as nalgebra's `cholesky()?.inverse()`; None if not PD."""
    n, m = len(a), [row[:] for row in a]
    for j in range(n):
        for k in range(j):
            f = -m[j][k]
            for i in range(j, n):
                m[i][j] = f * m[i][k] + m[i][j]
        if not m[j][j] > 0.0:
            return None
        d = m[j][j] = math.sqrt(m[j][j])
        for i in range(j + 1, n):
            m[i][j] = m[i][j] / d
    cols = []
    for c in range(n):
        b = [1.0 if i == c else 0.0 for i in range(n)]
        for i in range(n):  # L y = e_c
            b[i] = coeff = b[i] / m[i][i]
            for r in range(i + 1, n):
                b[r] = -coeff * m[r][i] + b[r]
        for i in reversed(range(n)):  # Lᵀ x = y
            s = 0.0
            for r in range(i + 1, n):
                s = s + m[r][i] * b[r]
            b[i] = (b[i] - s) / m[i][i]
        cols.append(b)
    return transpose(cols)


def symmetrise(p):
    for i in range(6):
        for j in range(i + 1, 6):
            p[i][j] = p[j][i] = 0.5 * (p[i][j] + p[j][i])


# ---------------------------------------------------------------- camera (frames W, B, C)
def rotation_of_quaternion(wxyz):
    """R_WB of the VIO attitude [w, x, y, z], normalised (a degenerate one is the identity)."""
    w, x, y, z = wxyz
    n = math.sqrt((x * x + z * z) + (y * y + w * w))
    if not (finite(wxyz) and n > 1e-6):
        w, x, y, z, n = 1.0, 0.0, 0.0, 0.0, 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    ww, xx, yy, zz = w * w, x * x, y * y, z * z
    xy, wz, wy, xz, yz, wx = x * y * 2.0, w * z * 2.0, w * y * 2.0, x * z * 2.0, y * z * 2.0, w * x * 2.0
    return [[ww + xx - yy - zz, xy - wz, wy + xz],
            [wz + xy, ww - xx + yy - zz, yz - wx],
            [xz - wy, wx + yz, ww - xx - yy + zz]]


def yaw_of(r):
    """ψ as nalgebra's euler_angles (roll, pitch, yaw) gives it."""
    if abs(r[2][0]) < 1.0:
        c = math.cos(-math.asin(r[2][0]))
        return math.atan2(r[1][0] / c, r[0][0] / c)
    return 0.0


def camera_to_body(pitch_down_deg):
    """R_BC: the optical frame (x right, y down, z forward) pitched down about body y (camera.rs)."""
    a = pitch_down_deg * (math.pi / 180.0)
    s, c = math.sin(a), math.cos(a)
    return mat_mul([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]],
                   [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


class Localizer:
    """A box to a candidate p_o with R_pos(pr) (eq. rel_localization, eq. unc_localization)."""

    def __init__(self, cam, loc):
        self.cam, self.loc, self.r_bc = cam, loc, camera_to_body(cam["pitch_down_deg"])
        size = [s for s in loc["object_sizes"] if s["class"] == loc["target_class"]]
        if not size:
            fail(f"estimator.localization.object_sizes: target class {loc['target_class']} has no size")
        self.size = (size[0]["width"], size[0]["height"])
        self.paper = loc["model"] == "paper"
        self.r_const = 0.0 if self.paper else loc["eps_low"]  # the reference code's eps_ 11ᵀ

    def r_iso(self, conf):  # eq. unc_localization: R_pos = ((1 - pr) eps_bar + eps_) I3
        return (1.0 - conf) * self.loc["eps_bar"] + (self.loc["eps_low"] if self.paper else 0.0)

    def r_pos(self, conf):
        r = self.r_iso(conf)
        return [[(r if i == j else 0.0) + self.r_const for j in range(3)] for i in range(3)]

    def candidate(self, box, r_wc):
        """Screens a box (numbers, class, confidence, size, centre) and localizes it, or None."""
        cls, conf, (x, y, w, h) = box
        cam = self.cam
        if not (finite([conf, x, y, w, h]) and cls == self.loc["target_class"] < self.loc["classes"]
                and 0.0 <= conf <= 1.0 and w > 0.0 and h > 0.0
                and 0.0 <= x <= cam["width"] and 0.0 <= y <= cam["height"]):
            return None
        xb, yb = (x - cam["cx"]) / cam["fx"], (y - cam["cy"]) / cam["fy"]
        if self.paper:  # z_C = f W_obj / w_I
            z = cam["fx"] * self.size[0] / w
        else:  # the reference code: the landmark's extent turned into C, min(f_x W'/w, f_y H'/h)
            ext = mat_vec([[abs(v) for v in row] for row in transpose(r_wc)],
                          [self.size[0], self.size[0], self.size[1]])
            z = min(cam["fx"] * ext[0] / w, cam["fy"] * ext[1] / h)
        p = [-v * z for v in mat_vec(r_wc, [xb, yb, 1.0])]  # p_i = -R_WC z_C [x̄, ȳ, 1]ᵀ
        return (p, self.r_iso(conf), conf) if finite(p) and z > 0.0 else None


# ---------------------------------------------------------------- the filter
class KalmanFilter:
    """x = [p; v - v_ref] in W, with its gate and observability ratio (paper Sec. II-C, II-D)."""

    def __init__(self, f, gate, init, localizer):
        self.f, self.gate, self.localizer = f, gate, localizer
        self.x = [float(v) for v in f["x0"]]
        self.p = [[float(f["p0_diag"][i]) if i == j else 0.0 for j in range(6)] for i in range(6)]
        self.r_vel = eye(3, f["r_vel"])
        self.running, self.last_t = init == "prior", None
        self.obs = [0.0, 0.0, 0.0, 0]  # Tr W_AD, Tr W_SD, elapsed time, steps

    def predict(self, dt):
        """eq. kalman_filter: x = F x, P = F P Fᵀ + Q with F = [[I, T_s I], [0, I]]."""
        x, p = self.x[:], self.p
        for a in range(3):
            x[a] += dt * self.x[a + 3]
        fp = [row[:] for row in p]
        for a in range(3):
            for j in range(6):
                fp[a][j] += dt * p[a + 3][j]
        p = [row[:] for row in fp]
        for a in range(3):
            for i in range(6):
                p[i][a] += dt * fp[i][a + 3]
        scale = dt if self.f["q_scale_with_dt"] else 1.0
        for a in range(3):
            p[a][a] += self.f["q_pos"] * scale
            p[a + 3][a + 3] += self.f["q_vel"] * scale
        symmetrise(p)
        return x, p

    def update(self, x0, p0, position, velocity):
        """The measurement update (intermittent position, β̄_k): x, P, whether each applied."""
        kind = self.f["update"]
        if kind == "joint" and position and velocity:  # the reference code: H = I6
            r = [[0.0] * 6 for _ in range(6)]
            for i in range(3):
                for j in range(3):
                    r[i][j], r[i + 3][j + 3] = position[1][i][j], velocity[1][i][j]
            s_inv = cholesky_inverse([[p0[i][j] + r[i][j] for j in range(6)] for i in range(6)])
            if s_inv is not None:
                k = mat_mul(p0, s_inv)
                kn = mat_vec(k, [y - v for y, v in zip(position[0] + velocity[0], x0)])
                kp = mat_mul(k, p0)
                p = [[p0[i][j] - kp[i][j] for j in range(6)] for i in range(6)]
                return self.finish(x0, p0, [a + b for a, b in zip(x0, kn)], p, True, True)
            position = None
        x, p, applied = x0[:], [row[:] for row in p0], [False, False]
        for n, (off, meas) in enumerate([(0, position), (3, velocity)]):
            if meas is None:
                continue
            # eq. kalman_filter as printed takes both gains from P_{k|k-1}; Joseph form chains them.
            bx, bp = (x, p) if kind == "joseph_sequential" else (x0, p0)
            s_inv = cholesky_inverse([[bp[off + i][off + j] + meas[1][i][j] for j in range(3)]
                                      for i in range(3)])
            if s_inv is None:
                continue
            k = mat_mul([row[off:off + 3] for row in bp], s_inv)  # K = P Cᵀ S⁻¹
            kn = mat_vec(k, [meas[0][i] - bx[off + i] for i in range(3)])
            x = [a + b for a, b in zip(x, kn)]
            if kind == "joseph_sequential":  # P = (I - K C) P (I - K C)ᵀ + K R Kᵀ
                ikc = eye(6)
                for a in range(3):
                    for i in range(6):
                        ikc[i][off + a] -= k[i][a]
                left = mat_mul(mat_mul(ikc, bp), transpose(ikc))
                krk = mat_mul(mat_mul(k, meas[1]), transpose(k))
                p = [[left[i][j] + krk[i][j] for j in range(6)] for i in range(6)]
            else:  # P = P - K C P_{k|k-1}
                kcp = mat_mul(k, p0[off:off + 3])
                p = [[p[i][j] - kcp[i][j] for j in range(6)] for i in range(6)]
            applied[n] = True
        return self.finish(x0, p0, x, p, *applied)

    @staticmethod
    def finish(x0, p0, x, p, pos_applied, vel_applied):
        symmetrise(p)
        if finite(x) and all(finite(row) for row in p):
            return x, p, pos_applied, vel_applied
        return x0, p0, False, False  # no NaN ever leaves the filter

    def mahalanobis_d2(self, p_prior, e, r_iso):
        """eq. mahalanobis_dist: eᵀ S⁻¹ e with S = C P Cᵀ + R_pos(pr), via B = C P Cᵀ + R_const."""
        b = [[p_prior[i][j] + self.localizer.r_const for j in range(3)] for i in range(3)]
        if (b[0][1] == 0.0 and b[0][2] == 0.0 and b[1][2] == 0.0) or not all(finite(r) for r in b):
            z, lam = e, [b[0][0], b[1][1], b[2][2]]
        else:
            w, v = np.linalg.eigh(np.array(b))
            z, lam = [float(c) for c in v.T @ np.array(e)], [float(c) for c in w]
        total = 0.0
        for zi, li in zip(z, lam):
            if not li + r_iso > 0.0:
                return None
            total += zi * zi / (li + r_iso)
        return total if math.isfinite(total) else None

    def observability(self, dt, measured):
        """eq. obs_quality: Tr W_AD[n] / Tr W_SD[n] of the per-axis system with the actual T_s."""
        o = self.obs
        if o[3] > 0 and math.isfinite(dt) and dt > 0.0:
            o[2] += dt
        tau2 = o[2] * o[2]
        o[0] += (1.0 if measured else 0.0) * (1.0 + tau2) + 1.0
        o[1] += 2.0 + tau2
        o[3] += 1
        return min(max(o[0] / o[1], 0.0), 1.0) if o[1] > 0.0 else 1.0

    def step(self, t, r_wc, velocity, boxes):
        """One estimator step (estimator.rs): the accepted box's index or None, and obs_ratio."""
        vel = (velocity, self.r_vel) if finite(velocity) else None
        boxes = boxes[:self.gate["max_candidates"]]
        if not self.running:  # init = "first_detection": the most confident valid box starts it
            elapsed = 0.0 if self.last_t is None else max(t - self.last_t, self.f["min_dt"])
            fix = None
            for i, b in enumerate(boxes):
                c = self.localizer.candidate(b, r_wc)
                if c and (fix is None or c[2] > fix[1][2]):
                    fix = (i, c)
            if fix:
                r = self.localizer.r_pos(fix[1][2])
                for i in range(3):
                    self.x[i] = fix[1][0][i]
                    for j in range(3):
                        self.p[i][j], self.p[i][j + 3], self.p[i + 3][j] = r[i][j], 0.0, 0.0
                self.x, self.p, _, _ = self.update(self.x, self.p, None, vel)
                self.running = True
            self.last_t = t
            return (fix[0] if fix else None), self.observability(elapsed, fix is not None)
        dt = 0.0 if self.last_t is None else max(t - self.last_t, self.f["min_dt"])
        x, p = (self.x, self.p) if self.last_t is None else self.predict(dt)
        best, tau2 = None, self.gate["tau"] * self.gate["tau"]  # best: (index, candidate, d²)
        for i, b in enumerate(boxes):
            c = self.localizer.candidate(b, r_wc)
            d2 = c and self.mahalanobis_d2(p, [c[0][a] - x[a] for a in range(3)], c[1])
            if d2 is None or not d2 <= tau2:
                continue  # no candidate, or gated out
            if self.gate["association"] == "most_confident":
                better = best is None or c[2] > best[1][2] or (c[2] == best[1][2] and d2 < best[2])
            else:  # "nearest": the smallest d², the earlier box on a tie
                better = best is None or d2 < best[2]
            if better:
                best = (i, c, d2)
        position = (best[1][0], self.localizer.r_pos(best[1][2])) if best else None
        self.x, self.p, applied, _ = self.update(x, p, position, vel)
        self.last_t = t
        return (best[0] if applied else None), self.observability(dt, applied)


# ---------------------------------------------------------------- coordination
def v_ref(ref, k):
    """Paper Sec. IV: v_ref(k) = [0, 2πf cos(2πk/P)], and the phase 2πk/P."""
    per = ref["period_iterations"]
    phase = TAU * (math.fmod(float(k), per) if per == int(per) else float(k)) / per
    return [0.0, TAU * ref["frequency"] * math.cos(phase)], phase


def v_ref_rate(ref, k, ts):
    """v̇_ref = (d v_ref / dk) / T_s; None when T_s gives no finite rate."""
    rate = -TAU * ref["frequency"] * (TAU / ref["period_iterations"]) * math.sin(v_ref(ref, k)[1])
    rate = rate / ts if math.isfinite(ts) and ts > 0.0 else math.nan
    return [0.0, rate] if math.isfinite(rate) else None


def consensus_term(own, neighbours, f_trim):
    """Σ_j a_ij (p̃_i - p̃_j) with p̃ = p - p*; with `resilient` W-MSR trims f per axis and side."""
    usable = [(w, [p[0] - o[0], p[1] - o[1]]) for w, p, o in neighbours
              if w != 0.0 and math.isfinite(w) and w >= 0.0]
    value = [0.0, 0.0]
    if f_trim is None:
        for w, pj in usable:
            c = [w * (own[0] - pj[0]), w * (own[1] - pj[1])]
            if finite(c):
                value = [value[0] + c[0], value[1] + c[1]]
        return value
    for a in range(2):
        axis = sorted(((pj[a], w) for w, pj in usable if finite(pj)), key=lambda v: v[0])
        low = min(sum(1 for v, _ in axis if v < own[a]), f_trim)
        high = min(sum(1 for v, _ in axis if v > own[a]), f_trim)
        for v, w in axis[low:len(axis) - high]:
            value[a] += w * (own[a] - v)
    return value


def ctrl_pr(gains, own_p, own_offset, v_tilde, neighbours, ff, f_trim):
    """eq. ctrl_pr: u_i = -α Σ_j a_ij (p̃_i - p̃_j) - γ ṽ_i + v̇_ref, in the x-y plane of W."""
    own = [own_p[0] - own_offset[0], own_p[1] - own_offset[1]]
    if not (finite(own) and finite(v_tilde) and finite(ff)):
        return [0.0, 0.0]
    value = consensus_term(own, neighbours, f_trim)
    u = [-gains["alpha"] * value[a] - gains["gamma"] * v_tilde[a] + ff[a] for a in range(2)]
    return u if finite(u) else [0.0, 0.0]


def tilt_of(u, yaw, max_abs):
    """eq. ol_sys__: [Δθ, Δφ] = (1/g) R(ψ)⁻¹ u, R(ψ) = Rot(ψ) diag(1, -1) = R(ψ)⁻¹; then the limit."""
    s, c = math.sin(yaw), math.cos(yaw)
    pitch, roll = (c * u[0] + s * u[1]) / GRAVITY, (s * u[0] + -c * u[1]) / GRAVITY
    if not finite([pitch, roll]):
        return 0.0, 0.0
    return min(max(pitch, -max_abs), max_abs), min(max(roll, -max_abs), max_abs)


class AltitudePid:
    """The separate altitude loop (coordination/altitude.rs): a vertical speed, m/s."""

    def __init__(self, cfg):
        self.c, self.integral, self.last_h, self.derivative = cfg, 0.0, None, 0.0

    def update(self, h, dt):
        c, limit = self.c, self.c["output_limit_m_s"]
        error = c["target_m"] - h
        p = c["kp"] * error
        if not (math.isfinite(h) and math.isfinite(p)):
            return 0.0
        if not (math.isfinite(dt) and dt > 0.0):
            return min(max(p + c["ki"] * self.integral, -limit), limit)
        raw = -(h - self.last_h) / dt if self.last_h is not None else 0.0  # derivative on h
        tau = c["derivative_filter_tau_s"]
        deriv = self.derivative + dt / (tau + dt) * (raw - self.derivative) if tau > 0.0 else raw
        d = c["kd"] * deriv
        cand = self.integral + error * dt
        if c["ki"] > 0.0:
            bound = c["integral_limit_m_s"] / c["ki"]
            cand = min(max(cand, -bound), bound)
        unsat = p + c["ki"] * cand + d
        if not finite([d, cand, unsat]):
            return 0.0
        if not (abs(unsat) > limit and math.copysign(1.0, error) == math.copysign(1.0, unsat)):
            self.integral = cand  # conditional integration: no wind-up while saturated
        self.derivative, self.last_h = deriv, h
        return min(max(p + c["ki"] * self.integral + d, -limit), limit)


def rc_percent(v):
    """Tello rc percent: round half to even, then clamp to [-100, 100] (tello_rc.rs)."""
    return max(-100, min(100, round(v))) if math.isfinite(v) else 0


class Pipeline:
    """One robot's tick (pipeline.rs): estimator, initiator, consensus, tilt, altitude, rc."""

    def __init__(self, exp, index):
        self.cam = section(exp, "estimator", "camera")
        self.localizer = Localizer(self.cam, section(exp, "estimator", "localization"))
        self.filter = KalmanFilter(section(exp, "estimator", "filter"), section(exp, "estimator", "gate"),
                                   exp.get("estimator", {}).get("init", "prior"), self.localizer)
        self.gains, self.ref, self.rc = (section(exp, "coordination", s) for s in ("gains", "reference", "rc"))
        self.max_tilt = section(exp, "coordination", "saturation")["max_abs_rad"]
        self.altitude = AltitudePid(section(exp, "coordination", "altitude"))
        resilient = exp.get("coordination", {}).get("resilient")
        self.f_trim = int(resilient["f"]) if resilient else None
        self.hold, self.fixed = exp.get("agent", {}).get("hold_until_fix", True), False
        self.nominal_dt = exp.get("experiment", {}).get("dt_s", 0.035)
        self.offsets = [r["offset"] for r in exp["robots"]]
        self.index, self.last_t = index, None

    def scale(self, width, height):
        """Factors from the boxes' image into the calibration's pixels (camera::to_calibration)."""
        cal = (self.cam["width"], self.cam["height"])
        if width == 0 or height == 0 or (width, height) == cal:
            return 1.0, 1.0
        sx, sy = cal[0] / width, cal[1] / height
        return (sx, sy) if abs(sx / sy - 1.0) <= 1.0 / max(min(cal), 1) else None

    def tick(self, k, t, boxes, vio, neighbours):
        """boxes [(class, conf, xywh)], the VIO message, neighbours [(j, a_ij, p̂_j)] -> state, cmd."""
        dt = self.nominal_dt if self.last_t is None else t - self.last_t
        r_wb = rotation_of_quaternion(vio["attitude"])
        yaw, r_wc = yaw_of(r_wb), mat_mul(r_wb, self.localizer.r_bc)
        vr, _ = v_ref(self.ref, k)
        v = vio["velocity"]
        accepted, obs_ratio = self.filter.step(t, r_wc, [v[0] - vr[0], v[1] - vr[1], v[2] - 0.0], boxes)
        x = self.filter.x
        self.fixed |= accepted is not None
        u = [0.0, 0.0]
        if self.fixed or not self.hold:  # hover until the track starts (initiation.rs)
            ff = v_ref_rate(self.ref, k, dt if dt > 0.0 else self.nominal_dt)
            if ff is not None:
                used = [(w, p, self.offsets[j]) for j, w, p in neighbours]
                u = ctrl_pr(self.gains, x[0:2], self.offsets[self.index], x[3:5], used, ff, self.f_trim)
        pitch, roll = tilt_of(u, yaw, self.max_tilt) if math.isfinite(yaw) else (0.0, 0.0)
        height = vio.get("height")
        climb = self.altitude.update(x[2] if height is None else float(height), dt)
        self.last_t = t
        state = {"position": x[0:3], "velocity": [x[3] + vr[0], x[4] + vr[1], x[5]],
                 "covariance": [c for row in self.filter.p for c in row],
                 "position_measured": accepted is not None, "obs_ratio": obs_ratio}
        if self.hold:
            state["localized"] = self.fixed  # neighbours leave us out until the first fix
        ppd, rc = self.rc["percent_per_degree"], self.rc
        cmd = {"tilt": [pitch, roll], "vertical_speed": climb, "yaw_rate": 0.0,
               "rc": [rc_percent(roll * DEG_PER_RAD * ppd), rc_percent(pitch * DEG_PER_RAD * ppd),
                      rc_percent(100.0 * climb / rc["vertical_speed_full_scale_m_s"]),
                      rc_percent(100.0 * (0.0 * DEG_PER_RAD) / rc["yaw_rate_full_scale_deg_s"])]}
        return state, cmd


# ---------------------------------------------------------------- the lockstep schedule
class Lockstep:
    """What tick k waits for and which neighbour states it uses (lockstep.rs, links.rs)."""

    def __init__(self, names, me, static_graph):
        self.names, self.me, self.static = names, me, static_graph
        self.next = 0
        self.detections, self.vio, self.clock_topology, self.graphs = {}, {}, {}, {}
        self.states = [{} for _ in names]  # per robot: tick -> p̂ x-y, None while not localized
        self.last, self.prev_state = None, None  # (tick, state bytes, cmd bytes); state bytes

    def take(self, tag, msg):
        """One judged input; returns a drop reason, "resend" (the sim repeats a tick) or None."""
        k = msg["header"]["tick"]
        if tag == "detections":
            if k < self.next:
                return "resend" if self.last and self.last[0] == k else "duplicate_tick"
            return self.keep(self.detections, k, msg)
        if tag == "vio":
            return "duplicate_tick" if k < self.next else self.keep(self.vio, k, msg)
        if tag == "clock":
            if msg["tick"] >= self.next:
                self.clock_topology[msg["tick"]] = msg.get("topology_tick")
            return None
        if tag == "topology":
            return self.on_topology(msg)
        if k + 1 < self.next:
            return "stale_tick"
        # A neighbour still on its prior x̂_0 = 0 would pull the team toward the landmark.
        xy = None if msg.get("localized") is False else [float(v) for v in msg["position"][:2]]
        return self.keep(self.states[self.names.index(msg["header"]["robot"])], k, xy)

    @staticmethod
    def keep(book, k, value):
        if k in book:
            return "duplicate_tick"
        book[k] = value
        return None

    def on_topology(self, msg):
        n, robots, adj = len(self.names), msg["robots"], [float(v) for v in msg["adjacency"]]
        if len(robots) != n or len(adj) != n * n or sorted(robots) != sorted(self.names):
            return "topology_mismatch"
        if not finite(adj) or min(adj, default=0.0) < 0.0:
            return "bad_weights"
        order, rows = [self.names.index(r) for r in robots], [[0.0] * n for _ in range(n)]
        for a, i in enumerate(order):
            for b, j in enumerate(order):
                rows[i][j] = adj[a * n + b] if i != j else 0.0  # the diagonal is ignored
        self.graphs[msg["header"]["tick"]] = rows
        return None

    def graph(self, k):
        if k not in self.clock_topology:
            return None
        first = self.clock_topology[k]
        return self.static if first is None else self.graphs.get(first)

    def ready(self):
        """The neighbour states [(j, a_ij, p̂_j)] of the next tick, or None while it waits."""
        k, g = self.next, self.graph(self.next)
        if k not in self.detections or k not in self.vio or g is None:
            return None
        row = g[self.me]
        wanted = [j for j in range(len(self.names)) if row[j] > 0.0] if k > 0 else []
        if any(k - 1 not in self.states[j] for j in wanted):
            return None
        return [(j, row[j], self.states[j][k - 1]) for j in wanted if self.states[j][k - 1] is not None]

    def done(self, k, state_bytes, cmd_bytes):
        """Tick k went out: keep its bytes for a resend and forget what k + 1 does not need."""
        self.prev_state = self.last[1] if self.last else None
        self.last, self.next = (k, state_bytes, cmd_bytes), k + 1
        for s in self.states:
            for tick in [t for t in s if t < k]:
                del s[tick]
        self.clock_topology = {t: v for t, v in self.clock_topology.items() if t > k}
        if self.clock_topology.get(k + 1) is not None:
            self.graphs = {t: g for t, g in self.graphs.items() if t >= self.clock_topology[k + 1]}

    def missing(self):
        k, g = self.next, self.graph(self.next)
        what = [f"{name} of tick {k}" for name, book in (("detections", self.detections), ("vio", self.vio))
                if k not in book]
        if g is None:
            what.append(f"topology of tick {self.clock_topology[k]}" if k in self.clock_topology
                        else f"clock of tick {k}")
        elif k > 0:
            what += [f"state of {self.names[j]} for tick {k - 1}" for j in range(len(self.names))
                     if g[self.me][j] > 0.0 and k - 1 not in self.states[j]]
        return ", ".join(what) or "nothing missing"


# ---------------------------------------------------------------- the bus
def zenoh_config(zenoh, args, exp):
    """Client mode, multicast scouting off, the given endpoints; on a secure bus the role's file."""
    mode, file = exp.get("security", {}).get("mode", "none"), args.zenoh_config
    if mode != "none" and file is None:
        creds = args.credentials or exp["security"].get("credentials")
        if creds is None:
            fail(f"[security] mode = {mode!r} and no credentials: give --credentials DIR")
        file = os.path.join(creds, f"agent-{args.robot}", f"zenoh-{mode}.json5")
    if file is not None and not os.path.isfile(file):
        fail(f"no Zenoh configuration {file} (advswarm keys init makes it)")
    conf = zenoh.Config.from_file(file) if file else zenoh.Config()
    if args.zenoh_config is None:  # as the Rust nodes: wait up to 30 s for the router
        conf.insert_json5("connect/timeout_ms", "30000")
    endpoints = args.connect or exp.get("network", {}).get("connect", [])
    if not endpoints:
        fail("no router endpoint: give --connect EP")
    if mode == "tls":
        endpoints = ["tls/" + e[4:] if e.startswith("tcp/") else e for e in endpoints]
    conf.insert_json5("mode", '"client"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    conf.insert_json5("connect/endpoints", json.dumps(endpoints))
    return conf


def well_formed(tag, m):
    """The CBOR shapes of docs/wire.md that this agent reads (what the Rust decoder insists on)."""
    def num(v):
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    def nums(v, n=None):
        return isinstance(v, list) and (n is None or len(v) == n) and all(num(x) for x in v)

    def whole(v, optional=False):
        return (optional and v is None) or (isinstance(v, int) and not isinstance(v, bool))
    return {
        "detections": lambda: whole(m["image_width"]) and whole(m["image_height"]) and all(
            whole(b["class"]) and num(b["conf"]) and nums(b["xywh"], 4) for b in m.get("boxes") or []),
        "vio": lambda: nums(m["velocity"], 3) and nums(m["attitude"], 4)
        and (m.get("height") is None or num(m["height"])),
        "state": lambda: nums(m["position"], 3) and isinstance(m.get("localized", True), bool),
        "clock": lambda: whole(m["tick"]) and isinstance(m["stop"], bool)
        and whole(m.get("topology_tick"), optional=True),
        "topology": lambda: all(isinstance(r, str) for r in m["robots"]) and nums(m["adjacency"]),
    }[tag]()


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", required=True)
    ap.add_argument("--config", required=True)
    ap.add_argument("--seed", type=int, help="accepted; this agent draws nothing")
    ap.add_argument("--run-id", type=int, default=0)
    ap.add_argument("--out", help="the run's directory (this agent writes nothing there)")
    ap.add_argument("--connect", action="append", default=[])
    ap.add_argument("--credentials")
    ap.add_argument("--zenoh-config")
    args = ap.parse_args()
    try:
        with open(args.config, "rb") as f:
            exp = tomllib.load(f)
    except (OSError, tomllib.TOMLDecodeError) as err:
        fail(f"cannot read {args.config}: {err}")
    e, names = exp.get("experiment", {}), [r["name"] for r in exp.get("robots", [])]
    if args.robot not in names:
        fail(f"robot {args.robot!r} is not in {args.config} (robots {names})")
    if e.get("clock", "lockstep") != "lockstep":
        fail('only [experiment] clock = "lockstep" is supported')
    if exp.get("perception", {}).get("source", "detector") != "oracle":
        fail('[perception] source must be "oracle": this agent runs no detector')
    for part in ("defence", "faults"):
        if part in exp:
            print(f"agent.py: warning: [{part}] is not implemented here", file=sys.stderr)
    me, swarm, run, dt, jittered = names.index(args.robot), e.get("swarm", "lab"), args.run_id, \
        e.get("dt_s", 0.035), "dt_jitter" in e
    topic = "detections_attacked" if args.robot in exp.get("attack", {}).get("targets", []) \
        else exp.get("agent", {}).get("detections_topic", "detections")
    stall_s = exp.get("agent", {}).get("stall_timeout_s", 20.0)
    n, adj = len(names), exp.get("topology", {}).get("adjacency")
    static = [[0.0 if i == j else float(adj[i][j]) if adj else 1.0 for j in range(n)] for i in range(n)]
    pipeline, sched = Pipeline(exp, me), Lockstep(names, me, static)
    if exp.get("security", {}).get("mode") == "tls":
        os.environ.setdefault("ZENOH_RUNTIME", TLS_RUNTIME)  # before Zenoh starts its runtime
    import zenoh

    try:
        session = zenoh.open(zenoh_config(zenoh, args, exp))
    except Exception as err:  # zenoh.ZError: no router there, or it refused us
        fail(f"cannot open a Zenoh session (connect {args.connect}): {err}")
    stopped, inbox, drops = [], queue.Queue(), {}
    for s in (signal.SIGTERM, signal.SIGINT):
        signal.signal(s, lambda num, _: stopped.append(num))
    prefix, robot = f"advswarm/{swarm}", args.robot
    keys = [("clock", f"{prefix}/clock"), ("topology", f"{prefix}/topology"),
            ("vio", f"{prefix}/{robot}/vio"), ("detections", f"{prefix}/{robot}/{topic}")]
    keys += [("state", f"{prefix}/{r}/state") for r in names if r != robot]
    subs = [session.declare_subscriber(key, lambda s, tag=tag: inbox.put(
        (tag, str(s.key_expr), s.payload.to_bytes()))) for tag, key in keys]
    block = zenoh.CongestionControl.BLOCK
    pub_state = session.declare_publisher(f"{prefix}/{robot}/state", congestion_control=block)
    pub_cmd = session.declare_publisher(f"{prefix}/{robot}/cmd", congestion_control=block)
    # Declared after the subscriptions: the simulator starts tick 0 once every token is up.
    # Scoped to this run: a token of another run satisfies no wait of this one.
    token = session.liveliness().declare_token(f"{prefix}/{robot}/alive/{args.run_id}")

    def drop(reason):
        drops[reason] = drops.get(reason, 0) + 1

    def judge(tag, key, payload):
        """Decodes and checks one sample as nodes/src/agent/inputs.rs; None: dropped, counted."""
        try:
            msg = cbor2.loads(payload)
            h = msg["header"]
            if h["schema"] != 1:
                return drop("wrong_schema")
            if h.get("run", 0) != run:
                return drop("other_run")
            if not (isinstance(h["robot"], str) and well_formed(tag, msg)):
                return drop("undecodable")
            k, stamp = msg["tick"] if tag == "clock" else h["tick"], h["stamp_ns"]
            if not (isinstance(k, int) and isinstance(stamp, int)):
                return drop("undecodable")
        except Exception:  # not CBOR, not a map, no header
            return drop("undecodable")
        if tag == "clock" and msg["stop"]:
            return msg  # the stop is never outside the window
        if tag in ("vio", "detections") and h["robot"] != robot:
            return drop("wrong_robot")
        if tag == "state" and h["robot"] not in names:
            return drop("unknown_robot")
        if tag == "state" and key.split("/")[2] != h["robot"]:
            return drop("key_mismatch")  # one robot may not speak for another
        if tag == "state" and not finite(msg["position"][:2]):
            return drop("non_finite")
        if k > sched.next + FUTURE_WINDOW:
            return drop("future_tick")
        if tag != "topology" and not jittered and stamp != math.floor(k * dt * 1e9 + 0.5):
            return drop("bad_stamp")  # lockstep: exactly the tick's stamp, round(t_k 1e9)
        return msg

    def header(k, stamp):
        return {"schema": 1, "swarm": swarm, "robot": robot, "tick": k, "stamp_ns": stamp, "run": run}

    def run_ready_ticks():
        while (neighbours := sched.ready()) is not None:
            k = sched.next
            d, v = sched.detections.pop(k), sched.vio.pop(k)
            stamp = d["header"]["stamp_ns"]
            factors = pipeline.scale(d["image_width"], d["image_height"])
            if factors is None:
                drop("image_size")
            sx, sy = factors or (1.0, 1.0)
            boxes = [(b["class"], float(b["conf"]), [float(b["xywh"][0]) * sx, float(b["xywh"][1]) * sy,
                                                    float(b["xywh"][2]) * sx, float(b["xywh"][3]) * sy])
                     for b in (d.get("boxes") or [])] if factors else []
            state, cmd = pipeline.tick(k, stamp * 1e-9, boxes, v, neighbours)
            state_bytes = cbor2.dumps({"header": header(k, stamp), **state})
            cmd_bytes = cbor2.dumps({"header": header(k, stamp), **cmd})
            pub_state.put(state_bytes)  # state before cmd: the simulator advances on the cmds
            pub_cmd.put(cmd_bytes)
            sched.done(k, state_bytes, cmd_bytes)

    code, last_progress = 0, time.monotonic()
    try:
        while not stopped:
            try:
                tag, key, payload = inbox.get(timeout=0.2)
                msg = judge(tag, key, payload)
            except queue.Empty:
                msg = None
            if msg is not None and tag == "clock" and msg["stop"]:
                break
            if msg is not None:
                reason, before = sched.take(tag, msg), sched.next
                if reason == "resend":  # the sim repeated tick k (outputs.rs resend)
                    if sched.prev_state:  # a neighbour one tick behind needs the state before
                        pub_state.put(sched.prev_state)
                    pub_state.put(sched.last[1])
                    pub_cmd.put(sched.last[2])
                    reason = "duplicate_tick"
                if reason:
                    drop(reason)
                run_ready_ticks()
                if sched.next != before:
                    last_progress = time.monotonic()
            if time.monotonic() - last_progress > stall_s:
                print(f"agent.py: error: {robot}: no progress for {stall_s:.0f} s at tick {sched.next} "
                      f"(waiting for {sched.missing()})", file=sys.stderr)
                code = 1
                break
    finally:
        token.undeclare()
        for s in subs:
            s.undeclare()
        session.close()
    why = f"signal {stopped[0]}" if stopped else "a stall" if code else "the stop clock"
    print(f"agent.py: {robot}: {sched.next} ticks, ended by {why}; dropped {drops or 'nothing'}",
          file=sys.stderr)
    return code


if __name__ == "__main__":
    sys.exit(main())
