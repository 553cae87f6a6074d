//! The world's configuration: the `[world]` section of an experiment file.
//!
//! Every struct is `#[serde(deny_unknown_fields, default)]`: a missing field takes its default, a
//! misspelt one is an error rather than a silently ignored setting. Units are SI unless the field
//! name says otherwise (`_deg`, `_px`). [`WorldConfig::validate`] checks every range and names the
//! offending field by its dotted path.

use advswarm_agent::camera::{CameraConfig, PinholeCamera};
use advswarm_agent::coordination::TelloRcConfig;
use serde::{Deserialize, Serialize};

use crate::WorldError;
use crate::check::{finite3, from_range, within};
use crate::oracle::OracleConfig;
use advswarm_agent::coordination::CoordinationError;
use advswarm_agent::range::Range;

/// Everything about the simulated world except the drone list and the seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldConfig {
    /// Longest internal integration sub-step, seconds (default 5 ms). [`crate::World::step`]
    /// splits its `dt` into equal sub-steps no longer than this.
    pub max_substep: f64,
    /// The camera of every drone (intrinsics and mount), the agent's type so that both sides can
    /// share one table. Default: the reference 640×480 camera pitched 11° down.
    pub camera: CameraConfig,
    /// Flight dynamics (eq. ol_sys__) and the Tello rc mapping.
    pub dynamics: DynamicsConfig,
    /// Wind disturbance.
    pub wind: WindConfig,
    /// Oracle camera: projected landmark and drone boxes with noise.
    pub oracle: OracleConfig,
    /// Visual-inertial odometry and height sensor noise.
    pub vio: VioConfig,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            max_substep: 0.005,
            camera: CameraConfig::default(),
            dynamics: DynamicsConfig::default(),
            wind: WindConfig::default(),
            oracle: OracleConfig::default(),
            vio: VioConfig::default(),
        }
    }
}

impl WorldConfig {
    /// The same world without wind and without process noise: a drone told to hold still does
    /// (sensor noise stays). For virtual Tellos flown by hand and for tests.
    pub fn calm(mut self) -> Self {
        self.wind.constant = [0.0; 3];
        self.wind.gust_sigma = 0.0;
        self.dynamics.accel_noise_xy = 0.0;
        self.dynamics.accel_noise_z = 0.0;
        self
    }

    /// Checks every field; the error names the first offending one.
    ///
    /// # Errors
    /// [`WorldError::InvalidConfig`] or [`WorldError::Camera`].
    pub fn validate(&self) -> Result<(), WorldError> {
        within("max_substep", self.max_substep, Range::duration())?;
        PinholeCamera::new(&self.camera)?;
        self.dynamics.validate()?;
        self.wind.validate()?;
        self.oracle.validate(&self.camera)?;
        self.vio.validate()
    }
}

/// The reduced-order quadrotor model of eq. ol_sys__ plus the platform's inner loops.
///
/// Horizontal: a_xy = g R(ψ) [Δθ, Δφ]ᵀ − drag · v_xy + wind + noise, the attitude [Δθ, Δφ]
/// following the rc tilt command through a first-order lag. Vertical: the speed follows the rc
/// throttle command through a first-order lag. Yaw: integrates the rc yaw-rate command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DynamicsConfig {
    /// Time constant of the attitude (pitch and roll) response to the tilt command, s (0.1).
    pub attitude_tau: f64,
    /// Time constant of the vertical-speed response to the throttle command, s (0.2).
    pub vertical_tau: f64,
    /// Tilt saturation per axis, degrees (10: the Tello's rc ±100 %). Must be in (0, 90).
    pub max_tilt_deg: f64,
    /// Linear horizontal drag coefficient, 1/s (0: the paper's pure double integrator).
    pub drag: f64,
    /// σ_a of the white horizontal acceleration noise, per axis, as a noise intensity in
    /// m/s² per √Hz (= m/s^1.5; default 0.02): the velocity random walk grows as σ_a √t whatever
    /// the sub-step, because each sub-step h draws a constant acceleration of std σ_a / √h.
    pub accel_noise_xy: f64,
    /// σ_a of the white vertical acceleration noise, same units and meaning (0.02).
    pub accel_noise_z: f64,
    /// The Tello rc scale factors this world inverts: the agent's `TelloRcConfig` (defaults
    /// 10 %/°, throttle 100 % = 1.0 m/s, yaw 100 % = 100 °/s). In TOML give all three fields.
    pub rc: TelloRcConfig,
}

impl Default for DynamicsConfig {
    fn default() -> Self {
        Self {
            attitude_tau: 0.1,
            vertical_tau: 0.2,
            max_tilt_deg: 10.0,
            drag: 0.0,
            accel_noise_xy: 0.02,
            accel_noise_z: 0.02,
            rc: TelloRcConfig::default(),
        }
    }
}

impl DynamicsConfig {
    fn validate(&self) -> Result<(), WorldError> {
        within("dynamics.attitude_tau", self.attitude_tau, Range::duration())?;
        within("dynamics.vertical_tau", self.vertical_tau, Range::duration())?;
        // At 90° the drone would be on its side: no lift left to hold its height.
        within("dynamics.max_tilt_deg", self.max_tilt_deg, Range::open(0.0, 90.0).unit("degrees"))?;
        within("dynamics.drag", self.drag, Range::closed(0.0, 1000.0).unit("1/s"))?;
        let noise = Range::closed(0.0, 1000.0).unit("m/s^1.5");
        within("dynamics.accel_noise_xy", self.accel_noise_xy, noise)?;
        within("dynamics.accel_noise_z", self.accel_noise_z, noise)?;
        // The agent's own check of the same type, so both sides accept the same scale factors.
        self.rc.validate().map_err(|e| match e {
            CoordinationError::Range(r) => from_range("dynamics.".into(), r),
            other => WorldError::config("dynamics.rc", other.to_string()),
        })?;
        Ok(())
    }
}

/// Wind, modelled directly as an acceleration disturbance (m/s²) added to every drone's
/// dynamics, not as an air velocity times a drag coefficient: with the paper's drag-free model
/// (drag = 0) an air-velocity wind would have no effect at all.
///
/// The gust is an Ornstein–Uhlenbeck process per axis, d g = −g/τ dt + σ √(2/τ) dW, whose
/// stationary standard deviation is σ; it starts in its stationary distribution. Each drone has
/// its own gust realisation (its own random stream); the constant part is shared.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindConfig {
    /// Constant acceleration in W (x, y, z), m/s² ([0, 0, 0]).
    pub constant: [f64; 3],
    /// Stationary standard deviation σ of the gust per axis, m/s² (0: no gust).
    pub gust_sigma: f64,
    /// Correlation time τ of the gust, s (2).
    pub gust_tau: f64,
}

impl Default for WindConfig {
    fn default() -> Self {
        Self { constant: [0.0; 3], gust_sigma: 0.0, gust_tau: 2.0 }
    }
}

impl WindConfig {
    fn validate(&self) -> Result<(), WorldError> {
        finite3("wind.constant", self.constant)?;
        // Accelerations in m/s²: a hundred g is no wind.
        let accel = Range::closed(-1000.0, 1000.0).unit("m/s²");
        for (i, c) in self.constant.iter().enumerate() {
            within(&format!("wind.constant[{i}]"), *c, accel)?;
        }
        within("wind.gust_sigma", self.gust_sigma, Range::closed(0.0, 1000.0).unit("m/s²"))?;
        within("wind.gust_tau", self.gust_tau, Range::duration())?;
        Ok(())
    }
}

/// Visual-inertial odometry (velocity, attitude) and the downward range sensor (height).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VioConfig {
    /// Standard deviation of the white velocity noise per axis of W, m/s (0.05). Reported to the
    /// agent as `velocity_var` = σ².
    pub velocity_sigma: f64,
    /// Standard deviation of each of the roll, pitch and yaw errors composed onto the true
    /// attitude, degrees (0.2).
    pub attitude_sigma_deg: f64,
    /// Standard deviation of the height (range-to-ground) noise, m (0.01).
    pub height_sigma: f64,
}

impl Default for VioConfig {
    fn default() -> Self {
        Self { velocity_sigma: 0.05, attitude_sigma_deg: 0.2, height_sigma: 0.01 }
    }
}

impl VioConfig {
    fn validate(&self) -> Result<(), WorldError> {
        within("vio.velocity_sigma", self.velocity_sigma, Range::closed(0.0, 100.0).unit("m/s"))?;
        let angle = Range::closed(0.0, 180.0).unit("degrees");
        within("vio.attitude_sigma_deg", self.attitude_sigma_deg, angle)?;
        within("vio.height_sigma", self.height_sigma, Range::closed(0.0, 100.0).unit("m"))?;
        Ok(())
    }
}
