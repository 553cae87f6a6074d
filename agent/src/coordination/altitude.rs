//! The separate altitude loop. The paper's footnote to eq. ctrl_pr: the consensus law acts in the
//! x-y plane and "the robots then coordinate at the same altitude through altitude consensus or
//! other control approaches"; the reference code uses a PID on height with target 0.7 m.
//!
//! Output choice: a **vertical speed command in m/s** (> 0 up), clamped to ±`output_limit_m_s`.
//! That keeps SI units inside the library; the Tello's throttle channel is a vertical-speed stick,
//! so [`super::TelloRcConfig::from_tilt`] maps it to percent with one scale factor. (The reference
//! code's PID outputs throttle percent directly; its gains correspond to ours times
//! 100 / `vertical_speed_full_scale_m_s`.)
//!
//! The PID: derivative on the measurement (no kick when the target changes), optional first-order
//! filter on that derivative (the Tello reports height in whole centimetres, so a raw difference
//! quotient is spiky), integrator with both a hard bound and conditional integration (anti-windup:
//! the integral is not advanced while the output is saturated in the direction of the error),
//! variable dt per call.

use serde::{Deserialize, Serialize};

use super::{CoordinationError, finite};
use crate::range::Range;

/// Parameters of the altitude PID.
///
/// `Default`: target 0.7 m (the reference code). The paper gives no altitude gains; the defaults
/// (kp = 2.0 1/s, ki = 0.2 1/s², kd = 0.1, limit 0.5 m/s) are chosen for a vertical-speed command
/// loop like the Tello's (on an ideal ḣ = command plant: 0 → 0.7 m with < 2 cm overshoot, within
/// 3 mm after 20 s) and are meant to be tuned on the drone.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AltitudePidConfig {
    /// Target height above the take-off point (m).
    pub target_m: f64,
    /// Proportional gain (m/s per m of error).
    pub kp: f64,
    /// Integral gain (m/s per m·s of accumulated error).
    pub ki: f64,
    /// Derivative gain on the measured climb rate (m/s per m/s).
    pub kd: f64,
    /// |output| ≤ this (m/s).
    pub output_limit_m_s: f64,
    /// |ki · integral| ≤ this (m/s): hard bound on the integral's share of the output.
    pub integral_limit_m_s: f64,
    /// Time constant of the first-order filter on the derivative (s); 0 = no filter.
    pub derivative_filter_tau_s: f64,
}

impl Default for AltitudePidConfig {
    fn default() -> Self {
        Self {
            target_m: 0.7,
            kp: 2.0,
            ki: 0.2,
            kd: 0.1,
            output_limit_m_s: 0.5,
            integral_limit_m_s: 0.3,
            derivative_filter_tau_s: 0.1,
        }
    }
}

impl AltitudePidConfig {
    /// Target in [−100, 100] m; gains in [0, 1000]; the output limit in (0, 100] m/s and the
    /// integral limit in [0, 100] m/s; τ a duration in [0, a day] s (0 = no filter).
    ///
    /// # Errors
    /// [`CoordinationError::Range`] naming the field (`altitude.kp`, …).
    pub fn validate(&self) -> Result<(), CoordinationError> {
        Range::closed(-100.0, 100.0).unit("m").check("altitude.target_m", self.target_m)?;
        let gain = Range::closed(0.0, 1000.0);
        gain.check("altitude.kp", self.kp)?;
        gain.check("altitude.ki", self.ki)?;
        gain.check("altitude.kd", self.kd)?;
        Range::left_open(0.0, 100.0)
            .unit("m/s")
            .check("altitude.output_limit_m_s", self.output_limit_m_s)?;
        Range::closed(0.0, 100.0)
            .unit("m/s")
            .check("altitude.integral_limit_m_s", self.integral_limit_m_s)?;
        Range::duration_or_zero()
            .check("altitude.derivative_filter_tau_s", self.derivative_filter_tau_s)?;
        Ok(())
    }
}

/// How an [`AltitudePid::update`] call went.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum AltitudeStatus {
    /// Normal update, output within the limit.
    Ok,
    /// Normal update, output clamped to ±limit.
    Saturated,
    /// The height was NaN/inf (or so large the terms overflowed): safe output 0 m/s (hold), state
    /// untouched, so the next valid sample continues as if this one had not arrived.
    InvalidMeasurement,
    /// dt ≤ 0 or non-finite (clock glitch, duplicate sample): output from P and the stored integral
    /// only, clamped; integrator, derivative and stored measurement untouched.
    InvalidDt,
}

/// Output of one [`AltitudePid::update`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AltitudeOutput {
    /// Vertical speed command (m/s, > 0 up), always finite and within ±limit.
    pub vertical_speed_m_s: f64,
    /// What happened.
    pub status: AltitudeStatus,
}

/// The altitude PID with its state (integral, last height, filtered derivative).
#[derive(Debug, Clone, PartialEq)]
pub struct AltitudePid {
    config: AltitudePidConfig,
    /// ∫ e dt (m·s).
    integral: f64,
    /// Last valid height (m); None before the first sample, so the first derivative is 0.
    last_height: Option<f64>,
    /// Filtered −dh/dt (m/s).
    derivative: f64,
}

impl AltitudePid {
    /// A PID with a validated config and zero state.
    ///
    /// # Errors
    /// A config that fails [`AltitudePidConfig::validate`].
    pub fn new(config: AltitudePidConfig) -> Result<Self, CoordinationError> {
        config.validate()?;
        Ok(Self { config, integral: 0.0, last_height: None, derivative: 0.0 })
    }

    /// The config in use.
    pub fn config(&self) -> &AltitudePidConfig {
        &self.config
    }

    /// Changes the target height (m); no derivative kick, since the derivative is on the
    /// measurement.
    ///
    /// # Errors
    /// [`CoordinationError::NonFinite`] for a non-finite target (the old one is kept).
    pub fn set_target(&mut self, target_m: f64) -> Result<(), CoordinationError> {
        self.config.target_m = finite(target_m, "altitude target")?;
        Ok(())
    }

    /// Zeroes the state (e.g. after landing).
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.last_height = None;
        self.derivative = 0.0;
    }

    /// The integral's current share ki·∫e dt of the output (m/s); for logging and tests.
    pub fn integral_term(&self) -> f64 {
        self.config.ki * self.integral
    }

    /// One step with the measured height `height_m` (m) and the time `dt_s` (s) since the previous
    /// call. See [`AltitudeStatus`] for the handling of bad inputs; the output is always finite.
    pub fn update(&mut self, height_m: f64, dt_s: f64) -> AltitudeOutput {
        let c = self.config;
        let limit = c.output_limit_m_s;
        if !height_m.is_finite() {
            return AltitudeOutput {
                vertical_speed_m_s: 0.0,
                status: AltitudeStatus::InvalidMeasurement,
            };
        }
        let error = c.target_m - height_m;
        let p = c.kp * error;
        if !p.is_finite() {
            return AltitudeOutput {
                vertical_speed_m_s: 0.0,
                status: AltitudeStatus::InvalidMeasurement,
            };
        }
        if !dt_s.is_finite() || dt_s <= 0.0 {
            let out = (p + self.integral_term()).clamp(-limit, limit);
            return AltitudeOutput { vertical_speed_m_s: out, status: AltitudeStatus::InvalidDt };
        }

        // Derivative on measurement: −dh/dt, so a target step causes no spike.
        let raw = match self.last_height {
            Some(h0) => -(height_m - h0) / dt_s,
            None => 0.0,
        };
        let derivative = if c.derivative_filter_tau_s > 0.0 {
            // Discrete first-order low-pass, exact for any dt: weight dt/(τ + dt).
            self.derivative + dt_s / (c.derivative_filter_tau_s + dt_s) * (raw - self.derivative)
        } else {
            raw
        };
        let d = c.kd * derivative;

        // Candidate integral, bounded so that |ki·I| ≤ integral_limit.
        let mut candidate = self.integral + error * dt_s;
        if c.ki > 0.0 {
            let bound = c.integral_limit_m_s / c.ki;
            candidate = candidate.clamp(-bound, bound);
        }
        let unsat = p + c.ki * candidate + d;
        if !d.is_finite() || !candidate.is_finite() || !unsat.is_finite() {
            return AltitudeOutput {
                vertical_speed_m_s: 0.0,
                status: AltitudeStatus::InvalidMeasurement,
            };
        }
        // Conditional integration: while the output is saturated and the error pushes further
        // into the saturation, keep the old integral (it could only wind up).
        let winding_up = unsat.abs() > limit && error.signum() == unsat.signum();
        if !winding_up {
            self.integral = candidate;
        }
        self.derivative = derivative;
        self.last_height = Some(height_m);

        let unclamped = p + c.ki * self.integral + d;
        let out = unclamped.clamp(-limit, limit);
        let status = if out == unclamped { AltitudeStatus::Ok } else { AltitudeStatus::Saturated };
        AltitudeOutput { vertical_speed_m_s: out, status }
    }
}
