//! Track initiation (`[estimator] init`): under `first_detection` the filter waits for
//! the first valid landmark box and starts from it; under `prior` (the paper's text and the
//! reference code) it runs from x̂₀, P₀ at k = 0. A hand-made trace: a robot 3 m from the
//! landmark, first blind, then seeing it.

use advswarm_agent::camera::{CameraConfig, PinholeCamera};
use advswarm_agent::estimator::{Estimator, EstimatorConfig, StepInput, StepOutput};
use advswarm_agent::initiation::TrackInit;
use advswarm_agent::localization::{BoxLocalizer, BoxObservation, LocalizationConfig, Localizer};
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

const JACKAL: i64 = 81;
/// The paper's T_s, s.
const TS: f64 = 0.035;

fn camera_config() -> CameraConfig {
    CameraConfig { pitch_down_deg: 0.0, ..CameraConfig::default() }
}

fn estimator(init: TrackInit) -> Estimator {
    let cfg = EstimatorConfig { camera: camera_config(), init, ..EstimatorConfig::default() };
    Estimator::new(&cfg).expect("valid")
}

fn r_wc() -> Rotation3<f64> {
    PinholeCamera::new(&camera_config()).expect("valid").r_wc(&UnitQuaternion::identity())
}

/// The box a perfect detector reports for a robot at `p` (robot minus landmark, W): the inverse
/// of eq. unc_localization.
fn box_for(p: &Vector3<f64>, conf: f64) -> BoxObservation {
    let cam = PinholeCamera::new(&camera_config()).expect("valid");
    let lc = -(r_wc().inverse() * p);
    let (u, v) = cam.project(&lc).expect("in front");
    let w = cam.fx * 0.47 / lc.z;
    BoxObservation { class: JACKAL, conf, xywh: [u, v, w, w * 0.28 / 0.47] }
}

fn step(e: &mut Estimator, k: u64, boxes: &[BoxObservation]) -> StepOutput {
    let input = StepInput { t: k as f64 * TS, r_wc: r_wc(), velocity: None, boxes };
    e.step(&input).expect("a valid step")
}

/// 3 m behind the landmark and 0.5 m to its side: outside the gate of P₀ = I (d² = 9.25 /
/// 1.09 = 8.5 > τ² = 6.0 for pr = 0.8, R_pos = ((1 − 0.8) 0.4 + 0.01) I = 0.09 I).
fn start() -> Vector3<f64> {
    Vector3::new(-3.0, 0.5, 0.0)
}

#[test]
fn the_first_valid_box_starts_the_filter_with_its_own_covariance() {
    let mut e = estimator(TrackInit::FirstDetection);
    let prior = *e.state();
    // Blind, then a box of another class: the filter does not run, the belief stays the prior.
    let wrong_class = BoxObservation { class: 80, ..box_for(&start(), 0.9) };
    for (k, boxes) in [(0, vec![]), (1, vec![wrong_class])] {
        let out = step(&mut e, k, &boxes);
        assert!(!e.running());
        assert_eq!(out.state, prior, "step {k}: no prediction before the track starts");
        assert_eq!((out.accepted, out.dt, out.nis), (None, 0.0, None));
    }
    assert_eq!(e.missed_measurements(), 2);
    assert_eq!(e.total_rejections().total(), 1, "the wrong class is a counted rejection");

    let seen = box_for(&start(), 0.8);
    let out = step(&mut e, 2, &[seen]);
    assert!(e.running());
    assert_eq!(out.accepted, Some(0));
    assert_eq!(out.dt, 0.0, "the starting frame is the filter's k = 0: nothing predicted");
    let loc = BoxLocalizer::new(
        PinholeCamera::new(&camera_config()).expect("valid"),
        &LocalizationConfig::default(),
    )
    .expect("valid");
    let fix = loc.localize(0, &seen, &r_wc()).expect("a position");
    assert!((fix.position - start()).norm() < 1e-9, "{:?}", fix.position);
    assert_eq!(out.state.x.fixed_rows::<3>(0).into_owned(), fix.position);
    assert_eq!(
        out.state.x.fixed_rows::<3>(3).into_owned(),
        prior.x.fixed_rows::<3>(3).into_owned()
    );
    let r = (1.0 - 0.8) * 0.4 + 0.01;
    assert!((out.state.p.fixed_view::<3, 3>(0, 0) - Matrix3::identity() * r).norm() < 1e-15);
    assert_eq!(
        out.state.p.fixed_view::<3, 3>(3, 3).into_owned(),
        prior.p.fixed_view::<3, 3>(3, 3).into_owned()
    );
    assert_eq!(out.state.p.fixed_view::<3, 3>(0, 3).into_owned(), Matrix3::zeros());
    assert!((out.p_norm2 - r.max(0.05)).abs() < 1e-12, "‖P‖₂ = max(R, P₀,vv)");

    // From there the filter runs: predicted over T_s, gated, updated.
    let out = step(&mut e, 3, &[box_for(&start(), 0.8)]);
    assert!((out.dt - TS).abs() < 1e-12);
    assert_eq!(out.accepted, Some(0));
    assert!(out.nis.is_some());
}

#[test]
fn under_the_prior_the_same_first_boxes_fall_outside_the_gate() {
    let mut e = estimator(TrackInit::Prior);
    assert!(e.running());
    let out = step(&mut e, 0, &[box_for(&start(), 0.8)]);
    assert_eq!(out.accepted, None, "d² = 8.5 > τ² = 6.0 for P₀ = I");
    assert!(out.p_norm2 >= 1.0);
}

#[test]
fn the_most_confident_valid_box_wins_and_the_earliest_on_a_tie() {
    let near = Vector3::new(-2.0, 0.0, 0.0);
    let far = Vector3::new(-4.0, 1.0, 0.0);
    let nan = BoxObservation { xywh: [f64::NAN, 1.0, 2.0, 3.0], ..box_for(&near, 0.99) };
    let mut e = estimator(TrackInit::FirstDetection);
    let out = step(&mut e, 0, &[nan, box_for(&far, 0.6), box_for(&near, 0.9)]);
    assert_eq!(out.accepted, Some(2), "an invalid box never starts a track");
    assert!((out.state.x.fixed_rows::<3>(0) - near).norm() < 1e-9);
    let mut e = estimator(TrackInit::FirstDetection);
    let out = step(&mut e, 0, &[box_for(&far, 0.7), box_for(&near, 0.7)]);
    assert_eq!(out.accepted, Some(0));
}

#[test]
fn the_setting_reads_from_toml_and_a_wrong_one_is_refused() {
    let cfg: EstimatorConfig = toml::from_str("init = \"first_detection\"").expect("parses");
    assert_eq!(cfg.init, TrackInit::FirstDetection);
    assert_eq!(EstimatorConfig::default().init, TrackInit::Prior, "the paper's reading");
    let err = toml::from_str::<EstimatorConfig>("init = \"first_box\"").expect_err("refused");
    assert!(err.to_string().contains("first_detection"), "{err}");
}
