//! The shipped model (models/landmark-detector.onnx) on frames the renderer makes: views and
//! looks it was not trained on (another seed than the training and held-out sets), and the
//! Exp. 1 view in the configured lab look. Needs ONNX Runtime (scripts/python-env puts it in
//! .venv; scripts/test runs that first).

use advswarm_agent::camera::PinholeCamera;
use advswarm_agent::perception::Detector;
use advswarm_agent::perception::classes::JACKAL_UGV;
use advswarm_experiment::perception::PerceptionSection;
use advswarm_sim::render::{DronePose, LANDMARK_CLASS, Label, Renderer, View, dataset};
use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
fn shipped() -> (Detector, Renderer) {
    let section = PerceptionSection::default();
    let mut cfg = section.detector.clone();
    cfg.model = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join(&cfg.model);
    let detector = Detector::load(&cfg).unwrap_or_else(|e| panic!("{e}"));
    let renderer =
        Renderer::new(PinholeCamera::reference(), section.render, [0.47, 0.28], [0.175, 0.041])
            .expect("renderer");
    (detector, renderer)
}

fn iou(a: [f64; 4], b: [f64; 4]) -> f64 {
    super::evaluate::iou(&super::evaluate::xyxy(&a), &super::evaluate::xyxy(&b))
}

/// The best landmark detection's IoU with the label and its relative width error.
fn matched(det: &mut Detector, rgb: &[u8], label: &Label) -> Option<(f64, f64)> {
    let out = det.detect(rgb, 640, 480).unwrap_or_else(|e| panic!("{e}"));
    out.detections
        .iter()
        .filter(|d| u32::from(d.class) == JACKAL_UGV)
        .map(|d| (iou(d.xywh, label.xywh), (d.xywh[2] - label.xywh[2]).abs() / label.xywh[2]))
        .max_by(|a, b| a.0.total_cmp(&b.0))
}

#[test]
fn the_shipped_model_finds_the_landmark_on_new_rendered_frames() {
    let (mut det, renderer) = shipped();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20_261_218);
    let (mut seen, mut found, mut width_err) = (0, 0, Vec::new());
    let mut rgb = Vec::new();
    let mut tries = 0;
    while seen < 12 && tries < 200 {
        tries += 1;
        let s = dataset::sample(&renderer, &mut rng);
        let labels = renderer.render(&s.view, &s.drones, Some(&s.style), tries, &mut rgb);
        // A landmark fully in the frame, mostly unoccluded, and not tiny.
        let Some(l) = labels.iter().find(|l| {
            l.class == LANDMARK_CLASS
                && l.visible_fraction > 0.6
                && l.xywh[2] > 24.0
                && l.xywh[0] - l.xywh[2] / 2.0 > 0.0
                && l.xywh[0] + l.xywh[2] / 2.0 < 640.0
        }) else {
            continue;
        };
        seen += 1;
        if let Some((i, e)) = matched(&mut det, &rgb, l)
            && i >= 0.5
        {
            found += 1;
            width_err.push(e);
        }
    }
    assert_eq!(seen, 12, "the sampler should give 12 clear views in {tries} tries");
    assert!(found >= 11, "the landmark found in {found} of {seen} frames");
    width_err.sort_by(f64::total_cmp);
    let median = width_err[width_err.len() / 2];
    eprintln!("found in {found} of {seen} frames, median relative width error {median:.4}");
    assert!(median <= 0.05, "median relative width error {median:.3} (errors {width_err:?})");
}

#[test]
fn the_shipped_model_sees_exp1_from_near_and_far_and_nothing_when_looking_away() {
    let (mut det, renderer) = shipped();
    let facing = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    let mut rgb = Vec::new();
    // Robot 2 along Exp. 1's sweep (y from -4.75 to -1.25 m), robot 1 beside it.
    for y in [-4.75, -3.3, -2.0, -1.25] {
        let view =
            View { position: Vector3::new(-0.45, y, 0.7), r_wc: renderer.camera().r_wc(&facing) };
        let other = [DronePose { position: Vector3::new(0.45, y, 0.7), attitude: facing }];
        let labels = renderer.render(&view, &other, None, 1, &mut rgb);
        let l = labels.iter().find(|l| l.class == LANDMARK_CLASS).expect("the landmark is in view");
        let (i, e) =
            matched(&mut det, &rgb, l).unwrap_or_else(|| panic!("no landmark box at y = {y}"));
        eprintln!("y = {y}: IoU {i:.3}, width error {e:.4}");
        assert!(i >= 0.5 && e <= 0.1, "y = {y}: IoU {i:.2}, width error {e:.3}");
    }
    let away = UnitQuaternion::from_euler_angles(0.0, 0.0, -std::f64::consts::FRAC_PI_2);
    let view =
        View { position: Vector3::new(-0.45, -3.0, 0.7), r_wc: renderer.camera().r_wc(&away) };
    assert!(renderer.render(&view, &[], None, 1, &mut rgb).is_empty());
    let out = det.detect(&rgb, 640, 480).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        out.detections.iter().all(|d| u32::from(d.class) != JACKAL_UGV),
        "a landmark box on a frame without it: {:?}",
        out.detections
    );
}
