//! Small linear-algebra helpers shared by the estimator and the metrics.
//!
//! The paper's filter keeps the three axes decoupled (diagonal P_0, Q, R), so P only couples
//! position and velocity of the same axis. The helpers take a closed-form fast path for that
//! structure and fall back to a general symmetric eigen-decomposition otherwise.

use nalgebra::{Matrix3, Matrix6, SymmetricEigen, Vector3};

/// Largest absolute eigenvalue of a symmetric 2×2 matrix [[a, b], [b, d]].
fn sym2_spectral_radius(a: f64, b: f64, d: f64) -> f64 {
    let mean = 0.5 * (a + d);
    let radius = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    (mean + radius).abs().max((mean - radius).abs())
}

/// Whether a 6×6 matrix only couples entry i with entry j when i ≡ j (mod 3), i.e. the three
/// axes (x, y, z) of a [p; v] state are independent.
fn axes_decoupled(p: &Matrix6<f64>) -> bool {
    (0..6).all(|i| (0..6).all(|j| i % 3 == j % 3 || p[(i, j)] == 0.0))
}

/// Induced 2-norm ‖P‖₂ of a symmetric matrix: its largest absolute eigenvalue
/// (the stability metric of the paper's Fig. 5a and Tables I–III). NaN in, NaN out.
pub fn spectral_norm_sym6(p: &Matrix6<f64>) -> f64 {
    if !p.iter().all(|v| v.is_finite()) {
        return f64::NAN;
    }
    if axes_decoupled(p) {
        (0..3)
            .map(|a| sym2_spectral_radius(p[(a, a)], p[(a, a + 3)], p[(a + 3, a + 3)]))
            .fold(0.0, f64::max)
    } else {
        SymmetricEigen::new(*p).eigenvalues.iter().fold(0.0, |m, v| m.max(v.abs()))
    }
}

/// Symmetrises a matrix in place: P ← (P + Pᵀ)/2, to stop rounding from breaking symmetry.
pub fn symmetrise(p: &mut Matrix6<f64>) {
    for i in 0..6 {
        for j in (i + 1)..6 {
            let m = 0.5 * (p[(i, j)] + p[(j, i)]);
            p[(i, j)] = m;
            p[(j, i)] = m;
        }
    }
}

/// A symmetric 3×3 matrix B decomposed once so that quadratic forms eᵀ (B + r I)⁻¹ e can be
/// evaluated for many isotropic shifts r in a few flops each (B = V Λ Vᵀ ⇒
/// eᵀ (B + rI)⁻¹ e = Σᵢ (vᵢᵀ e)² / (λᵢ + r)). Used by the gate, where every candidate box has
/// its own R_pos(pr) = r(pr) I + R_const but shares P_{k|k−1}.
#[derive(Debug, Clone)]
pub struct ShiftedQuadratic {
    /// Eigenvectors as rows (identity when B is diagonal).
    basis: Matrix3<f64>,
    /// Eigenvalues of B.
    eigenvalues: Vector3<f64>,
}

impl ShiftedQuadratic {
    /// Decomposes a symmetric matrix B.
    pub fn new(b: &Matrix3<f64>) -> Self {
        let diagonal = b[(0, 1)] == 0.0 && b[(0, 2)] == 0.0 && b[(1, 2)] == 0.0;
        if diagonal || !b.iter().all(|v| v.is_finite()) {
            Self { basis: Matrix3::identity(), eigenvalues: b.diagonal() }
        } else {
            let eig = SymmetricEigen::new(*b);
            Self { basis: eig.eigenvectors.transpose(), eigenvalues: eig.eigenvalues }
        }
    }

    /// eᵀ (B + r I)⁻¹ e, or `None` when B + r I is not positive definite (or the result is not
    /// finite), in which case no distance can be trusted.
    #[inline]
    pub fn eval(&self, e: &Vector3<f64>, r: f64) -> Option<f64> {
        let z = self.basis * e;
        let mut sum = 0.0;
        for i in 0..3 {
            let s = self.eigenvalues[i] + r;
            // NaN fails this too: a non-finite eigenvalue means no distance.
            if s.is_nan() || s <= 0.0 {
                return None;
            }
            sum += z[i] * z[i] / s;
        }
        sum.is_finite().then_some(sum)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_path_matches_general_eigen() {
        let mut p = Matrix6::<f64>::zeros();
        for a in 0..3 {
            p[(a, a)] = 0.1 + a as f64;
            p[(a + 3, a + 3)] = 0.05 * (a as f64 + 1.0);
            p[(a, a + 3)] = 0.02;
            p[(a + 3, a)] = 0.02;
        }
        let general = SymmetricEigen::new(p).eigenvalues.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!((spectral_norm_sym6(&p) - general).abs() < 1e-12);
        // Coupled matrix goes through the general path.
        p[(0, 1)] = 0.3;
        p[(1, 0)] = 0.3;
        let general = SymmetricEigen::new(p).eigenvalues.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!((spectral_norm_sym6(&p) - general).abs() < 1e-12);
    }

    #[test]
    fn identity_block_diag_norm() {
        // diag(I3, 0.05 I3) = P_0 of the paper: ‖P_0‖₂ = 1.
        let p = Matrix6::from_diagonal(&nalgebra::Vector6::new(1.0, 1.0, 1.0, 0.05, 0.05, 0.05));
        assert_eq!(spectral_norm_sym6(&p), 1.0);
        let mut bad = p;
        bad[(2, 2)] = f64::NAN;
        assert!(spectral_norm_sym6(&bad).is_nan());
    }

    #[test]
    fn shifted_quadratic_matches_inverse() {
        let b = Matrix3::new(0.5, 0.1, 0.0, 0.1, 0.4, 0.05, 0.0, 0.05, 0.3);
        let q = ShiftedQuadratic::new(&b);
        let e = Vector3::new(0.3, -0.7, 0.2);
        for r in [0.01, 0.07, 0.41] {
            let s = b + Matrix3::identity() * r;
            let direct = (e.transpose() * s.try_inverse().unwrap() * e)[0];
            assert!((q.eval(&e, r).unwrap() - direct).abs() < 1e-12);
        }
        // Indefinite shift gives no distance.
        assert!(q.eval(&e, -10.0).is_none());
    }
}
