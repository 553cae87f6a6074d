//! Bad input is refused with a typed error (naming the field) and never panics; a refused step
//! changes nothing.

mod common;

use advswarm_sim::{ConfidenceModel, DroneSpec, MAX_SUBSTEPS, World, WorldConfig, WorldError};
use common::{one, quiet, spec};

fn field_of(e: WorldError) -> String {
    match e {
        WorldError::InvalidConfig { field, .. } => field,
        WorldError::Camera(_) => "camera".to_owned(),
        other => panic!("expected a config error, got {other:?}"),
    }
}

/// Builds a world from a modified default configuration and returns the offending field.
fn bad(edit: impl FnOnce(&mut WorldConfig)) -> String {
    let mut cfg = WorldConfig::default();
    edit(&mut cfg);
    assert!(cfg.validate().is_err());
    field_of(World::new(&cfg, &[spec("a", [0.0, 0.0, 1.0], 0.0)], 1).unwrap_err())
}

#[test]
fn invalid_config_values_name_their_field() {
    assert_eq!(bad(|c| c.vio.velocity_sigma = -0.1), "vio.velocity_sigma");
    assert_eq!(bad(|c| c.vio.attitude_sigma_deg = f64::NAN), "vio.attitude_sigma_deg");
    assert_eq!(bad(|c| c.vio.height_sigma = f64::INFINITY), "vio.height_sigma");
    assert_eq!(bad(|c| c.dynamics.attitude_tau = 0.0), "dynamics.attitude_tau");
    assert_eq!(bad(|c| c.dynamics.vertical_tau = -1.0), "dynamics.vertical_tau");
    assert_eq!(bad(|c| c.dynamics.max_tilt_deg = 90.0), "dynamics.max_tilt_deg");
    assert_eq!(bad(|c| c.dynamics.max_tilt_deg = -5.0), "dynamics.max_tilt_deg");
    // Finite but beyond any meaning: refused too (a day at most for a time constant).
    assert_eq!(bad(|c| c.dynamics.attitude_tau = 1e300), "dynamics.attitude_tau");
    assert_eq!(bad(|c| c.wind.constant[0] = 1e9), "wind.constant[0]");
    assert_eq!(bad(|c| c.vio.attitude_sigma_deg = 500.0), "vio.attitude_sigma_deg");
    assert_eq!(bad(|c| c.oracle.max_depth = 1e300), "oracle.max_depth");
    assert_eq!(bad(|c| c.dynamics.drag = -0.1), "dynamics.drag");
    assert_eq!(bad(|c| c.dynamics.accel_noise_xy = -1e-3), "dynamics.accel_noise_xy");
    assert_eq!(bad(|c| c.dynamics.accel_noise_z = f64::NAN), "dynamics.accel_noise_z");
    assert_eq!(bad(|c| c.dynamics.rc.percent_per_degree = 0.0), "dynamics.rc.percent_per_degree");
    assert_eq!(
        bad(|c| c.dynamics.rc.yaw_rate_full_scale_deg_s = f64::NAN),
        "dynamics.rc.yaw_rate_full_scale_deg_s"
    );
    assert_eq!(bad(|c| c.wind.constant[1] = f64::NAN), "wind.constant");
    assert_eq!(bad(|c| c.wind.gust_sigma = -0.5), "wind.gust_sigma");
    assert_eq!(bad(|c| c.wind.gust_tau = 0.0), "wind.gust_tau");
    assert_eq!(bad(|c| c.max_substep = 0.0), "max_substep");
    assert_eq!(bad(|c| c.oracle.p_detect = 1.5), "oracle.p_detect");
    assert_eq!(bad(|c| c.oracle.centre_sigma_px = -1.0), "oracle.centre_sigma_px");
    assert_eq!(bad(|c| c.oracle.size_sigma_rel = f64::NAN), "oracle.size_sigma_rel");
    assert_eq!(bad(|c| c.oracle.landmark_size[0] = 0.0), "oracle.landmark_size[0]");
    assert_eq!(bad(|c| c.oracle.drone_size[1] = -0.04), "oracle.drone_size[1]");
    assert_eq!(bad(|c| c.oracle.min_depth = 0.0), "oracle.min_depth");
    assert_eq!(bad(|c| c.oracle.max_depth = 0.05), "oracle.max_depth");
    assert_eq!(bad(|c| c.oracle.fov_margin_px = 240.0), "oracle.fov_margin_px");
    assert_eq!(bad(|c| c.oracle.occlusion_threshold = 1.1), "oracle.occlusion_threshold");
    assert_eq!(
        bad(|c| c.oracle.confidence = ConfidenceModel::Uniform { low: 0.9, high: 0.8 }),
        "oracle.confidence.high"
    );
    assert_eq!(
        bad(|c| c.oracle.confidence = ConfidenceModel::Constant { value: -0.1 }),
        "oracle.confidence.value"
    );
    assert_eq!(
        bad(|c| c.oracle.confidence = ConfidenceModel::Normal { mean: 0.8, std: -1.0 }),
        "oracle.confidence.std"
    );
    assert_eq!(bad(|c| c.camera.fx = 0.0), "camera");
    assert_eq!(bad(|c| c.camera.width = 0), "camera");
}

#[test]
fn error_messages_are_readable() {
    let mut cfg = WorldConfig::default();
    cfg.dynamics.attitude_tau = 0.0;
    let msg = cfg.validate().unwrap_err().to_string();
    assert_eq!(
        msg,
        "invalid world config field `dynamics.attitude_tau`: must be in (0, 86400] s, got 0.0"
    );
}

#[test]
fn invalid_drone_specs_are_refused() {
    let cfg = WorldConfig::default();
    let check = |drones: &[DroneSpec], index: usize, field: &str| match World::new(&cfg, drones, 1)
    {
        Err(WorldError::InvalidDrone { index: i, field: f, .. }) => {
            assert_eq!((i, f), (index, field));
        }
        other => panic!("expected InvalidDrone, got {other:?}"),
    };
    check(&[spec("", [0.0; 3], 0.0)], 0, "name");
    check(&[spec("a", [0.0; 3], 0.0), spec("a", [1.0, 0.0, 0.0], 0.0)], 1, "name");
    check(&[spec("a", [f64::NAN, 0.0, 0.0], 0.0)], 0, "position");
    check(&[spec("a", [0.0, 0.0, -0.01], 0.0)], 0, "position");
    check(&[spec("a", [0.0; 3], f64::INFINITY)], 0, "yaw");
}

#[test]
fn bad_steps_are_refused_and_change_nothing() {
    let mut w = one(&WorldConfig::default(), [-2.0, 0.0, 1.0], 0.0);
    w.step(0.02, &[[10, 20, 0, 0]]).unwrap();
    let (t0, truth0) = (w.time(), w.truth(0));
    for dt in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -0.02, 0.0, -0.0] {
        assert!(matches!(w.step(dt, &[[0; 4]]), Err(WorldError::InvalidDt(_))), "dt {dt}");
    }
    assert_eq!(w.step(0.02, &[]), Err(WorldError::CommandCount { expected: 1, got: 0 }));
    assert_eq!(
        w.step(0.02, &[[0; 4], [0; 4]]),
        Err(WorldError::CommandCount { expected: 1, got: 2 })
    );
    let too_long = 0.005 * (MAX_SUBSTEPS as f64 + 10.0);
    assert!(matches!(w.step(too_long, &[[0; 4]]), Err(WorldError::TooManySubsteps { .. })));
    assert!(matches!(w.step(1e300, &[[0; 4]]), Err(WorldError::TooManySubsteps { .. })));
    assert_eq!((w.time(), w.truth(0)), (t0, truth0));
    // A refused step did not consume random numbers either: same future as an untouched twin.
    let mut twin = one(&WorldConfig::default(), [-2.0, 0.0, 1.0], 0.0);
    twin.step(0.02, &[[10, 20, 0, 0]]).unwrap();
    w.step(0.02, &[[0; 4]]).unwrap();
    twin.step(0.02, &[[0; 4]]).unwrap();
    assert_eq!(w.truth(0), twin.truth(0));
}

#[test]
fn out_of_range_indices_give_none() {
    let mut w = one(&quiet(), [-2.0, 0.0, 1.0], 0.0);
    assert!(w.truth(99).is_none());
    assert!(w.sense(99).is_none());
    assert!(w.state(1).is_none());
    assert!(w.ground_contacts(1).is_none() && w.on_ground(1).is_none());
    assert_eq!(w.index_of("d0"), Some(0));
    assert_eq!(w.index_of("nobody"), None);
}

#[test]
fn an_empty_world_works() {
    let mut w = World::new(&WorldConfig::default(), &[], 0).unwrap();
    assert!(w.is_empty() && w.names().is_empty());
    assert_eq!(w.len(), 0);
    w.step(0.02, &[]).unwrap();
    assert!((w.time() - 0.02).abs() < 1e-15);
    assert!(w.sense(0).is_none());
}

#[test]
fn tiny_and_odd_steps_are_fine() {
    let mut w = one(&WorldConfig::default(), [-2.0, 0.0, 1.0], 0.0);
    for dt in [1e-300, 5e-324, 0.0049999, 0.005, 0.0050001, 0.0333, 1.0] {
        w.step(dt, &[[-128, 127, -128, 127]]).unwrap();
    }
    let t = w.truth(0).unwrap();
    assert!(t.position.iter().chain(&t.velocity).chain(&t.attitude).all(|v| v.is_finite()));
    assert_eq!(w.names(), vec!["d0".to_owned()]);
}
