//! The estimation core against values derived by hand from the paper (Sec. II-C, II-D, IV),
//! plus properties that must hold for any input.

use advswarm_agent::camera::{CameraConfig, PinholeCamera};
use advswarm_agent::estimator::{Estimator, EstimatorConfig, StepError, StepInput};
use advswarm_agent::filter::{
    GaussianState, JointUpdate, JosephSequential, Measurements, SeparateUpdate, UpdateKind, Updater,
};
use advswarm_agent::gating::Association;
use advswarm_agent::localization::{
    BoxLocalizer, BoxObservation, DepthModel, LocalizationConfig, Localizer,
};
use advswarm_agent::observability::ObservabilityQuality;
use nalgebra::{Matrix3, Matrix6, Rotation3, UnitQuaternion, Vector3, Vector6};
use proptest::prelude::*;

const JACKAL: i64 = 81;

fn level_camera() -> PinholeCamera {
    PinholeCamera::new(&CameraConfig { pitch_down_deg: 0.0, ..CameraConfig::default() }).unwrap()
}

/// R_WC of a camera on a body with identity attitude.
fn r_wc(cam: &PinholeCamera) -> Rotation3<f64> {
    cam.r_wc(&UnitQuaternion::identity())
}

/// The box a perfect detector would report for a robot at `p` (robot minus landmark, W):
/// the inverse of eq. unc_localization (landmark in C = −R_CW p, w_I = f_x W / z_C).
fn box_for(
    cam: &PinholeCamera,
    rwc: &Rotation3<f64>,
    p: &Vector3<f64>,
    conf: f64,
) -> BoxObservation {
    let lc = -(rwc.inverse() * p);
    let (u, v) = cam.project(&lc).unwrap();
    let w = cam.fx * 0.47 / lc.z;
    BoxObservation { class: JACKAL, conf, xywh: [u, v, w, w * 0.28 / 0.47] }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol
}

#[test]
fn centred_box_gives_robot_behind_landmark_at_hand_depth() {
    let cam = level_camera();
    let loc = BoxLocalizer::new(cam.clone(), &LocalizationConfig::default()).unwrap();
    let rwc = r_wc(&cam);
    // w_I = f_x · 0.47 / 2 → z_C = 2 m; centre at the principal point → straight ahead (+x in W),
    // so the robot is 2 m behind the landmark: p = (−2, 0, 0). The sign is eq. camera_model_pinhole_2's.
    let b = BoxObservation {
        class: JACKAL,
        conf: 0.85,
        xywh: [cam.cx, cam.cy, cam.fx * 0.47 / 2.0, 50.0],
    };
    let c = loc.localize(0, &b, &rwc).unwrap();
    assert!((c.position - Vector3::new(-2.0, 0.0, 0.0)).norm() < 1e-12, "{:?}", c.position);
    // x̄ = 0.25 → the landmark is 0.5 m to the camera's right (−y in W): robot at +0.5 in y.
    let b =
        BoxObservation { xywh: [cam.cx + 0.25 * cam.fx, cam.cy, cam.fx * 0.47 / 2.0, 50.0], ..b };
    let c = loc.localize(0, &b, &rwc).unwrap();
    assert!((c.position - Vector3::new(-2.0, 0.5, 0.0)).norm() < 1e-12, "{:?}", c.position);
    // R_pos = ((1 − 0.85) · 0.4 + 0.01) I3 = 0.07 I3.
    assert!((loc.r_pos(0.85) - Matrix3::identity() * 0.07).norm() < 1e-15);
}

#[test]
fn reference_camera_pitch_puts_robot_above_landmark() {
    let cam = PinholeCamera::reference();
    let loc = BoxLocalizer::new(cam.clone(), &LocalizationConfig::default()).unwrap();
    let b = BoxObservation {
        class: JACKAL,
        conf: 0.9,
        xywh: [cam.cx, cam.cy, cam.fx * 0.47 / 3.0, 40.0],
    };
    let c = loc.localize(0, &b, &r_wc(&cam)).unwrap();
    // On the optical axis at z_C = 3 m, pitched 11° down: p = −3 (cos 11°, 0, −sin 11°).
    let s = 11f64.to_radians();
    assert!((c.position - Vector3::new(-3.0 * s.cos(), 0.0, 3.0 * s.sin())).norm() < 1e-12);
}

#[test]
fn reference_depth_model_takes_the_smaller_range_and_offdiagonal_r() {
    let cam = level_camera();
    let cfg = LocalizationConfig { model: DepthModel::Reference, ..LocalizationConfig::default() };
    let loc = BoxLocalizer::new(cam.clone(), &cfg).unwrap();
    // Level camera: the W×W×H landmark appears W wide and H high. Width says 2 m, height says 3 m.
    let b = BoxObservation {
        class: JACKAL,
        conf: 0.85,
        xywh: [cam.cx, cam.cy, cam.fx * 0.47 / 2.0, cam.fy * 0.28 / 3.0],
    };
    let c = loc.localize(0, &b, &r_wc(&cam)).unwrap();
    assert!((c.position - Vector3::new(-2.0, 0.0, 0.0)).norm() < 1e-12, "{:?}", c.position);
    // Height says 1.5 m: the minimum wins.
    let b =
        BoxObservation { xywh: [cam.cx, cam.cy, cam.fx * 0.47 / 2.0, cam.fy * 0.28 / 1.5], ..b };
    let c = loc.localize(0, &b, &r_wc(&cam)).unwrap();
    assert!((c.position.x + 1.5).abs() < 1e-12);
    // eye·(1 − 0.85)·0.4 + 0.01 everywhere: diagonal 0.07, off-diagonal 0.01.
    let r = loc.r_pos(0.85);
    assert!(
        close(r[(0, 0)], 0.07, 1e-15)
            && close(r[(0, 1)], 0.01, 1e-15)
            && close(r[(2, 1)], 0.01, 1e-15)
    );
}

/// One prediction (T_s = 0.035) and the paper's separate update from P_0, by hand per axis:
/// prior a = 1 + T_s²·0.05 + 0.05 = 1.05006125, b = T_s·0.05 = 0.00175, d = 0.09;
/// posterior P_pp = a − a²/(a+0.07) − b²/(d+0.078) = 0.0656070100780623,
/// P_pv = b − ab/(a+0.07) − bd/(d+0.078) = −0.00082813098111822, P_vv = d − b²/(a+0.07) − d²/(d+0.078) = 0.04178298006024223.
#[test]
fn separate_update_matches_hand_values() {
    let mut est = Estimator::new(&EstimatorConfig::default()).unwrap();
    let cam = est.localizer().camera().clone();
    let rwc = r_wc(&cam);
    let p_true = Vector3::new(-1.5, 0.2, 0.6);
    let b = box_for(&cam, &rwc, &p_true, 0.85);
    // k = 0: no prediction; gate and update straight from (0, P_0).
    let out0 = est
        .step(&StepInput { t: 0.0, r_wc: rwc, velocity: Some(Vector3::zeros()), boxes: &[b] })
        .unwrap();
    assert_eq!(out0.accepted, Some(0));
    assert_eq!(out0.dt, 0.0);
    // Restart from P_0 to check one full predict+update against the hand values.
    let prior = ConstantVelocityCheck::predict_p0(0.035);
    assert!(close(prior.p[(0, 0)], 1.05006125, 1e-15) && close(prior.p[(0, 3)], 0.00175, 1e-15));
    let m = Measurements {
        position: Some((p_true, Matrix3::identity() * 0.07)),
        velocity: Some((Vector3::zeros(), Matrix3::identity() * 0.078)),
    };
    let post = SeparateUpdate.update(&prior, &m);
    for a in 0..3 {
        assert!(close(post.state.p[(a, a)], 0.0656070100780623, 1e-14));
        assert!(close(post.state.p[(a, a + 3)], -0.0008281309811182201, 1e-15));
        assert!(close(post.state.p[(a + 3, a + 3)], 0.04178298006024223, 1e-14));
    }
    // Mean: x_p = a/(a+r) p (the prior mean is zero and ν_vel = 0).
    assert!(close(post.state.x[0], 1.05006125 / 1.12006125 * -1.5, 1e-12));
}

/// The predictor as the estimator uses it, applied to (0, P_0).
struct ConstantVelocityCheck;
impl ConstantVelocityCheck {
    fn predict_p0(dt: f64) -> GaussianState {
        use advswarm_agent::filter::{ConstantVelocity, Predictor};
        let p0 = advswarm_agent::filter::FilterConfig::default().initial_state();
        ConstantVelocity { q_pos: 0.05, q_vel: 0.04, scale_with_dt: false }.predict(&p0, dt)
    }
}

#[test]
fn prediction_is_f_p_ft_plus_q() {
    let dt = 0.1;
    let mut f = Matrix6::<f64>::identity();
    for a in 0..3 {
        f[(a, a + 3)] = dt;
    }
    let mut s = GaussianState {
        x: Vector6::new(1.0, 2.0, 3.0, 0.1, -0.2, 0.3),
        p: Matrix6::identity() * 0.3,
    };
    s.p[(0, 4)] = 0.05;
    s.p[(4, 0)] = 0.05;
    use advswarm_agent::filter::{ConstantVelocity, Predictor};
    let q = Matrix6::from_diagonal(&Vector6::new(0.05, 0.05, 0.05, 0.04, 0.04, 0.04));
    let out = ConstantVelocity { q_pos: 0.05, q_vel: 0.04, scale_with_dt: false }.predict(&s, dt);
    assert!((out.x - f * s.x).norm() < 1e-15);
    assert!((out.p - (f * s.p * f.transpose() + q)).norm() < 1e-15);
}

#[test]
fn joseph_sequential_equals_joint_update_for_independent_blocks() {
    // With R block-diagonal, updating p then v sequentially is algebraically the joint H = I6 update.
    let mut p = Matrix6::<f64>::identity() * 0.4;
    for a in 0..3 {
        p[(a, a + 3)] = 0.1;
        p[(a + 3, a)] = 0.1;
    }
    p[(0, 1)] = 0.05;
    p[(1, 0)] = 0.05;
    let prior = GaussianState { x: Vector6::new(0.1, 0.2, -0.3, 0.0, 0.5, 0.1), p };
    let m = Measurements {
        position: Some((Vector3::new(0.4, 0.0, -0.2), Matrix3::identity() * 0.07)),
        velocity: Some((Vector3::new(0.1, 0.3, 0.0), Matrix3::identity() * 0.078)),
    };
    let joint = JointUpdate.update(&prior, &m);
    let joseph = JosephSequential.update(&prior, &m);
    assert!((joint.state.x - joseph.state.x).norm() < 1e-12);
    assert!((joint.state.p - joseph.state.p).norm() < 1e-12);
    assert!(close(joint.nis.unwrap(), joseph.nis.unwrap(), 1e-12));
    // The paper's separate update is a different filter: it ignores the p–v correlation between the blocks.
    let separate = SeparateUpdate.update(&prior, &m);
    assert!((separate.state.p - joint.state.p).norm() > 1e-4);
}

/// The paper's Exp. 1 steady state: no attack, T_s = 0.035 s, pr = 0.85, 1000 steps after k = 0.
/// By hand (per-axis recursion of the separate update, see the comment of
/// separate_update_matches_hand_values): Σ_{k=1}^{1000} ‖P_k‖₂ = 39.37; the paper reports 41.46.
#[test]
fn steady_state_covariance_sum_is_in_the_papers_range() {
    for update in [UpdateKind::Separate, UpdateKind::Joint, UpdateKind::JosephSequential] {
        let mut cfg = EstimatorConfig::default();
        cfg.filter.update = update;
        let mut est = Estimator::new(&cfg).unwrap();
        let cam = est.localizer().camera().clone();
        let rwc = r_wc(&cam);
        let p_true = Vector3::new(-1.8, 0.3, 0.7);
        let b = box_for(&cam, &rwc, &p_true, 0.85);
        let (mut sum, mut sup) = (0.0, 0.0f64);
        for k in 0..=1000u32 {
            let out = est
                .step(&StepInput {
                    t: f64::from(k) * 0.035,
                    r_wc: rwc,
                    velocity: Some(Vector3::zeros()),
                    boxes: &[b],
                })
                .unwrap();
            assert_eq!(out.accepted, Some(0), "k = {k}, {update:?}");
            if k >= 1 {
                sum += out.p_norm2;
                sup = sup.max(out.p_norm2);
            }
        }
        assert!((35.0..=50.0).contains(&sum), "{update:?}: Σ‖P_k‖₂ = {sum}");
        if update == UpdateKind::Separate {
            assert!(close(sum, 39.36985364105656, 1e-6), "{sum}");
            assert!(close(sup, 0.04357288573694842, 1e-9), "{sup}");
        }
        assert!((est.state().x.fixed_rows::<3>(0) - p_true).norm() < 1e-6);
        assert!(close(est.steps() as f64, 1001.0, 0.0));
    }
}

#[test]
fn missed_measurements_grow_p_and_lower_observability() {
    let mut est = Estimator::new(&EstimatorConfig::default()).unwrap();
    let cam = est.localizer().camera().clone();
    let rwc = r_wc(&cam);
    let b = box_for(&cam, &rwc, &Vector3::new(-1.5, 0.0, 0.5), 0.85);
    let mut last = 0.0;
    for k in 0..20u32 {
        let boxes: &[BoxObservation] = if k < 10 { &[b] } else { &[] };
        let out = est
            .step(&StepInput {
                t: f64::from(k) * 0.035,
                r_wc: rwc,
                velocity: Some(Vector3::zeros()),
                boxes,
            })
            .unwrap();
        if k >= 11 {
            assert!(out.p_norm2 > last, "P must grow while positions are missed");
            assert_eq!(out.accepted, None);
            assert!(out.obs_ratio < 1.0);
        }
        last = out.p_norm2;
    }
    assert_eq!(est.missed_measurements(), 10);
}

#[test]
fn observability_ratio_by_hand() {
    // T_s = 0.5, β̄ = (1, 0): τ = (0, 0.5). Tr W_AD = (1·(1+0)+1) + (0+1) = 3, Tr W_SD = 2 + 2.25 = 4.25.
    let mut q = ObservabilityQuality::new();
    assert_eq!(q.step(0.0, true), 1.0);
    assert!(close(q.step(0.5, false), 3.0 / 4.25, 1e-15));
    // A third measured step at τ = 1: AD = 3 + 3 = 6, SD = 4.25 + 3 = 7.25.
    assert!(close(q.step(0.5, true), 6.0 / 7.25, 1e-15));
}

#[test]
fn bad_boxes_are_counted_never_fatal() {
    let mut est = Estimator::new(&EstimatorConfig::default()).unwrap();
    let cam = est.localizer().camera().clone();
    let rwc = r_wc(&cam);
    let good = box_for(&cam, &rwc, &Vector3::new(-1.5, 0.0, 0.3), 0.85);
    let with = |f: fn(&mut BoxObservation)| {
        let mut b = good;
        f(&mut b);
        b
    };
    let boxes = vec![
        with(|b| b.xywh[2] = 0.0),        // zero width
        with(|b| b.xywh[3] = -4.0),       // negative height (x2 < x1 after an attack)
        with(|b| b.xywh[0] = f64::NAN),   // NaN centre
        with(|b| b.conf = f64::INFINITY), // infinite confidence
        with(|b| b.conf = 1.5),           // confidence out of range
        with(|b| b.xywh[0] = 5000.0),     // centre outside the image
        with(|b| b.class = 999),          // unknown class
        with(|b| b.class = -1),           // corrupt class id
        with(|b| b.class = 4),            // airplane: misclassified landmark
        with(|b| b.xywh[2] = 1e-310),     // absurd depth → infinite position
        with(|b| b.xywh[2] = 2.0),        // finite but far: gated out
        good,
    ];
    let out = est
        .step(&StepInput { t: 0.0, r_wc: rwc, velocity: Some(Vector3::zeros()), boxes: &boxes })
        .unwrap();
    let r = out.rejections;
    assert_eq!(out.accepted, Some(11));
    assert_eq!((r.non_positive_size, r.non_finite, r.confidence_out_of_range), (2, 3, 1));
    assert_eq!((r.centre_outside_image, r.unknown_class, r.other_class, r.gated_out), (1, 2, 1, 1));
    assert_eq!(r.total(), 11);
    assert!(est.state().is_finite());
    // Non-finite velocity is skipped, not applied.
    let out = est
        .step(&StepInput {
            t: 0.035,
            r_wc: rwc,
            velocity: Some(Vector3::new(f64::NAN, 0.0, 0.0)),
            boxes: &[good],
        })
        .unwrap();
    assert!(!out.velocity_applied && est.state().is_finite());
    // Time going backwards or NaN is refused and leaves the estimator unchanged.
    let before = *est.state();
    let err =
        est.step(&StepInput { t: 0.01, r_wc: rwc, velocity: None, boxes: &[good] }).unwrap_err();
    assert!(matches!(err, StepError::TimeWentBackwards { .. }));
    assert!(matches!(
        est.step(&StepInput { t: f64::NAN, r_wc: rwc, velocity: None, boxes: &[] }),
        Err(StepError::NonFiniteTime)
    ));
    assert_eq!(*est.state(), before);
}

#[test]
fn thousands_of_spurious_candidates_and_over_capacity() {
    let mut cfg = EstimatorConfig::default();
    cfg.gate.max_candidates = 5_000;
    let mut est = Estimator::new(&cfg).unwrap();
    let cam = est.localizer().camera().clone();
    let rwc = r_wc(&cam);
    let p_true = Vector3::new(-1.5, 0.0, 0.3);
    let good = box_for(&cam, &rwc, &p_true, 0.85);
    // 8 000 spurious boxes far from the truth (a tenth of the true width: 10× the depth), the true box last.
    let mut boxes = vec![
        BoxObservation {
            xywh: [good.xywh[0], good.xywh[1], good.xywh[2] / 10.0, good.xywh[3]],
            ..good
        };
        8_000
    ];
    boxes.insert(100, good);
    let out = est.step(&StepInput { t: 0.0, r_wc: rwc, velocity: None, boxes: &boxes }).unwrap();
    assert_eq!(out.accepted, Some(100));
    assert_eq!(out.rejections.gated_out, 4_999);
    assert_eq!(out.rejections.over_capacity, 3_001);
}

#[test]
fn the_association_rule_picks_nearest_or_most_confident_inside_the_gate() {
    // From x̂ = 0 with P_0 = I, two boxes inside the gate: one at 0.3 m with pr = 0.7, one at
    // 0.9 m with pr = 0.9 (d² = 0.09/1.13 and 0.81/1.05, both under τ² = 5.99), and a third,
    // the most confident of all, at 5 m: outside (d² ≈ 25), so no rule may take it.
    let associate = |association| {
        let mut cfg = EstimatorConfig::default();
        cfg.gate.association = association;
        let mut est = Estimator::new(&cfg).unwrap();
        let cam = est.localizer().camera().clone();
        let rwc = r_wc(&cam);
        let boxes = [
            box_for(&cam, &rwc, &Vector3::new(-5.0, 0.0, 0.0), 0.99),
            box_for(&cam, &rwc, &Vector3::new(-0.3, 0.0, 0.0), 0.7),
            box_for(&cam, &rwc, &Vector3::new(-0.9, 0.0, 0.0), 0.9),
        ];
        est.step(&StepInput { t: 0.0, r_wc: rwc, velocity: None, boxes: &boxes }).unwrap()
    };
    let nearest = associate(Association::Nearest);
    let confident = associate(Association::MostConfident);
    assert_eq!(nearest.accepted, Some(1));
    assert_eq!(confident.accepted, Some(2));
    assert_eq!((nearest.rejections.gated_out, confident.rejections.gated_out), (1, 1));
    // The paper's rule is the default, and the chosen box is the one the update used.
    assert_eq!(Association::default(), Association::Nearest);
    assert!(confident.state.x[0] < nearest.state.x[0] - 0.2, "{confident:?} {nearest:?}");
}

fn arb_box() -> impl Strategy<Value = BoxObservation> {
    let num = prop_oneof![
        8 => -100.0f64..800.0,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(0.0),
        1 => Just(1e-300),
        1 => Just(-1e300),
    ];
    (
        prop_oneof![4 => Just(JACKAL), 1 => -3i64..100],
        num.clone(),
        num.clone(),
        num.clone(),
        num.clone(),
        num,
    )
        .prop_map(|(class, conf, x, y, w, h)| BoxObservation {
            class,
            conf: conf / 800.0,
            xywh: [x, y, w, h],
        })
}

fn arb_rotation() -> impl Strategy<Value = Rotation3<f64>> {
    (-3.2f64..3.2, -1.0f64..1.0, -1.0f64..1.0)
        .prop_map(|(yaw, pitch, roll)| Rotation3::from_euler_angles(roll, pitch, yaw))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// P stays symmetric and finite, and x finite, for any sequence of inputs.
    #[test]
    fn p_symmetric_and_finite_for_any_input(
        steps in prop::collection::vec((0.0f64..0.5, prop::collection::vec(arb_box(), 0..12), arb_rotation(),
            prop::option::of((-50.0f64..50.0, -50.0f64..50.0, -50.0f64..50.0))), 1..40),
        update in prop_oneof![Just(UpdateKind::Separate), Just(UpdateKind::Joint), Just(UpdateKind::JosephSequential)],
    ) {
        let mut cfg = EstimatorConfig::default();
        cfg.filter.update = update;
        let mut est = Estimator::new(&cfg).unwrap();
        let mut t = 0.0;
        for (dt, boxes, rwc, vel) in steps {
            t += dt;
            let velocity = vel.map(|(a, b, c)| Vector3::new(a, b, c));
            let out = est.step(&StepInput { t, r_wc: rwc, velocity, boxes: &boxes }).unwrap();
            prop_assert!(out.state.is_finite());
            prop_assert!(out.p_norm2.is_finite());
            prop_assert!((out.state.p - out.state.p.transpose()).norm() == 0.0);
            prop_assert!((0.0..=1.0).contains(&out.obs_ratio));
            prop_assert_eq!(out.rejections.total() + u64::from(out.accepted.is_some()) <= boxes.len() as u64, true);
        }
    }

    /// The gate never admits a candidate beyond τ_p, and always admits the best one within it
    /// (checked against S_o⁻¹ formed explicitly for each candidate).
    #[test]
    fn gate_never_accepts_beyond_tau(
        offsets in prop::collection::vec((-3.0f64..3.0, -3.0f64..3.0, -3.0f64..3.0, 0.0f64..1.0), 1..20),
        p_diag in (0.01f64..2.0, 0.01f64..2.0, 0.01f64..2.0),
        reference in any::<bool>(),
    ) {
        let cam = level_camera();
        let model = if reference { DepthModel::Reference } else { DepthModel::Paper };
        let loc_cfg = LocalizationConfig { model, ..LocalizationConfig::default() };
        let loc = BoxLocalizer::new(cam.clone(), &loc_cfg).unwrap();
        let mut cfg = EstimatorConfig { camera: CameraConfig { pitch_down_deg: 0.0, ..CameraConfig::default() }, localization: loc_cfg, ..Default::default() };
        cfg.filter.p0_diag = [p_diag.0, p_diag.1, p_diag.2, 0.05, 0.05, 0.05];
        cfg.filter.x0 = [-2.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut est = Estimator::new(&cfg).unwrap();
        let rwc = r_wc(&cam);
        let centre = Vector3::new(-2.0, 0.0, 0.0);
        let boxes: Vec<_> = offsets.iter().map(|(dx, dy, dz, conf)| box_for(&cam, &rwc, &(centre + Vector3::new(*dx * 0.3, *dy, *dz)), *conf)).collect();
        let prior_p = *est.state();
        let out = est.step(&StepInput { t: 0.0, r_wc: rwc, velocity: None, boxes: &boxes }).unwrap();
        let tau2 = 2.4476f64 * 2.4476;
        let d2: Vec<f64> = boxes.iter().map(|b| {
            // A box whose centre falls outside the image is screened out before the gate.
            if loc.screen(b).is_err() { return f64::INFINITY; }
            let c = loc.localize(0, b, &rwc).unwrap();
            let s = prior_p.p.fixed_view::<3, 3>(0, 0) + loc.r_pos(b.conf);
            let e = c.position - centre;
            (e.transpose() * s.try_inverse().unwrap() * e)[0]
        }).collect();
        let best = d2.iter().cloned().enumerate().filter(|(_, d)| *d <= tau2 - 1e-9).min_by(|a, b| a.1.total_cmp(&b.1));
        match out.accepted {
            Some(i) => {
                prop_assert!(d2[i] <= tau2 + 1e-9, "accepted d² = {} > τ²", d2[i]);
                if let Some((_, bd)) = best { prop_assert!(d2[i] <= bd + 1e-9); }
            }
            None => prop_assert!(best.is_none(), "a candidate within the gate was missed: {:?}", best),
        }
    }

    /// eq. obs_quality stays within [1/(2 + T_s² n(2n+1)/6), 1] for any miss pattern at constant T_s.
    #[test]
    fn observability_ratio_within_paper_bounds(pattern in prop::collection::vec(any::<bool>(), 1..400), ts in 0.005f64..0.2) {
        let mut q = ObservabilityQuality::new();
        for (i, measured) in pattern.iter().enumerate() {
            let r = q.step(if i == 0 { 0.0 } else { ts }, *measured);
            let n = (i + 1) as u64;
            prop_assert!(r <= 1.0 && r >= ObservabilityQuality::lower_bound(n, ts), "n = {n}: {r}");
        }
    }
}
