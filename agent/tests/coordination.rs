//! Tests of the coordination layer (paper Sec. II-E, eq. ctrl_pr, eq. ol_sys__, Sec. IV parameters).
//! Expected numbers are derived by hand in the comments.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use advswarm_agent::coordination::{
    AltitudePid, AltitudePidConfig, AltitudeStatus, ConsensusController, ConsensusGains,
    ConsensusTerm, CoordinationError, GRAVITY, Neighbour, OwnEstimate, ReferenceVelocity,
    TelloRcConfig, Tilt, TiltSaturation, acceleration_from_tilt, neighbours_from_adjacency,
    reference_rc, tilt_from_acceleration, to_rc_percent, yaw_matrix,
};
use nalgebra::{DMatrix, Vector2, Vector3};
use proptest::prelude::*;
use serde::Deserialize;
use serde::de::value::{Error as ValueError, MapDeserializer};

fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

fn assert_close(a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() <= tol, "{a} vs {b} (tol {tol})");
}

fn assert_close2(a: &Vector2<f64>, b: &Vector2<f64>, tol: f64) {
    assert!((a - b).amax() <= tol, "{a:?} vs {b:?} (tol {tol})");
}

// ---------------------------------------------------------------- reference velocity (Sec. IV)

#[test]
fn reference_defaults_are_the_papers() {
    let r = ReferenceVelocity::default();
    assert_eq!(r.frequency, 0.1);
    assert_eq!(r.period_iterations, 500.0);
    let g = ConsensusGains::default();
    assert_eq!((g.alpha, g.gamma), (0.72828, 1.09242));
}

#[test]
fn reference_velocity_at_start_quarter_and_half_period() {
    let r = ReferenceVelocity::default();
    // k = 0: [0, 2π·0.1·cos 0] = [0, 0.6283185307].
    assert_close2(&r.velocity(0), &v(0.0, 0.628_318_530_7), 1e-10);
    // k = 125 = P/4: cos(π/2) = 0.
    assert_close2(&r.velocity(125), &v(0.0, 0.0), 1e-12);
    // k = 250 = P/2: cos π = −1 → −0.6283185307.
    assert_close2(&r.velocity(250), &v(0.0, -0.628_318_530_7), 1e-10);
    // Periodic in k with period 500.
    assert_close2(&r.velocity(125 + 500 * 7), &r.velocity(125), 1e-12);
}

#[test]
fn reference_rate_is_extremal_at_quarter_period() {
    let r = ReferenceVelocity::default();
    let ts = 0.035;
    // k = 125: −2π·0.1·(2π/500)·sin(π/2)/0.035 = −0.0078956835/0.035 = −0.2255909577 m/s².
    let at_quarter = r.rate(125, ts).unwrap();
    assert_eq!(at_quarter.x, 0.0);
    assert_close(at_quarter.y, -0.225_590_957_7, 1e-9);
    // k = 375: sin(3π/2) = −1 → +0.2255909577; k = 0: sin 0 = 0.
    assert_close(r.rate(375, ts).unwrap().y, 0.225_590_957_7, 1e-9);
    assert_close(r.rate(0, ts).unwrap().y, 0.0, 1e-15);
    // The extremum over a whole period.
    for k in 0..500 {
        assert!(r.rate(k, ts).unwrap().y.abs() <= at_quarter.y.abs() + 1e-15, "k = {k}");
    }
    // Divided by the actual T_s: halving T_s doubles the rate.
    assert_close(r.rate(125, ts / 2.0).unwrap().y, 2.0 * at_quarter.y, 1e-12);
}

#[test]
fn reference_rate_matches_finite_difference() {
    // (v(k+1) − v(k−1)) / (2 T_s) ≈ v̇_ref(k) (central difference, error O((2π/P)²)).
    let r = ReferenceVelocity::default();
    let ts = 0.02;
    for k in [1u64, 60, 125, 200, 333, 499] {
        let fd = (r.velocity(k + 1).y - r.velocity(k - 1).y) / (2.0 * ts);
        assert_close(r.rate(k, ts).unwrap().y, fd, 1e-4);
    }
}

#[test]
fn reference_rejects_bad_sample_time_and_parameters() {
    let r = ReferenceVelocity::default();
    assert!(matches!(r.rate(1, 0.0), Err(CoordinationError::NonPositiveSampleTime { .. })));
    assert!(matches!(r.rate(1, -0.1), Err(CoordinationError::NonPositiveSampleTime { .. })));
    assert!(matches!(r.rate(1, f64::NAN), Err(CoordinationError::NonFinite { .. })));
    assert!(r.rate(125, 1e-320).is_err(), "overflow to inf must be an error");
    let bad = ReferenceVelocity { frequency: 0.1, period_iterations: 0.0 };
    assert!(bad.validate().is_err());
    assert_eq!(bad.velocity(3), Vector2::zeros(), "documented safe output");
    assert!(bad.rate(3, 0.035).is_err());
}

// ---------------------------------------------------------------- consensus (eq. ctrl_pr)

fn two_robot_example() -> (OwnEstimate, Vector2<f64>, Neighbour) {
    // Robot 2 at (−0.5, 0.2) with p*_2 = (−0.9, 0); robot 1 at the origin with p*_1 = 0.
    let own = OwnEstimate::from_relative_velocity(v(-0.5, 0.2), Vector2::zeros());
    (own, v(-0.9, 0.0), Neighbour::new(1.0, v(0.0, 0.0), v(0.0, 0.0)))
}

#[test]
fn consensus_two_robots_by_hand() {
    let (own, offset, n1) = two_robot_example();
    let ctrl = ConsensusController::default();
    // k = 0 → v̇_ref = 0 (sin 0).
    let ff = ReferenceVelocity::default().rate(0, 0.035).unwrap();
    let out = ctrl.control(&own, &offset, [n1], &ff).unwrap();
    // p̃_2 = (−0.5 + 0.9, 0.2) = (0.4, 0.2), p̃_1 = 0 → U_2 = (0.4, 0.2);
    // u_2 = −0.72828·(0.4, 0.2) = (−0.291312, −0.145656).
    assert_close2(&out.consensus, &v(0.4, 0.2), 1e-12);
    assert_close2(&out.u, &v(-0.291_312, -0.145_656), 1e-12);
    assert_eq!((out.contributing, out.skipped), (1, 0));

    // Robot 1's view: U_1 = −(0.4, 0.2) → u_1 = (+0.291312, +0.145656): the two pull together.
    let own1 = OwnEstimate::from_relative_velocity(v(0.0, 0.0), Vector2::zeros());
    let n2 = Neighbour::new(1.0, v(-0.5, 0.2), v(-0.9, 0.0));
    let out1 = ctrl.control(&own1, &Vector2::zeros(), [n2], &ff).unwrap();
    assert_close2(&out1.u, &v(0.291_312, 0.145_656), 1e-12);
}

#[test]
fn consensus_velocity_term_and_both_entry_points() {
    let (_, offset, n1) = two_robot_example();
    let ctrl = ConsensusController::default();
    // ṽ_2 = (0.1, −0.2): −γṽ = (−0.109242, 0.218484); u = (−0.291312 − 0.109242, −0.145656 + 0.218484)
    //                                                    = (−0.400554, 0.072828).
    let rel = OwnEstimate::from_relative_velocity(v(-0.5, 0.2), v(0.1, -0.2));
    let out = ctrl.control(&rel, &offset, [n1], &Vector2::zeros()).unwrap();
    assert_close2(&out.u, &v(-0.400_554, 0.072_828), 1e-12);
    // Same through the absolute-velocity entry point: v = ṽ + v_ref with v_ref(0) = (0, 0.6283).
    let v_ref = ReferenceVelocity::default().velocity(0);
    let abs = OwnEstimate::from_absolute_velocity(v(-0.5, 0.2), v(0.1, -0.2) + v_ref, v_ref);
    let out_abs = ctrl.control(&abs, &offset, [n1], &Vector2::zeros()).unwrap();
    assert_close2(&out_abs.u, &out.u, 1e-12);
    // And from the 3-D filter state (z ignored).
    let s3 = OwnEstimate::from_state3(&Vector3::new(-0.5, 0.2, 0.7), &Vector3::new(0.1, -0.2, 5.0));
    assert_eq!(s3, rel);
    // The feed-forward enters with a + sign.
    let ff = v(0.0, -0.225_590_957_7);
    let out_ff = ctrl.control(&rel, &offset, [n1], &ff).unwrap();
    assert_close2(&(out_ff.u - out.u), &ff, 1e-12);
}

#[test]
fn consensus_skips_nan_neighbours_and_ignores_zero_weight() {
    let (own, offset, n1) = two_robot_example();
    let ctrl = ConsensusController::default();
    let clean = ctrl.control(&own, &offset, [n1], &Vector2::zeros()).unwrap();
    let neighbours = [
        n1,
        Neighbour::new(1.0, v(f64::NAN, 0.0), v(0.0, 0.0)), // NaN position: skipped
        Neighbour::new(1.0, v(0.0, 0.0), v(f64::INFINITY, 0.0)), // inf offset: skipped
        Neighbour::new(f64::NAN, v(1.0, 1.0), v(0.0, 0.0)), // NaN weight: skipped
        Neighbour::new(-1.0, v(1.0, 1.0), v(0.0, 0.0)),     // negative weight: skipped
        Neighbour::new(0.0, v(f64::NAN, f64::NAN), v(0.0, 0.0)), // no link: ignored, not counted
        Neighbour::new(0.0, v(5.0, 5.0), v(0.0, 0.0)),      // no link: contributes nothing
    ];
    // Borrowed items (&Neighbour) work as well as owned ones.
    let out = ctrl.control(&own, &offset, neighbours.iter(), &Vector2::zeros()).unwrap();
    assert_eq!(out.u, clean.u);
    assert!(out.u.iter().all(|c| c.is_finite()));
    assert_eq!((out.contributing, out.skipped), (1, 4));
}

#[test]
fn consensus_weights_scale_the_term() {
    // U = Σ a_ij(p̃_i − p̃_j): a weight of 0.5 halves robot 1's pull: (0.2, 0.1).
    let (_, offset, _) = two_robot_example();
    let term = ConsensusTerm::compute(
        &v(-0.5, 0.2),
        &offset,
        [Neighbour::new(0.5, v(0.0, 0.0), v(0.0, 0.0))],
    )
    .unwrap();
    assert_close2(&term.value, &v(0.2, 0.1), 1e-12);
    // No neighbour at all: U = 0 and u = −γṽ + v̇_ref.
    let none: [Neighbour; 0] = [];
    let own = OwnEstimate::from_relative_velocity(v(3.0, 3.0), v(1.0, 0.0));
    let out = ConsensusController::default().control(&own, &offset, none, &v(0.0, 0.5)).unwrap();
    assert_close2(&out.u, &v(-1.09242, 0.5), 1e-12);
}

#[test]
fn consensus_rejects_bad_own_input_and_gains() {
    let ctrl = ConsensusController::default();
    let n: [Neighbour; 0] = [];
    let nan_pos = OwnEstimate::from_relative_velocity(v(f64::NAN, 0.0), Vector2::zeros());
    assert!(matches!(
        ctrl.control(&nan_pos, &Vector2::zeros(), n, &Vector2::zeros()),
        Err(CoordinationError::NonFinite { .. })
    ));
    let ok = OwnEstimate::from_relative_velocity(Vector2::zeros(), Vector2::zeros());
    let nan_vel = OwnEstimate::from_relative_velocity(Vector2::zeros(), v(0.0, f64::INFINITY));
    assert!(ctrl.control(&nan_vel, &Vector2::zeros(), n, &Vector2::zeros()).is_err());
    assert!(ctrl.control(&ok, &v(f64::NAN, 0.0), n, &Vector2::zeros()).is_err());
    assert!(ctrl.control(&ok, &Vector2::zeros(), n, &v(0.0, f64::NAN)).is_err());
    assert!(ConsensusController::new(ConsensusGains { alpha: -1.0, gamma: 1.0 }).is_err());
    assert!(ConsensusController::new(ConsensusGains { alpha: 1.0, gamma: f64::NAN }).is_err());
}

#[test]
fn adjacency_sizes_are_checked() {
    let pos = [v(0.0, 0.0), v(1.0, 0.0)];
    let off = [v(0.0, 0.0), v(-0.9, 0.0)];
    let a3 = DMatrix::<f64>::from_element(3, 3, 1.0);
    assert!(matches!(
        neighbours_from_adjacency(0, &a3, &pos, &off),
        Err(CoordinationError::SizeMismatch { .. })
    ));
    let a23 = DMatrix::<f64>::from_element(2, 3, 1.0);
    assert!(matches!(
        neighbours_from_adjacency(0, &a23, &pos, &off),
        Err(CoordinationError::SizeMismatch { .. })
    ));
    let a2 = DMatrix::<f64>::from_row_slice(2, 2, &[7.0, 1.0, 0.0, 7.0]);
    assert!(matches!(
        neighbours_from_adjacency(0, &a2, &pos, &off[..1]),
        Err(CoordinationError::SizeMismatch { .. })
    ));
    assert!(matches!(
        neighbours_from_adjacency(2, &a2, &pos, &off),
        Err(CoordinationError::IndexOutOfRange { .. })
    ));
    // Row 0: one neighbour (j = 1) with a_01 = 1; the diagonal 7 is ignored. Row 1: a_10 = 0.
    let n0 = neighbours_from_adjacency(0, &a2, &pos, &off).unwrap();
    assert_eq!(n0, vec![Neighbour::new(1.0, v(1.0, 0.0), v(-0.9, 0.0))]);
    let n1 = neighbours_from_adjacency(1, &a2, &pos, &off).unwrap();
    assert_eq!(n1[0].weight, 0.0);
}

#[test]
fn gains_deserialize_with_deny_unknown_fields() {
    let ok = ConsensusGains::deserialize(MapDeserializer::<_, ValueError>::new(
        [("alpha", 0.5), ("gamma", 2.0)].into_iter(),
    ))
    .unwrap();
    assert_eq!(ok, ConsensusGains { alpha: 0.5, gamma: 2.0 });
    let unknown = ConsensusGains::deserialize(MapDeserializer::<_, ValueError>::new(
        [("alpha", 0.5), ("gamma", 2.0), ("beta", 1.0)].into_iter(),
    ));
    assert!(unknown.is_err());
}

// ---------------------------------------------------------------- closed loop

/// Two double integrators (eq. ol_sys__ in the x-y plane) driven by eq. ctrl_pr, Euler with
/// T_s = 0.035 s, a_12 = a_21 = 1, the paper's 1000 iterations. Returns final (p, v) of both.
fn simulate(
    p0: [Vector2<f64>; 2],
    v0: [Vector2<f64>; 2],
    iterations: u64,
) -> ([Vector2<f64>; 2], [Vector2<f64>; 2]) {
    let ts = 0.035;
    let ctrl = ConsensusController::default();
    let reference = ReferenceVelocity::default();
    let offsets = [v(0.0, 0.0), v(-0.9, 0.0)];
    let adjacency = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 1.0, 0.0]);
    let (mut p, mut vel) = (p0, v0);
    for k in 0..iterations {
        let v_ref = reference.velocity(k);
        let ff = reference.rate(k, ts).unwrap();
        let mut u = [Vector2::zeros(); 2];
        for i in 0..2 {
            let neighbours = neighbours_from_adjacency(i, &adjacency, &p, &offsets).unwrap();
            let own = OwnEstimate::from_absolute_velocity(p[i], vel[i], v_ref);
            u[i] = ctrl.control(&own, &offsets[i], &neighbours, &ff).unwrap().u;
        }
        for i in 0..2 {
            p[i] += ts * vel[i];
            vel[i] += ts * u[i];
        }
    }
    (p, vel)
}

#[test]
fn closed_loop_converges_from_the_hand_example() {
    let (p, vel) = simulate([v(0.0, 0.0), v(-0.5, 0.2)], [Vector2::zeros(); 2], 1000);
    // Difference mode: s² + γ s + 2α = 0 → Re s = −0.546 1/s, 35 s → e^{−19}: converged.
    assert_close2(&(p[1] - p[0]), &v(-0.9, 0.0), 1e-4);
    // Velocity tracking error ~ (second difference of v_ref ≈ 5e-5 per step)/(γ T_s) ≈ 1.3e-3.
    let v_ref = ReferenceVelocity::default().velocity(1000);
    for vi in vel {
        assert_close2(&vi, &v_ref, 1e-2);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn closed_loop_reaches_formation_and_tracks_reference(
        x1 in -5.0..5.0f64, y1 in -5.0..5.0f64, x2 in -5.0..5.0f64, y2 in -5.0..5.0f64,
        vx1 in -2.0..2.0f64, vy1 in -2.0..2.0f64, vx2 in -2.0..2.0f64, vy2 in -2.0..2.0f64,
    ) {
        let (p, vel) = simulate([v(x1, y1), v(x2, y2)], [v(vx1, vy1), v(vx2, vy2)], 1000);
        let err = (p[1] - p[0]) - v(-0.9, 0.0);
        prop_assert!(err.norm() < 1e-3, "formation error {err:?}");
        let v_ref = ReferenceVelocity::default().velocity(1000);
        prop_assert!((vel[0] - v_ref).norm() < 1e-2 && (vel[1] - v_ref).norm() < 1e-2);
    }

    #[test]
    fn yaw_matrix_is_an_involution(psi in -10.0..10.0f64) {
        let r = yaw_matrix(psi);
        prop_assert!((r * r - nalgebra::Matrix2::identity()).amax() < 1e-12);
        prop_assert!((r.determinant() + 1.0).abs() < 1e-12);
    }

    #[test]
    fn tilt_round_trip(ux in -20.0..20.0f64, uy in -20.0..20.0f64, psi in -7.0..7.0f64) {
        let u = v(ux, uy);
        let t = tilt_from_acceleration(&u, psi).unwrap();
        let back = acceleration_from_tilt(&t, psi).unwrap();
        prop_assert!((back - u).amax() < 1e-12);
    }

    #[test]
    fn paper_path_equals_reference_path_at_zero_yaw(
        ux in -5.0..5.0f64, uy in -5.0..5.0f64, vx in -1.0..1.0f64, vy in -1.0..1.0f64, ff in -0.3..0.3f64,
    ) {
        // With ψ = 0 and v̇_ref,x = 0, eq. ctrl_pr → eq. ol_sys__ → rc equals the reference formula.
        let gains = ConsensusGains::default();
        let cfg = TelloRcConfig::default();
        let consensus = v(ux, uy);
        let v_tilde = v(vx, vy);
        let u = -gains.alpha * consensus - gains.gamma * v_tilde + v(0.0, ff);
        let paper = cfg.from_tilt(&tilt_from_acceleration(&u, 0.0).unwrap(), 0.1, 0.0);
        let reference = reference_rc(&cfg, &gains, &consensus, &v_tilde, ff, 0.1);
        // R(0) = diag(1, −1) is exact in floating point, so the two paths agree exactly.
        prop_assert_eq!(paper, reference);
    }
}

// ---------------------------------------------------------------- tilt (eq. ol_sys__)

#[test]
fn gravity_is_the_references_value() {
    assert_eq!(GRAVITY, 9.81);
}

#[test]
fn tilt_at_zero_yaw_by_hand() {
    // ψ = 0: R = diag(1, −1). u = (0.981, −1.962) → Δθ = 0.981/9.81 = 0.1, Δφ = +1.962/9.81 = 0.2:
    // accelerating toward +x pitches forward; toward −y (right in FLU) rolls right.
    let t = tilt_from_acceleration(&v(0.981, -1.962), 0.0).unwrap();
    assert_close(t.pitch, 0.1, 1e-12);
    assert_close(t.roll, 0.2, 1e-12);
    // Pure +y (left) acceleration needs a left roll: Δφ < 0.
    assert!(tilt_from_acceleration(&v(0.0, 1.0), 0.0).unwrap().roll < 0.0);
}

#[test]
fn tilt_at_quarter_turn_by_hand() {
    // ψ = π/2: R = [[0, 1], [1, 0]]: the nose points along world +y, the right side along +x.
    // u = (0.981, −1.962) → Δθ = u_y/g = −0.2, Δφ = u_x/g = 0.1.
    let t = tilt_from_acceleration(&v(0.981, -1.962), FRAC_PI_2).unwrap();
    assert_close(t.pitch, -0.2, 1e-12);
    assert_close(t.roll, 0.1, 1e-12);
    // The paper's printed matrix [[cos, sin], [cos, −cos]] would be singular here:
    // [[0, 1], [0, 0]]. Ours is not.
    let paper_typo = nalgebra::Matrix2::new(0.0, 1.0, 0.0, 0.0);
    assert!((yaw_matrix(FRAC_PI_2) - paper_typo).amax() > 0.5);
    assert_close(yaw_matrix(FRAC_PI_2).determinant(), -1.0, 1e-12);
}

#[test]
fn yaw_matrix_columns_are_forward_and_right() {
    let psi = 0.7;
    let r = yaw_matrix(psi);
    assert_close2(&r.column(0).into_owned(), &v(psi.cos(), psi.sin()), 1e-15);
    // Right = −left = −(−sin ψ, cos ψ).
    assert_close2(&r.column(1).into_owned(), &v(psi.sin(), -psi.cos()), 1e-15);
}

#[test]
fn tilt_rejects_non_finite_and_saturation_clamps() {
    assert!(tilt_from_acceleration(&v(f64::NAN, 0.0), 0.0).is_err());
    assert!(tilt_from_acceleration(&v(0.0, 0.0), f64::INFINITY).is_err());
    assert!(acceleration_from_tilt(&Tilt::new(f64::NAN, 0.0), 0.0).is_err());
    let sat = TiltSaturation::default();
    assert_close(sat.max_abs_rad, 10f64.to_radians(), 1e-15);
    let (t, changed) = sat.apply(&Tilt::new(0.5, -0.05));
    assert!(changed);
    assert_close(t.pitch, 10f64.to_radians(), 1e-15);
    assert_eq!(t.roll, -0.05);
    let (t, changed) = sat.apply(&Tilt::new(0.01, -0.02));
    assert!(!changed);
    assert_eq!(t, Tilt::new(0.01, -0.02));
    assert_eq!(sat.apply(&Tilt::new(f64::NAN, 0.01)), (Tilt::default(), true));
    let bad = TiltSaturation { max_abs_rad: f64::NAN };
    assert_eq!(bad.apply(&Tilt::new(0.01, 0.01)), (Tilt::default(), true));
}

// ---------------------------------------------------------------- Tello rc

#[test]
fn rc_rounds_half_to_even_then_clamps() {
    assert_eq!(to_rc_percent(12.5).0, 12);
    assert_eq!(to_rc_percent(13.5).0, 14);
    assert_eq!(to_rc_percent(-12.5).0, -12);
    assert_eq!(to_rc_percent(0.5).0, 0);
    assert_eq!(to_rc_percent(12.6).0, 13);
    // 100.4 rounds to 100: inside the range, not saturated. 100.5 → 100 (even), 101.0 → clamped.
    assert_eq!(to_rc_percent(100.4), (100, Default::default()));
    assert!(!to_rc_percent(100.5).1.saturated);
    assert!(to_rc_percent(101.0).1.saturated);
    assert_eq!(to_rc_percent(1e12).0, 100);
    assert_eq!(to_rc_percent(-1e12).0, -100);
    let (val, flags) = to_rc_percent(f64::NAN);
    assert_eq!(val, 0);
    assert!(flags.non_finite);
    assert!(to_rc_percent(f64::NEG_INFINITY).1.non_finite);
}

#[test]
fn rc_from_tilt_by_hand() {
    let cfg = TelloRcConfig::default();
    // 5° pitch → 50 %, −3° roll → −30 %, 0.25 m/s up → 25 %, 0.5 rad/s yaw = 28.65 °/s → 28.65 % → 29.
    let out = cfg.from_tilt(&Tilt::new(5f64.to_radians(), (-3f64).to_radians()), 0.25, 0.5);
    assert_eq!(
        (out.command.roll, out.command.pitch, out.command.throttle, out.command.yaw),
        (-30, 50, 25, 29)
    );
    assert_eq!(out.command.to_sdk(), "rc -30 50 25 29");
    assert!(!out.flags.saturated && !out.flags.non_finite);
    // 10° = full scale; 20° is clamped.
    let out = cfg.from_tilt(&Tilt::new(20f64.to_radians(), 10f64.to_radians()), 0.0, 0.0);
    assert_eq!((out.command.pitch, out.command.roll), (100, 100));
    assert!(out.flags.saturated);
    // NaN throttle: that channel 0, flagged, the others intact.
    let out = cfg.from_tilt(&Tilt::new(5f64.to_radians(), 0.0), f64::NAN, 0.0);
    assert_eq!((out.command.pitch, out.command.throttle), (50, 0));
    assert!(out.flags.non_finite);
    // A zero full scale (config error) cannot produce a command.
    let bad = TelloRcConfig { vertical_speed_full_scale_m_s: 0.0, ..cfg };
    let out = bad.from_tilt(&Tilt::default(), 0.3, 0.0);
    assert_eq!(out.command.throttle, 0);
    assert!(out.flags.non_finite);
}

#[test]
fn reference_rc_by_hand() {
    let cfg = TelloRcConfig::default();
    let gains = ConsensusGains::default();
    let deg10 = 180.0 / PI * 10.0; // 572.9577951
    // U = (0.4, 0.2), ṽ = 0, v̇_ref,y = 0:
    // ux = (1/9.81)(−0.291312)·572.958 = −17.0142 → pitch −17;
    // uy = (1/9.81)(−0.145656)·572.958 = −8.5071 → roll = −uy = 8.5071 → 9.
    let out = reference_rc(&cfg, &gains, &v(0.4, 0.2), &Vector2::zeros(), 0.0, 0.3);
    assert_close(-0.291_312 / 9.81 * deg10, -17.014_218, 1e-5);
    assert_eq!(
        (out.command.roll, out.command.pitch, out.command.throttle, out.command.yaw),
        (9, -17, 30, 0)
    );
    // With v̇_ref,y(k = 375, T_s = 0.035) = +0.2255909577:
    // uy = (−0.145656 + 0.225591)/9.81·572.958 = 4.6686 → roll = −4.67 → −5.
    let ff = ReferenceVelocity::default().rate(375, 0.035).unwrap().y;
    let out = reference_rc(&cfg, &gains, &v(0.4, 0.2), &Vector2::zeros(), ff, 0.0);
    assert_eq!((out.command.roll, out.command.pitch), (-5, -17));
    // Huge consensus error → ±100, flagged.
    let out = reference_rc(&cfg, &gains, &v(1e6, -1e6), &Vector2::zeros(), 0.0, 0.0);
    assert_eq!((out.command.roll, out.command.pitch), (-100, -100));
    assert!(out.flags.saturated);
    // NaN in → 0 and flagged, never NaN out.
    let out = reference_rc(&cfg, &gains, &v(f64::NAN, 0.0), &Vector2::zeros(), 0.0, 0.0);
    assert_eq!(out.command.pitch, 0);
    assert!(out.flags.non_finite);
}

// ---------------------------------------------------------------- altitude loop

fn pid(kp: f64, ki: f64, kd: f64, limit: f64, ilimit: f64, tau: f64) -> AltitudePid {
    AltitudePid::new(AltitudePidConfig {
        target_m: 0.7,
        kp,
        ki,
        kd,
        output_limit_m_s: limit,
        integral_limit_m_s: ilimit,
        derivative_filter_tau_s: tau,
    })
    .unwrap()
}

#[test]
fn altitude_default_target_and_pi_by_hand() {
    assert_eq!(AltitudePidConfig::default().target_m, 0.7);
    let mut c = AltitudePid::new(AltitudePidConfig::default()).unwrap();
    // At the target from rest: nothing to do.
    let out = c.update(0.7, 0.1);
    assert_eq!(out.vertical_speed_m_s, 0.0);
    assert_eq!(out.status, AltitudeStatus::Ok);
    // kp = 1, ki = 0.2, kd = 0 here. 0.2 m low, dt 0.1: P = 0.2, ∫ = 0.02 → I = 0.004; out 0.204.
    let mut c = pid(1.0, 0.2, 0.0, 0.5, 0.3, 0.0);
    assert_close(c.update(0.5, 0.1).vertical_speed_m_s, 0.204, 1e-12);
    // Next step, dt 0.3 (variable): ∫ = 0.02 + 0.06 = 0.08 → I = 0.016; out 0.216.
    assert_close(c.update(0.5, 0.3).vertical_speed_m_s, 0.216, 1e-12);
}

#[test]
fn altitude_derivative_is_on_measurement() {
    // kd only, no filter: heights 0.5 → 0.55 in 0.1 s: −dh/dt = −0.5 → out −0.5·1 = −0.5.
    let mut c = pid(0.0, 0.0, 1.0, 2.0, 0.0, 0.0);
    assert_eq!(c.update(0.5, 0.1).vertical_speed_m_s, 0.0, "first sample: no derivative");
    assert_close(c.update(0.55, 0.1).vertical_speed_m_s, -0.5, 1e-9);
    // A target step does not kick the derivative: same height, new target → 0.
    c.set_target(2.0).unwrap();
    assert_close(c.update(0.55, 0.1).vertical_speed_m_s, 0.0, 1e-12);
    assert!(c.set_target(f64::NAN).is_err());
    // With τ = 0.1 and dt = 0.1 the filter takes half a step: −0.25.
    let mut f = pid(0.0, 0.0, 1.0, 2.0, 0.0, 0.1);
    f.update(0.5, 0.1);
    assert_close(f.update(0.55, 0.1).vertical_speed_m_s, -0.25, 1e-9);
}

#[test]
fn altitude_anti_windup() {
    // kp = ki = 1, limit 0.5, generous integral bound. 0.7 m below target: P = 0.7 saturates, so the
    // integral must not grow (conditional integration).
    let mut c = pid(1.0, 1.0, 0.0, 0.5, 10.0, 0.0);
    for _ in 0..100 {
        let out = c.update(0.0, 0.1);
        assert_eq!(out.vertical_speed_m_s, 0.5);
        assert_eq!(out.status, AltitudeStatus::Saturated);
    }
    assert_eq!(c.integral_term(), 0.0);
    // Overshoot to 0.8 m: error −0.1 → P = −0.1, I = −0.01 → −0.11 at once. A wound-up integral
    // (100·0.07 = 7 m/s) would have kept it at +0.5.
    assert_close(c.update(0.8, 0.1).vertical_speed_m_s, -0.11, 1e-12);

    // Hard bound: small kp never saturates, the integral stops at ki·∫ = 0.3.
    let mut c = pid(0.1, 1.0, 0.0, 0.5, 0.3, 0.0);
    for _ in 0..200 {
        c.update(0.0, 0.1);
    }
    assert_close(c.integral_term(), 0.3, 1e-12);
    assert_close(c.update(0.0, 0.1).vertical_speed_m_s, 0.07 + 0.3, 1e-12);
}

#[test]
fn altitude_bad_inputs() {
    let mut c = pid(1.0, 0.2, 0.5, 0.5, 0.3, 0.0);
    let mut twin = c.clone();
    c.update(0.5, 0.1);
    twin.update(0.5, 0.1);
    // NaN height: 0 out, state untouched.
    let out = c.update(f64::NAN, 0.1);
    assert_eq!((out.vertical_speed_m_s, out.status), (0.0, AltitudeStatus::InvalidMeasurement));
    assert_eq!(c.update(f64::INFINITY, 0.1).status, AltitudeStatus::InvalidMeasurement);
    // dt ≤ 0 or NaN: P + stored I (0.2 + 0.2·0.02 = 0.204), no state change.
    for dt in [0.0, -0.1, f64::NAN, f64::INFINITY] {
        let out = c.update(0.5, dt);
        assert_eq!(out.status, AltitudeStatus::InvalidDt);
        assert_close(out.vertical_speed_m_s, 0.204, 1e-12);
    }
    // The next good sample gives exactly what the untouched twin gives.
    assert_eq!(c.update(0.52, 0.1), twin.update(0.52, 0.1));
    // Huge finite height: finite output.
    assert!(c.update(1e308, 0.1).vertical_speed_m_s.is_finite());
    // Invalid configs.
    let base = AltitudePidConfig::default();
    assert!(AltitudePid::new(AltitudePidConfig { kp: -1.0, ..base }).is_err());
    assert!(AltitudePid::new(AltitudePidConfig { output_limit_m_s: 0.0, ..base }).is_err());
    assert!(AltitudePid::new(AltitudePidConfig { target_m: f64::NAN, ..base }).is_err());
    // Reset clears the integral.
    c.reset();
    assert_eq!(c.integral_term(), 0.0);
}

#[test]
fn altitude_closes_the_loop() {
    // A vertical-speed plant ḣ = command, dt 0.05, default gains: from the ground to 0.7 m.
    // Climbs at the 0.5 m/s limit with the integral held (anti-windup), overshoots by about
    // 1.1 cm (PI zero at −ki/kp = −0.1 1/s), and is within 5 mm after 20 s.
    let mut c = AltitudePid::new(AltitudePidConfig::default()).unwrap();
    let (mut h, mut peak) = (0.0f64, 0.0f64);
    for _ in 0..400 {
        let out = c.update(h, 0.05);
        assert!(out.vertical_speed_m_s.abs() <= 0.5);
        h += 0.05 * out.vertical_speed_m_s;
        peak = peak.max(h);
    }
    assert!(peak < 0.72, "overshoot {peak}");
    assert_close(h, 0.7, 5e-3);
}

#[test]
fn reference_velocity_uses_tau() {
    // Guard against a wrong constant (π instead of 2π) in the amplitude.
    assert_close(ReferenceVelocity::default().velocity(0).y, TAU * 0.1, 1e-15);
}
