//! Flight dynamics (eq. ol_sys__ with the attitude and vertical-speed lags) against closed forms.

mod common;

use advswarm_agent::coordination::GRAVITY;
use advswarm_sim::World;
use common::{fly, one, quiet, spec};

const TAU_ATT: f64 = 0.1;
const TAU_Z: f64 = 0.2;

#[test]
fn hover_with_zero_command_and_no_noise_stays_put() {
    let cfg = quiet();
    let start = [-1.3, 0.7, 0.9];
    let mut w = one(&cfg, start, 0.6);
    fly(&mut w, 1000, 0.02, [0; 4]);
    let t = w.truth(0).unwrap();
    for (k, (p, v)) in t.position.iter().zip(&t.velocity).enumerate() {
        assert!((p - start[k]).abs() < 1e-12, "axis {k}: {:?}", t.position);
        assert!(v.abs() < 1e-12);
    }
    assert!((w.time() - 20.0).abs() < 1e-9);
    assert_eq!(w.ground_contacts(0), Some(0));
}

/// θ(t) = θc (1 − e^{−t/τ}); v(t) = g θc (t − τ (1 − e^{−t/τ}));
/// x(t) = g θc (t²/2 − τ t + τ² (1 − e^{−t/τ})) for a step command θc from rest at yaw 0.
fn analytic(theta_c: f64, t: f64) -> (f64, f64, f64) {
    let e = 1.0 - (-t / TAU_ATT).exp();
    let th = theta_c * e;
    let v = GRAVITY * theta_c * (t - TAU_ATT * e);
    let x = GRAVITY * theta_c * (t * t / 2.0 - TAU_ATT * t + TAU_ATT * TAU_ATT * e);
    (th, v, x)
}

#[test]
fn constant_pitch_follows_the_lagged_double_integrator() {
    let cfg = quiet();
    let mut w = one(&cfg, [-3.0, 0.0, 1.0], 0.0);
    // rc pitch +50 → 5° (10 % per degree), linear model a_x = g Δθ.
    let theta_c = 5f64.to_radians();
    let mut worst = 0.0f64;
    for k in 1..=150 {
        w.step(0.02, &[[0, 50, 0, 0]]).unwrap();
        let t = 0.02 * k as f64;
        let (th, v, x) = analytic(theta_c, t);
        let s = w.state(0).unwrap();
        // The tilt lag is solved exactly: only rounding remains.
        assert!((s.tilt.pitch - th).abs() < 1e-14, "t {t}: tilt {} vs {th}", s.tilt.pitch);
        assert!((s.velocity.x - v).abs() < 1e-9, "t {t}: v {} vs {v}", s.velocity.x);
        worst = worst.max((s.position.x - (-3.0 + x)).abs());
        // Nothing leaks into y, z or roll.
        assert_eq!((s.position.y, s.position.z, s.tilt.roll), (0.0, 1.0, 0.0));
    }
    // RK4 with 5 ms sub-steps against a 100 ms exponential: the local error is of order
    // g θc h⁵/τ⁴ / 2880 ≈ 1e-11 m, about 1e-9 m after 600 sub-steps.
    assert!(worst < 1e-8, "worst position error {worst}");
    // Sanity of the closed form itself: after 3 s x ≈ g θc (4.5 − 0.3 + 0.01) = 0.85608 · 4.21 ≈ 3.6041 m.
    assert!((w.truth(0).unwrap().position[0] + 3.0 - 3.6041).abs() < 1e-4);
}

#[test]
fn finer_sub_steps_shrink_the_error() {
    let mut coarse_cfg = quiet();
    coarse_cfg.max_substep = 0.02;
    let mut fine_cfg = quiet();
    fine_cfg.max_substep = 0.001;
    let err = |cfg| {
        let mut w = one(cfg, [0.0, 0.0, 1.0], 0.0);
        fly(&mut w, 25, 0.02, [0, 50, 0, 0]);
        (w.truth(0).unwrap().position[0] - analytic(5f64.to_radians(), 0.5).2).abs()
    };
    let (coarse, fine) = (err(&coarse_cfg), err(&fine_cfg));
    assert!(coarse > 0.0 && coarse < 1e-6, "coarse {coarse}");
    assert!(fine < coarse / 100.0, "fine {fine}, coarse {coarse}");
}

#[test]
fn roll_right_accelerates_toward_minus_y_at_yaw_zero() {
    let mut w = one(&quiet(), [-2.0, 0.0, 1.0], 0.0);
    fly(&mut w, 50, 0.02, [50, 0, 0, 0]);
    let t = w.truth(0).unwrap();
    let (_, v, y) = analytic(5f64.to_radians(), 1.0);
    assert!((t.position[1] + y).abs() < 1e-8, "y {}", t.position[1]);
    assert!((t.velocity[1] + v).abs() < 1e-9);
    assert_eq!(t.position[0], -2.0);
}

#[test]
fn pitch_forward_at_yaw_ninety_degrees_accelerates_toward_plus_y() {
    let mut w = one(&quiet(), [0.0, 0.0, 1.0], std::f64::consts::FRAC_PI_2);
    fly(&mut w, 50, 0.02, [0, 50, 0, 0]);
    let t = w.truth(0).unwrap();
    let (_, _, d) = analytic(5f64.to_radians(), 1.0);
    assert!((t.position[1] - d).abs() < 1e-8, "{:?}", t.position);
    assert!(t.position[0].abs() < 1e-12);
}

#[test]
fn yaw_integrates_the_rate_and_positive_rc_turns_clockwise() {
    let mut w = one(&quiet(), [0.0, 0.0, 1.0], 0.0);
    // +50 % = 50 °/s clockwise from above = −50 °/s in FLU.
    fly(&mut w, 50, 0.02, [0, 0, 0, 50]);
    let yaw = w.state(0).unwrap().yaw;
    assert!((yaw + 50f64.to_radians()).abs() < 1e-12, "yaw {yaw}");
    // Wraps rather than growing without bound: 5 s at −100 °/s is −500°, i.e. −140°.
    fly(&mut w, 225, 0.02, [0, 0, 0, 100]);
    let yaw = w.state(0).unwrap().yaw;
    assert!((yaw - (-50.0 - 450.0 + 360.0f64).to_radians()).abs() < 1e-9, "yaw {yaw}");
}

#[test]
fn tilt_never_exceeds_ten_degrees() {
    let limit = 10f64.to_radians();
    // Full stick, and an rc scale (5 %/°) under which full stick asks for 20°.
    for ppd in [10.0, 5.0] {
        let mut cfg = quiet();
        cfg.dynamics.rc.percent_per_degree = ppd;
        let mut w = one(&cfg, [0.0, 0.0, 1.0], 0.0);
        for k in 0..200 {
            let rc = if k < 100 { [100, -128, 0, 0] } else { [-100, 127, 0, 0] };
            w.step(0.02, &[rc]).unwrap();
            let tilt = w.state(0).unwrap().tilt;
            assert!(tilt.pitch.abs() <= limit && tilt.roll.abs() <= limit, "{tilt:?}");
        }
        let tilt = w.state(0).unwrap().tilt;
        // 2 s = 20 τ after the reversal: the residual is 20° · e^{−20} ≈ 7e-10 rad.
        assert!((tilt.pitch - limit).abs() < 1e-8 && (tilt.roll + limit).abs() < 1e-8);
    }
}

#[test]
fn full_throttle_climbs_at_one_metre_per_second_after_the_lag() {
    let mut w = one(&quiet(), [0.0, 0.0, 0.5], 0.0);
    fly(&mut w, 100, 0.02, [0, 0, 100, 0]);
    let t = w.truth(0).unwrap();
    // v_z(t) = 1 − e^{−t/τ_z}, z(t) = z0 + t − τ_z (1 − e^{−t/τ_z}); exact up to rounding.
    let e = 1.0 - (-2.0 / TAU_Z).exp();
    assert!((t.velocity[2] - e).abs() < 1e-12, "vz {}", t.velocity[2]);
    assert!((t.velocity[2] - 1.0).abs() < 1e-4);
    assert!((t.position[2] - (0.5 + 2.0 - TAU_Z * e)).abs() < 1e-12);
}

#[test]
fn the_ground_clamps_height_and_counts_contacts() {
    let mut w = one(&quiet(), [0.0, 0.0, 0.3], 0.0);
    let mut contacts = 0;
    for _ in 0..100 {
        w.step(0.02, &[[0, 0, -100, 0]]).unwrap();
        let t = w.truth(0).unwrap();
        assert!(t.position[2] >= 0.0);
        contacts += u64::from(w.on_ground(0).unwrap());
    }
    let t = w.truth(0).unwrap();
    assert_eq!((t.position[2], t.velocity[2]), (0.0, 0.0));
    assert!(contacts > 50, "{contacts}");
    assert_eq!(w.ground_contacts(0), Some(contacts));
    // Taking off again clears the flag.
    w.step(0.5, &[[0, 0, 100, 0]]).unwrap();
    assert_eq!(w.on_ground(0), Some(false));
    assert!(w.truth(0).unwrap().position[2] > 0.0);
}

#[test]
fn constant_wind_acts_as_an_acceleration() {
    let mut cfg = quiet();
    cfg.wind.constant = [0.2, -0.1, 0.0];
    let mut w = one(&cfg, [0.0, 0.0, 1.0], 0.0);
    fly(&mut w, 100, 0.02, [0; 4]);
    let t = w.truth(0).unwrap();
    // x = ½ a t², exact for a constant force.
    assert!((t.position[0] - 0.5 * 0.2 * 4.0).abs() < 1e-12);
    assert!((t.position[1] + 0.5 * 0.1 * 4.0).abs() < 1e-12);
}

#[test]
fn linear_drag_gives_a_terminal_velocity() {
    let mut cfg = quiet();
    cfg.dynamics.drag = 0.5;
    let mut w = one(&cfg, [0.0, 0.0, 1.0], 0.0);
    fly(&mut w, 2000, 0.02, [0, 100, 0, 0]);
    // v∞ = g Δθ / c.
    let v_inf = GRAVITY * 10f64.to_radians() / 0.5;
    assert!((w.truth(0).unwrap().velocity[0] - v_inf).abs() < 1e-6);
}

#[test]
fn process_noise_is_a_velocity_random_walk_whatever_the_sub_step() {
    // σ_a is an intensity: Var v_x(t) = σ_a² t for any sub-step length.
    let n = 1000;
    let drones: Vec<_> = (0..n).map(|i| spec(&format!("d{i}"), [0.0, 0.0, 1.0], 0.0)).collect();
    for max_substep in [0.005, 0.002] {
        let mut cfg = quiet();
        cfg.max_substep = max_substep;
        cfg.dynamics.accel_noise_xy = 0.05;
        let mut w = World::new(&cfg, &drones, 11).unwrap();
        fly(&mut w, 50, 0.02, [0; 4]);
        let var = (0..n).map(|i| w.truth(i).unwrap().velocity[0].powi(2)).sum::<f64>() / n as f64;
        let expected = 0.05f64.powi(2) * 1.0;
        assert!((var / expected - 1.0).abs() < 0.15, "substep {max_substep}: {var} vs {expected}");
    }
}
