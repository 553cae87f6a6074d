//! Kalman filter with intermittent position measurements (paper Sec. II-D, eq. kalman_filter).
//!
//! State x = [p; v] ∈ R⁶: p is the robot minus the landmark, v the velocity relative to the
//! shared reference velocity (v − v_ref), both in W. Split as in Stone Soup: a [`Predictor`]
//! (constant velocity, F = [[I, T_s I], [0, I]]) and an [`Updater`] (the paper's separate
//! position/velocity update, the reference code's joint update, or a sequential Joseph-form one).

mod predictor;
mod updater;

pub use predictor::{ConstantVelocity, Predictor};
pub use updater::{
    JointUpdate, JosephSequential, Measurements, Posterior, SeparateUpdate, Updater,
};

use crate::range::{Range, RangeError};
use nalgebra::{Matrix6, Vector6};
use serde::{Deserialize, Serialize};

/// A Gaussian belief: mean x̂ and covariance P.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GaussianState {
    /// Mean [p; v].
    pub x: Vector6<f64>,
    /// Covariance.
    pub p: Matrix6<f64>,
}

impl GaussianState {
    /// Whether every entry of x and P is finite.
    pub fn is_finite(&self) -> bool {
        self.x.iter().chain(self.p.iter()).all(|v| v.is_finite())
    }

    /// Whether P is (numerically) positive definite: its Cholesky factorisation exists.
    pub fn is_positive_definite(&self) -> bool {
        self.p.cholesky().is_some()
    }
}

/// Which measurement update the filter uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum UpdateKind {
    /// eq. kalman_filter as printed: separate position and velocity updates, both gains from
    /// P_{k|k−1}.
    #[default]
    Separate,
    /// The reference code: one joint update with H = I6 when a position is accepted,
    /// a velocity-only update otherwise.
    Joint,
    /// Position then velocity, each in Joseph form (numerically the most robust).
    JosephSequential,
}

impl UpdateKind {
    /// This updater's posterior for the prior and the step's measurements.
    pub fn update(self, prior: &GaussianState, measurements: &Measurements) -> Posterior {
        match self {
            Self::Separate => SeparateUpdate.update(prior, measurements),
            Self::Joint => JointUpdate.update(prior, measurements),
            Self::JosephSequential => JosephSequential.update(prior, measurements),
        }
    }
}

/// Filter parameters (paper Sec. IV defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterConfig {
    /// x̂_{0|−1}.
    pub x0: [f64; 6],
    /// Diagonal of P_{0|−1}.
    pub p0_diag: [f64; 6],
    /// σ²_pos of Q.
    pub q_pos: f64,
    /// σ²_vel of Q.
    pub q_vel: f64,
    /// Scale Q by T_s (continuous white-noise intensity) instead of the paper's per-step Q.
    pub q_scale_with_dt: bool,
    /// R_vel = r_vel I3.
    pub r_vel: f64,
    /// Lower bound on T_s = t_k − t_{k−1} used in F (paper: T_s ≥ 0.02 s).
    pub min_dt: f64,
    /// Measurement update.
    pub update: UpdateKind,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            x0: [0.0; 6],
            p0_diag: [1.0, 1.0, 1.0, 0.05, 0.05, 0.05],
            q_pos: 0.05,
            q_vel: 0.04,
            q_scale_with_dt: false,
            r_vel: 0.078,
            min_dt: 0.02,
            update: UpdateKind::Separate,
        }
    }
}

/// Why a filter configuration cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// A parameter is out of its range: negative, zero where it must be positive, or not finite.
    #[error(transparent)]
    Range(#[from] RangeError),
}

impl FilterConfig {
    /// Checks the parameters: x̂₀ finite, the variances P₀ and R_vel > 0, Q ≥ 0 (all at most
    /// 10⁶ in their units: more is a typo, not a belief), `min_dt` a duration in [0, a day].
    ///
    /// # Errors
    /// [`FilterError::Range`] naming the first bad field.
    pub fn validate(&self) -> Result<(), FilterError> {
        for (i, v) in self.x0.iter().enumerate() {
            Range::finite().check(format!("x0[{i}]"), *v)?;
        }
        let variance = Range::left_open(0.0, 1e6);
        for (i, v) in self.p0_diag.iter().enumerate() {
            variance.check(format!("p0_diag[{i}]"), *v)?;
        }
        Range::closed(0.0, 1e6).check("q_pos", self.q_pos)?;
        Range::closed(0.0, 1e6).check("q_vel", self.q_vel)?;
        variance.check("r_vel", self.r_vel)?;
        Range::duration_or_zero().check("min_dt", self.min_dt)?;
        Ok(())
    }

    /// The initial belief (x̂_{0|−1}, P_{0|−1}).
    pub fn initial_state(&self) -> GaussianState {
        GaussianState {
            x: Vector6::from_row_slice(&self.x0),
            p: Matrix6::from_diagonal(&Vector6::from_row_slice(&self.p0_diag)),
        }
    }
}
