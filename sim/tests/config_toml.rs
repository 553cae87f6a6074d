//! The `[world]` section as TOML: round trip, defaults for missing fields, unknown fields refused.

use advswarm_sim::{ConfidenceModel, DroneSpec, WorldConfig};

#[test]
fn default_round_trips_through_toml() {
    let cfg = WorldConfig::default();
    let text = toml::to_string(&cfg).unwrap();
    let back: WorldConfig = toml::from_str(&text).unwrap();
    assert_eq!(back, cfg, "{text}");
    assert!(back.validate().is_ok());
}

#[test]
fn an_empty_section_is_the_default() {
    let cfg: WorldConfig = toml::from_str("").unwrap();
    assert_eq!(cfg, WorldConfig::default());
}

#[test]
fn partial_sections_keep_the_other_defaults() {
    let text = r#"
        max_substep = 0.002
        [dynamics]
        drag = 0.3
        [oracle]
        p_detect = 0.7
        confidence = { kind = "normal", mean = 0.8, std = 0.05 }
        [wind]
        gust_sigma = 0.1
    "#;
    let cfg: WorldConfig = toml::from_str(text).unwrap();
    let d = WorldConfig::default();
    assert_eq!(cfg.max_substep, 0.002);
    assert_eq!(cfg.dynamics.drag, 0.3);
    assert_eq!(cfg.dynamics.attitude_tau, d.dynamics.attitude_tau);
    assert_eq!(cfg.oracle.p_detect, 0.7);
    assert_eq!(cfg.oracle.confidence, ConfidenceModel::Normal { mean: 0.8, std: 0.05 });
    assert_eq!(cfg.oracle.landmark_size, [0.47, 0.28]);
    assert_eq!((cfg.wind.gust_sigma, cfg.wind.gust_tau), (0.1, 2.0));
    assert_eq!(cfg.camera, d.camera);
    assert_eq!(cfg.vio, d.vio);
}

#[test]
fn unknown_fields_are_rejected_at_every_level() {
    for text in [
        "max_sub_step = 0.002",
        "[dynamics]\nattitude_lag = 0.1",
        "[wind]\nconstant = [0.0, 0.0, 0.0]\ngusts = 1.0",
        "[oracle]\np_detection = 1.0",
        "[oracle]\nconfidence = { kind = \"uniform\", low = 0.1, high = 0.2, mode = 0.15 }",
        "[oracle]\nconfidence = { kind = \"beta\", a = 1.0 }",
        "[vio]\nvelocity_std = 0.05",
        "[camera]\nfocal = 600.0",
        "[dynamics.rc]\npercent_per_degree = 10.0\nvertical_speed_full_scale_m_s = 1.0\n\
         yaw_rate_full_scale_deg_s = 100.0\nextra = 1",
    ] {
        assert!(toml::from_str::<WorldConfig>(text).is_err(), "accepted: {text}");
    }
}

#[test]
fn wrongly_typed_values_are_rejected() {
    assert!(toml::from_str::<WorldConfig>("[wind]\nconstant = [0.0, 0.0]").is_err());
    assert!(toml::from_str::<WorldConfig>("[oracle]\nlandmark_class = -1").is_err());
    assert!(toml::from_str::<WorldConfig>("max_substep = \"5ms\"").is_err());
}

#[test]
fn drone_specs_parse_with_yaw_optional() {
    #[derive(serde::Deserialize)]
    struct File {
        drones: Vec<DroneSpec>,
    }
    let text = r#"
        [[drones]]
        name = "tello1"
        position = [-2.0, 0.0, 0.7]
        [[drones]]
        name = "tello2"
        position = [-2.9, 0.0, 0.7]
        yaw = 0.1
    "#;
    let f: File = toml::from_str(text).unwrap();
    assert_eq!(f.drones[0].yaw, 0.0);
    assert_eq!(f.drones[1].yaw, 0.1);
    assert!(
        toml::from_str::<File>("[[drones]]\nname = \"a\"\nposition = [0.0, 0.0, 0.0]\nz = 1")
            .is_err()
    );
}
