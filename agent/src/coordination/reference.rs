//! Shared reference velocity profile v_ref and its rate v̇_ref (paper Sec. IV; used by eq. ctrl_pr).
//!
//! The paper defines the profile per *iteration* k, not per second:
//! v_ref(k) = [0, 2πf cos(2πk/P)] with f = 0.1 and P = 500 iterations. Its rate in eq. ctrl_pr
//! must be an acceleration (m/s²), so the derivative with respect to k is divided by the actual step
//! T_s = t_k − t_{k−1} that the caller measured:
//! v̇_ref(k) = [0, −2πf · (2π/P) · sin(2πk/P) / T_s].
//! Dividing by the *actual* T_s (not a nominal one) matters because the iteration rate of the real
//! system varies with perception latency (the paper: T_s ≥ 0.02 s).

use std::f64::consts::TAU;

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use super::{CoordinationError, finite};
use crate::range::Range;

/// Parameters of the reference velocity profile (paper Sec. IV).
///
/// `Default` is the paper's: f = 0.1, P = 500 iterations (two full periods in the 1000 iterations of
/// an experiment).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceVelocity {
    /// f in v_ref = [0, 2πf cos(2πk/P)]: the amplitude of the y component is 2πf (m/s). The paper
    /// calls it a frequency, but since the cosine's argument is in iterations it only scales the
    /// amplitude here.
    pub frequency: f64,
    /// P: the period of the profile in iterations (not seconds).
    pub period_iterations: f64,
}

impl Default for ReferenceVelocity {
    fn default() -> Self {
        Self { frequency: 0.1, period_iterations: 500.0 }
    }
}

impl ReferenceVelocity {
    /// Checks the parameters: f in [−10, 10] (f = 0 gives a hovering formation, useful in tests;
    /// |f| = 10 is already an amplitude of 63 m/s), P in [1, 10¹²] iterations (it divides; a
    /// period shorter than one iteration would only alias).
    ///
    /// # Errors
    /// [`CoordinationError::Range`] naming `reference.frequency` or `reference.period_iterations`.
    pub fn validate(&self) -> Result<(), CoordinationError> {
        Range::closed(-10.0, 10.0).check("reference.frequency", self.frequency)?;
        Range::closed(1.0, 1e12)
            .unit("iterations")
            .check("reference.period_iterations", self.period_iterations)?;
        Ok(())
    }

    /// Phase 2πk/P of iteration k. Computed as τ·(k mod P)/P when P is an integer so that very
    /// long runs do not lose precision in the cosine's argument.
    fn phase(&self, k: u64) -> f64 {
        let p = self.period_iterations;
        // u64 → f64 is exact up to 2^53 iterations, far beyond any run; the modulo keeps the
        // argument small for the trigonometric functions.
        let kf = k as f64;
        let reduced = if p.fract() == 0.0 { kf % p } else { kf };
        TAU * reduced / p
    }

    /// v_ref(k) = [0, 2πf cos(2πk/P)] in m/s, world frame x-y (paper Sec. IV).
    ///
    /// Invalid parameters (see [`validate`](Self::validate)) give the documented safe output
    /// [0, 0] (a hovering reference) rather than NaN.
    pub fn velocity(&self, k: u64) -> Vector2<f64> {
        if self.validate().is_err() {
            return Vector2::zeros();
        }
        Vector2::new(0.0, TAU * self.frequency * self.phase(k).cos())
    }

    /// v̇_ref(k) = [0, −2πf · (2π/P) · sin(2πk/P) / T_s] in m/s² (the feed-forward of eq. ctrl_pr):
    /// the derivative of [`velocity`](Self::velocity) with respect to k, divided by the actual
    /// step `ts` (seconds) between iterations k−1 and k.
    ///
    /// # Errors
    /// Non-finite or non-positive `ts`, or invalid parameters.
    pub fn rate(&self, k: u64, ts: f64) -> Result<Vector2<f64>, CoordinationError> {
        self.validate()?;
        finite(ts, "sample time T_s")?;
        if ts <= 0.0 {
            return Err(CoordinationError::NonPositiveSampleTime { value: ts });
        }
        let dv_dk = -TAU * self.frequency * (TAU / self.period_iterations) * self.phase(k).sin();
        let rate = dv_dk / ts;
        // A tiny positive ts can overflow to ±inf; report it rather than feeding inf forward.
        finite(rate, "reference rate (T_s too small)")?;
        Ok(Vector2::new(0.0, rate))
    }
}
