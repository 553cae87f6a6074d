//! Prediction step of eq. kalman_filter: x̂_{k|k−1} = F x̂_{k−1}, P_{k|k−1} = F P_{k−1} Fᵀ + Q.

use super::GaussianState;
use crate::linalg::symmetrise;
use nalgebra::Matrix6;

/// Propagates a belief over a time step.
pub trait Predictor {
    /// Predicts the belief `dt` seconds ahead.
    fn predict(&self, state: &GaussianState, dt: f64) -> GaussianState;
}

/// Constant-velocity model per axis: F = [[I3, T_s I3], [0, I3]], Q = diag(σ²_pos I3, σ²_vel I3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstantVelocity {
    /// σ²_pos.
    pub q_pos: f64,
    /// σ²_vel.
    pub q_vel: f64,
    /// Multiply Q by T_s (the paper and the reference code do not).
    pub scale_with_dt: bool,
}

impl Predictor for ConstantVelocity {
    fn predict(&self, s: &GaussianState, dt: f64) -> GaussianState {
        // F is sparse; write F x and F P Fᵀ out by blocks instead of two 6×6 products.
        let mut x = s.x;
        for a in 0..3 {
            x[a] += dt * s.x[a + 3];
        }
        // F P: rows of the position block gain dt × the velocity rows.
        let mut fp = s.p;
        for a in 0..3 {
            for j in 0..6 {
                fp[(a, j)] += dt * s.p[(a + 3, j)];
            }
        }
        // (F P) Fᵀ: columns of the position block gain dt × the velocity columns.
        let mut p: Matrix6<f64> = fp;
        for a in 0..3 {
            for i in 0..6 {
                p[(i, a)] += dt * fp[(i, a + 3)];
            }
        }
        let scale = if self.scale_with_dt { dt } else { 1.0 };
        for a in 0..3 {
            p[(a, a)] += self.q_pos * scale;
            p[(a + 3, a + 3)] += self.q_vel * scale;
        }
        symmetrise(&mut p);
        GaussianState { x, p }
    }
}
