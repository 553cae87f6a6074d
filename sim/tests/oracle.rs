//! The oracle camera against hand-computed projections, and its visibility rules.
//!
//! Camera geometry used below (reference camera, pitched 11° down): for a level drone at yaw 0
//! the optical axis in W is (cos 11°, 0, −sin 11°), image-down is (−sin 11°, 0, −cos 11°) and
//! image-right is (0, −1, 0). With cos 11° = 0.981627183, sin 11° = 0.190808995 and the
//! landmark at d = (2, 0, −h) from a drone at (−2, 0, h):
//! x_C = 0, y_C = −2 sin 11° + h cos 11°, z_C = 2 cos 11° + h sin 11°.

mod common;

use advswarm_agent::camera::PinholeCamera;
use advswarm_agent::localization::{BoxLocalizer, BoxObservation, LocalizationConfig, Localizer};
use advswarm_sim::{World, WorldConfig};
use common::{fly, one, quiet, spec};
use nalgebra::{UnitQuaternion, Vector3};

const FX: f64 = 616.6350942;
const FY: f64 = 616.51675477;
const CX: f64 = 312.89515447;
const CY: f64 = 238.21955117;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() < tol
}

#[test]
fn landmark_on_the_optical_axis_projects_to_the_principal_point() {
    // h = 2 tan 11° = 0.388760618 puts the landmark on the optical axis: y_C = 0,
    // z_C = 2 / cos 11° = 2.037433390 m, so the box is centred at (c_x, c_y) with
    // w = f_x 0.47 / z_C = 142.246856 px and h = f_y 0.28 / z_C = 84.726545 px.
    let h = 2.0 * 11f64.to_radians().tan();
    let mut w = one(&quiet(), [-2.0, 0.0, h], 0.0);
    let s = w.sense(0).unwrap();
    assert_eq!((s.image_width, s.image_height), (640, 480));
    assert_eq!(s.detections.len(), 1);
    let d = s.detections[0];
    assert_eq!((d.class, d.conf), (81, 0.9));
    let [x, y, bw, bh] = d.xywh;
    assert!(close(x, CX, 1e-9) && close(y, CY, 1e-9), "{:?}", d.xywh);
    assert!(close(bw, 142.246856, 1e-6) && close(bh, 84.726545, 1e-6), "{:?}", d.xywh);
}

#[test]
fn landmark_below_the_axis_projects_lower_in_the_image() {
    // h = 1: y_C = −0.381617990 + 0.981627183 = 0.600009193, z_C = 1.963254367 + 0.190808995
    // = 2.154063362; y_I = c_y + f_y y_C / z_C = 238.219551 + 171.729266 = 409.948817,
    // w = 134.545018 px, h = 80.139096 px.
    let mut w = one(&quiet(), [-2.0, 0.0, 1.0], 0.0);
    let s = w.sense(0).unwrap();
    let [x, y, bw, bh] = s.detections[0].xywh;
    assert!(close(x, CX, 1e-9), "{x}");
    assert!(close(y, 409.948817, 1e-6), "{y}");
    assert!(close(bw, 134.545018, 1e-6) && close(bh, 80.139096, 1e-6));
}

#[test]
fn landmark_to_the_right_is_right_in_the_image() {
    // Drone at (−2, 0.5, h): the landmark is to its right (−y), so x_I > c_x.
    let h = 2.0 * 11f64.to_radians().tan();
    let mut w = one(&quiet(), [-2.0, 0.5, h], 0.0);
    let [x, _, _, _] = w.sense(0).unwrap().detections[0].xywh;
    assert!(x > CX + 100.0, "{x}");
}

#[test]
fn landmark_behind_the_camera_gives_no_box() {
    let mut w = one(&quiet(), [2.0, 0.0, 0.4], 0.0);
    assert!(w.sense(0).unwrap().detections.is_empty());
    // Turned around it is seen again.
    let mut w = one(&quiet(), [2.0, 0.0, 0.4], std::f64::consts::PI);
    assert_eq!(w.sense(0).unwrap().detections.len(), 1);
}

#[test]
fn landmark_outside_the_field_of_view_gives_no_box() {
    // 56° off axis, far outside the ±27° horizontal half-angle.
    let mut w = one(&quiet(), [-2.0, 3.0, 0.4], 0.0);
    assert!(w.sense(0).unwrap().detections.is_empty());
    // Far below: a drone at 6 m height 1 m away looks 80° down, beyond the image bottom.
    let mut w = one(&quiet(), [-1.0, 0.0, 6.0], 0.0);
    assert!(w.sense(0).unwrap().detections.is_empty());
}

#[test]
fn depth_limits_are_honoured() {
    let mut cfg = quiet();
    cfg.oracle.max_depth = 5.0;
    let h = 6.0 * 11f64.to_radians().tan();
    let mut w = one(&cfg, [-6.0, 0.0, h], 0.0);
    assert!(w.sense(0).unwrap().detections.is_empty(), "6.1 m is beyond 5 m");
    cfg.oracle.max_depth = 7.0;
    let mut w = one(&cfg, [-6.0, 0.0, h], 0.0);
    assert_eq!(w.sense(0).unwrap().detections.len(), 1);
    // Nearer than min_depth (0.1 m): no box.
    let mut w = one(&quiet(), [-0.05, 0.0, 0.0], 0.0);
    assert!(w.sense(0).unwrap().detections.is_empty());
}

#[test]
fn fov_margin_drops_boxes_near_the_border() {
    let mut cfg = quiet();
    // The centred box has y = c_y = 238.2; a 239 px margin requires y ≥ 239.
    cfg.oracle.fov_margin_px = 239.0;
    let h = 2.0 * 11f64.to_radians().tan();
    let mut w = one(&cfg, [-2.0, 0.0, h], 0.0);
    assert!(w.sense(0).unwrap().detections.is_empty());
    cfg.oracle.fov_margin_px = 230.0;
    let mut w = one(&cfg, [-2.0, 0.0, h], 0.0);
    assert_eq!(w.sense(0).unwrap().detections.len(), 1);
}

/// Drone 0 on the landmark's optical axis at 2 m, drone 1 `ahead` metres along that axis.
fn axis_pair(cfg: &WorldConfig, ahead: f64, lateral: f64) -> World {
    let h = 2.0 * 11f64.to_radians().tan();
    let (s, c) = 11f64.to_radians().sin_cos();
    let p1 = [-2.0 + ahead * c, lateral, h - ahead * s];
    World::new(cfg, &[spec("a", [-2.0, 0.0, h], 0.0), spec("b", p1, 0.0)], 3).unwrap()
}

#[test]
fn other_drones_are_class_80_boxes_after_the_landmark() {
    let mut w = axis_pair(&quiet(), 1.5, 0.0);
    let s = w.sense(0).unwrap();
    assert_eq!(s.detections.iter().map(|d| d.class).collect::<Vec<_>>(), vec![81, 80]);
    // On the axis at z_C = 1.5 m: centred, w = f_x 0.175 / 1.5, h = f_y 0.041 / 1.5.
    let [x, y, bw, bh] = s.detections[1].xywh;
    assert!(close(x, CX, 1e-9) && close(y, CY, 1e-9));
    assert!(close(bw, FX * 0.175 / 1.5, 1e-9) && close(bh, FY * 0.041 / 1.5, 1e-9));
    // Drone b looks away from drone a: it sees only the landmark.
    let s = w.sense(1).unwrap();
    assert_eq!(s.detections.len(), 1);
    assert_eq!(s.detections[0].class, 81);
    // Switched off: landmark only.
    let mut cfg = quiet();
    cfg.oracle.detect_drones = false;
    let mut w = axis_pair(&cfg, 1.5, 0.0);
    assert_eq!(w.sense(0).unwrap().detections.len(), 1);
}

#[test]
fn boxes_come_in_drone_index_order() {
    let h = 2.0 * 11f64.to_radians().tan();
    let drones = [
        spec("far", [-1.0, 0.2, h], 0.0),
        spec("me", [-4.0, 0.0, h], 0.0),
        spec("near", [-2.5, -0.3, h], 0.0),
    ];
    let mut w = World::new(&quiet(), &drones, 1).unwrap();
    let s = w.sense(1).unwrap();
    let widths: Vec<f64> = s.detections.iter().map(|d| d.xywh[2]).collect();
    assert_eq!(s.detections.iter().map(|d| d.class).collect::<Vec<_>>(), vec![81, 80, 80]);
    // Drone 0 ("far", 3 m ahead) before drone 2 ("near", 1.5 m ahead, hence wider).
    assert!(widths[1] < widths[2], "{widths:?}");
}

#[test]
fn a_drone_right_in_front_occludes_the_landmark() {
    // At 0.3 m the drone's box is f_x 0.175/0.3 = 360 px × f_y 0.041/0.3 = 84.3 px: it covers
    // the landmark's 142 × 84.7 px box almost entirely (> 0.5).
    let mut w = axis_pair(&quiet(), 0.3, 0.0);
    let s = w.sense(0).unwrap();
    assert_eq!(s.detections.iter().map(|d| d.class).collect::<Vec<_>>(), vec![80]);
    // Occlusion off: both.
    let mut cfg = quiet();
    cfg.oracle.occlusion = false;
    let mut w = axis_pair(&cfg, 0.3, 0.0);
    assert_eq!(w.sense(0).unwrap().detections.len(), 2);
    // A nearer drone 0.5 m to the side covers nothing of the landmark.
    let mut w = axis_pair(&quiet(), 0.3, 0.5);
    assert_eq!(w.sense(0).unwrap().detections[0].class, 81);
}

#[test]
fn only_nearer_drones_occlude() {
    // All three on the x axis at z = 0, so on one ray from drone "me": the landmark at 2 m
    // (z_C = 2 cos 11°), "behind" at 3 m. Its 36.7 × 8.6 px box lies inside the landmark's
    // 147 × 88 px box; with threshold 0 any overlap by a *nearer* drone would drop the landmark.
    let mut cfg = quiet();
    cfg.oracle.occlusion_threshold = 0.0;
    let drones = [spec("me", [-2.0, 0.0, 0.0], 0.0), spec("behind", [1.0, 0.0, 0.0], 0.0)];
    let mut w = World::new(&cfg, &drones, 1).unwrap();
    let classes: Vec<u16> = w.sense(0).unwrap().detections.iter().map(|d| d.class).collect();
    assert_eq!(classes, vec![81, 80]);
    let drones = [spec("me", [-2.0, 0.0, 0.0], 0.0), spec("front", [-1.0, 0.0, 0.0], 0.0)];
    let mut w = World::new(&cfg, &drones, 1).unwrap();
    let classes: Vec<u16> = w.sense(0).unwrap().detections.iter().map(|d| d.class).collect();
    assert_eq!(classes, vec![80]);
}

#[test]
fn p_detect_zero_gives_no_boxes_at_all() {
    let mut cfg = quiet();
    cfg.oracle.p_detect = 0.0;
    let mut w = axis_pair(&cfg, 1.5, 0.0);
    for _ in 0..50 {
        assert!(w.sense(0).unwrap().detections.is_empty());
    }
}

#[test]
fn p_detect_half_misses_about_half() {
    let mut cfg = quiet();
    cfg.oracle.p_detect = 0.5;
    let mut w = one(&cfg, [-2.0, 0.0, 0.5], 0.0);
    let n = 4000;
    let seen = (0..n).filter(|_| !w.sense(0).unwrap().detections.is_empty()).count();
    let frac = seen as f64 / n as f64;
    // Binomial std √(0.25/4000) = 0.008.
    assert!((frac - 0.5).abs() < 0.03, "{frac}");
}

#[test]
fn default_confidence_lies_in_its_range() {
    let mut w = one(&WorldConfig::default(), [-2.0, 0.0, 0.5], 0.0);
    for _ in 0..500 {
        let c = w.sense(0).unwrap().detections[0].conf;
        assert!((0.75..=0.95).contains(&c), "{c}");
    }
}

/// Box → position exactly as the agent's paper-model localization does it (eq. rel_localization):
/// z_C = f_x W / w, p = −R_WC z_C [x̄, ȳ, 1]ᵀ, with R_WC from the sensed (VIO) attitude.
#[test]
fn noise_free_boxes_localize_back_to_the_true_position() {
    let cam = PinholeCamera::reference();
    let loc = BoxLocalizer::new(cam.clone(), &LocalizationConfig::default()).unwrap();
    let starts = [([-2.0, 0.0, 0.4], 0.0), ([-3.0, 1.0, 1.2], -0.3), ([1.5, 2.5, 0.8], -2.2)];
    for (start, yaw) in starts {
        let mut w = one(&quiet(), start, yaw);
        // Fly a little so that pitch, roll and yaw are all non-zero when the frame is taken.
        fly(&mut w, 7, 0.02, [30, 40, 20, -25]);
        assert!(w.state(0).unwrap().tilt.roll > 0.01);
        let s = w.sense(0).unwrap();
        let [qw, qx, qy, qz] = s.attitude;
        let att = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(qw, qx, qy, qz));
        let r_wc = cam.r_wc(&att);
        let d = s.detections.first().expect("landmark in view");
        let obs = BoxObservation { class: i64::from(d.class), conf: d.conf, xywh: d.xywh };
        assert!(loc.screen(&obs).is_ok());
        let p = loc.localize(0, &obs, &r_wc).unwrap().position;
        let truth = Vector3::from(w.truth(0).unwrap().position);
        assert!((p - truth).norm() < 1e-9, "{start:?}: {p} vs {truth}");
    }
}
