//! Shared helpers of the integration tests.
// Each test binary that includes these helpers uses only some of them.
#![allow(dead_code)]

use advswarm_sim::{ConfidenceModel, DroneSpec, World, WorldConfig};

/// The default world with every noise source off and a fixed confidence, so that outcomes can be
/// computed by hand.
pub fn quiet() -> WorldConfig {
    let mut cfg = WorldConfig::default();
    cfg.dynamics.accel_noise_xy = 0.0;
    cfg.dynamics.accel_noise_z = 0.0;
    cfg.oracle.centre_sigma_px = 0.0;
    cfg.oracle.size_sigma_rel = 0.0;
    cfg.oracle.confidence = ConfidenceModel::Constant { value: 0.9 };
    cfg.vio.velocity_sigma = 0.0;
    cfg.vio.attitude_sigma_deg = 0.0;
    cfg.vio.height_sigma = 0.0;
    cfg
}

pub fn spec(name: &str, position: [f64; 3], yaw: f64) -> DroneSpec {
    DroneSpec { name: name.to_owned(), position, yaw }
}

/// One drone called "d0" in a world built from `cfg`.
pub fn one(cfg: &WorldConfig, position: [f64; 3], yaw: f64) -> World {
    World::new(cfg, &[spec("d0", position, yaw)], 7).expect("valid world")
}

/// Steps `world` `n` times by `dt` holding the same command for every drone.
pub fn fly(world: &mut World, n: usize, dt: f64, rc: [i8; 4]) {
    let cmds = vec![rc; world.len()];
    for _ in 0..n {
        world.step(dt, &cmds).expect("valid step");
    }
}
