//! One line of a recorded trace, as `advswarm replay` reads it (JSON lines: README, "Replay a
//! trace"): its serde type and the check that turns its `R_wc` into a rotation. The JSON itself
//! is read by the caller (the root crate's `replay.rs`, the `replay_line` fuzz target), so that
//! this crate stays free of a JSON dependency.
//!
//! Line: `{"t": s, "R_wc": [9, row-major camera→world], "y_vel": [3] (optional), "boxes":
//! [{"class": int, "conf": number, "xywh": [xc, yc, w, h]}], "p_true": [3] (optional)}`;
//! unknown fields are ignored.

use crate::estimator::StepInput;
use crate::localization::BoxObservation;
use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::Deserialize;
use thiserror::Error;

/// One input line.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct TraceLine {
    /// t_k, seconds.
    pub t: f64,
    /// Camera→world rotation, row-major; [`rotation`] checks it.
    #[serde(rename = "R_wc")]
    pub r_wc: [f64; 9],
    /// y_vel = v − v_ref in W, if the trace has one.
    #[serde(default)]
    pub y_vel: Option<[f64; 3]>,
    /// The frame's detections.
    #[serde(default)]
    pub boxes: Vec<BoxObservation>,
    /// The true robot-minus-landmark position, for the summary only: never seen by the
    /// estimator.
    #[serde(default)]
    pub p_true: Option<[f64; 3]>,
}

impl TraceLine {
    /// The estimator's input for this line, with `r_wc` as [`rotation`] returned it.
    pub fn step_input(&self, r_wc: Rotation3<f64>) -> StepInput<'_> {
        StepInput { t: self.t, r_wc, velocity: self.y_vel.map(Vector3::from), boxes: &self.boxes }
    }
}

/// Largest deviation of RᵀR from I accepted for an input rotation (float32 logs reach ~1e-6);
/// the matrix is then projected onto the nearest rotation.
pub const ROTATION_TOLERANCE: f64 = 1e-3;

/// Why a line's `R_wc` is refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum TraceError {
    /// NaN or an infinity among the nine numbers.
    #[error("R_wc has a non-finite entry")]
    NonFinite,
    /// Not orthonormal within [`ROTATION_TOLERANCE`], or a reflection.
    #[error("R_wc is not a rotation (max |RᵀR − I| = {err:.2e}, det = {det:.3})")]
    NotRotation {
        /// max |RᵀR − I| over the entries.
        err: f64,
        /// The determinant.
        det: f64,
    },
}

/// Checks that nine numbers (row-major) form a rotation matrix and returns it re-orthonormalised.
///
/// # Errors
/// [`TraceError`] when an entry is not finite or the matrix is no rotation.
pub fn rotation(m: &[f64; 9]) -> Result<Rotation3<f64>, TraceError> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err(TraceError::NonFinite);
    }
    let r = Matrix3::from_row_slice(m);
    let err = (r.transpose() * r - Matrix3::identity()).abs().max();
    let det = r.determinant();
    if err > ROTATION_TOLERANCE || det <= 0.0 {
        return Err(TraceError::NotRotation { err, det });
    }
    Ok(Rotation3::from_matrix_eps(&r, 1e-12, 32, Rotation3::identity()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_rotations_and_refuses_the_rest() {
        let level = [0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0];
        let r = rotation(&level).expect("a rotation");
        assert!((r.matrix() - Matrix3::from_row_slice(&level)).abs().max() < 1e-12);
        assert_eq!(rotation(&[f64::NAN; 9]), Err(TraceError::NonFinite));
        let scaled = [2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 2.0];
        assert!(matches!(rotation(&scaled), Err(TraceError::NotRotation { .. })));
        let reflection = [-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        assert!(matches!(rotation(&reflection), Err(TraceError::NotRotation { .. })));
    }
}
