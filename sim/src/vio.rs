//! Visual-inertial odometry and the height sensor, synthesised from the true state.
//!
//! - Velocity: v + σ_v ξ per axis of W (the protocol's `Vio.velocity` is in W); the agent's
//!   velocity update (eq. kalman_filter) gets σ_v² as the per-axis variance.
//! - Attitude: R_err · R_WB with R_err = R_z(δψ) R_y(δθ) R_x(δφ) and δ· ~ N(0, σ_att²): the error
//!   is expressed in W, where VIO's yaw drift lives (roll and pitch being gravity-referenced, the
//!   frame of their small errors does not matter to first order).
//! - Height: z + σ_h ξ, not clamped at 0 (a clamp would bias the noise near the ground).
//!
//! Draws per call, in order: 3 velocity, 3 attitude (roll, pitch, yaw), 1 height normals.

use nalgebra::{UnitQuaternion, Vector3};
use rand_chacha::ChaCha8Rng;

use crate::VioConfig;
use crate::dynamics::DroneState;
use crate::noise::{normal, normal3};

/// One VIO and height reading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct VioReading {
    pub velocity: Vector3<f64>,
    pub attitude: UnitQuaternion<f64>,
    pub velocity_var: [f64; 3],
    pub height: f64,
}

/// The validated VIO model.
#[derive(Debug, Clone)]
pub(crate) struct Vio {
    velocity_sigma: f64,
    attitude_sigma_rad: f64,
    height_sigma: f64,
}

impl Vio {
    /// From a configuration already checked by [`crate::WorldConfig::validate`].
    pub(crate) fn new(cfg: &VioConfig) -> Self {
        Self {
            velocity_sigma: cfg.velocity_sigma,
            attitude_sigma_rad: cfg.attitude_sigma_deg.to_radians(),
            height_sigma: cfg.height_sigma,
        }
    }

    /// A noisy reading of `s`, consuming exactly 7 normals from `rng`.
    pub(crate) fn read(&self, s: &DroneState, rng: &mut ChaCha8Rng) -> VioReading {
        let nv = Vector3::from(normal3(rng));
        let [er, ep, ey] = normal3(rng).map(|n| n * self.attitude_sigma_rad);
        let nh = normal(rng);
        let var = self.velocity_sigma * self.velocity_sigma;
        VioReading {
            velocity: s.velocity + nv * self.velocity_sigma,
            attitude: UnitQuaternion::from_euler_angles(er, ep, ey) * s.attitude(),
            velocity_var: [var; 3],
            height: s.position.z + self.height_sigma * nh,
        }
    }
}
