//! Measurement update of eq. kalman_filter, with intermittent position measurements (β̄_k).

use super::GaussianState;
use crate::linalg::symmetrise;
use nalgebra::{Matrix3, Matrix6, Matrix6x3, Vector3};

/// The measurements available at step k; `position: None` is β̄_k = 0 (a missed measurement).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurements {
    /// y_pos = p with its R_pos (from the associated box), if any.
    pub position: Option<(Vector3<f64>, Matrix3<f64>)>,
    /// y_vel = v − v_ref from VIO with R_vel, if this step has one.
    pub velocity: Option<(Vector3<f64>, Matrix3<f64>)>,
}

/// Result of an update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Posterior {
    /// The updated belief (the prior itself when nothing could be applied).
    pub state: GaussianState,
    /// Whether the position measurement was applied (β̄_k).
    pub position_applied: bool,
    /// Whether the velocity measurement was applied.
    pub velocity_applied: bool,
    /// Normalised innovation squared of the position measurement, νᵀ S⁻¹ ν.
    pub nis: Option<f64>,
}

/// Applies the measurements of one step to the predicted belief.
pub trait Updater {
    /// Updates the prior x̂_{k|k−1}, P_{k|k−1}.
    fn update(&self, prior: &GaussianState, m: &Measurements) -> Posterior;
}

/// The gain of a 3-dimensional block measurement y = C x + noise with C selecting rows
/// `off..off+3`: K = P Cᵀ S⁻¹, S = C P Cᵀ + R. `None` when S is not positive definite.
fn block_gain(
    p: &Matrix6<f64>,
    off: usize,
    r: &Matrix3<f64>,
) -> Option<(Matrix6x3<f64>, Matrix3<f64>)> {
    let s = p.fixed_view::<3, 3>(off, off) + r;
    let s_inv = s.cholesky()?.inverse();
    let pct: Matrix6x3<f64> = p.fixed_view::<6, 3>(0, off).into_owned();
    Some((pct * s_inv, s_inv))
}

/// Keeps the prior when an update produced non-finite numbers, so no NaN ever leaves the filter.
fn finish(prior: &GaussianState, mut post: Posterior) -> Posterior {
    symmetrise(&mut post.state.p);
    if post.state.is_finite() {
        post
    } else {
        Posterior { state: *prior, position_applied: false, velocity_applied: false, nis: None }
    }
}

/// The paper's update (eq. kalman_filter as printed): both gains from P_{k|k−1},
/// x̂_k = x̂⁻ + β̄ K_pos ν_pos + K_vel ν_vel, P_k = P⁻ − β̄ K_pos C_pos P⁻ − K_vel C_vel P⁻.
/// The two corrections ignore each other, so P_k can lose positive definiteness when
/// position and velocity are strongly correlated; the estimator reports that in telemetry.
#[derive(Debug, Clone, Copy, Default)]
pub struct SeparateUpdate;

impl Updater for SeparateUpdate {
    fn update(&self, prior: &GaussianState, m: &Measurements) -> Posterior {
        let (x0, p0) = (prior.x, prior.p);
        let mut post = Posterior {
            state: *prior,
            position_applied: false,
            velocity_applied: false,
            nis: None,
        };
        for (off, meas) in [(0usize, m.position), (3usize, m.velocity)] {
            let Some((y, r)) = meas else { continue };
            let Some((k, s_inv)) = block_gain(&p0, off, &r) else { continue };
            let nu = y - x0.fixed_rows::<3>(off);
            post.state.x += k * nu;
            post.state.p -= k * p0.fixed_view::<3, 6>(off, 0);
            if off == 0 {
                post.position_applied = true;
                post.nis = Some((nu.transpose() * s_inv * nu)[0]);
            } else {
                post.velocity_applied = true;
            }
        }
        finish(prior, post)
    }
}

/// The reference code's update: with an accepted position, one joint update with H = I6 and
/// R = blockdiag(R_pos, R_vel); otherwise a velocity-only update.
#[derive(Debug, Clone, Copy, Default)]
pub struct JointUpdate;

impl Updater for JointUpdate {
    fn update(&self, prior: &GaussianState, m: &Measurements) -> Posterior {
        match (m.position, m.velocity) {
            (Some((yp, rp)), Some((yv, rv))) => {
                let mut r = Matrix6::zeros();
                r.fixed_view_mut::<3, 3>(0, 0).copy_from(&rp);
                r.fixed_view_mut::<3, 3>(3, 3).copy_from(&rv);
                let Some(chol) = (prior.p + r).cholesky() else {
                    return SeparateUpdate
                        .update(prior, &Measurements { position: None, velocity: m.velocity });
                };
                let s_inv = chol.inverse();
                let k = prior.p * s_inv;
                let mut y = nalgebra::Vector6::zeros();
                y.fixed_rows_mut::<3>(0).copy_from(&yp);
                y.fixed_rows_mut::<3>(3).copy_from(&yv);
                let nu = y - prior.x;
                let state = GaussianState { x: prior.x + k * nu, p: prior.p - k * prior.p };
                // NIS of the position part alone, comparable with the other updaters.
                let nu_p = nu.fixed_rows::<3>(0);
                let nis =
                    block_gain(&prior.p, 0, &rp).map(|(_, si)| (nu_p.transpose() * si * nu_p)[0]);
                finish(
                    prior,
                    Posterior { state, position_applied: true, velocity_applied: true, nis },
                )
            }
            // Without a velocity, the joint update degenerates to the separate one.
            _ => SeparateUpdate.update(prior, m),
        }
    }
}

/// Sequential update, position first and then velocity on the updated belief, each with the
/// Joseph form P = (I − K C) P (I − K C)ᵀ + K R Kᵀ, which keeps P symmetric positive
/// semi-definite even with rounding.
#[derive(Debug, Clone, Copy, Default)]
pub struct JosephSequential;

impl Updater for JosephSequential {
    fn update(&self, prior: &GaussianState, m: &Measurements) -> Posterior {
        let mut post = Posterior {
            state: *prior,
            position_applied: false,
            velocity_applied: false,
            nis: None,
        };
        for (off, meas) in [(0usize, m.position), (3usize, m.velocity)] {
            let Some((y, r)) = meas else { continue };
            let s = post.state;
            let Some((k, s_inv)) = block_gain(&s.p, off, &r) else { continue };
            let nu = y - s.x.fixed_rows::<3>(off);
            let mut ikc = Matrix6::<f64>::identity();
            for a in 0..3 {
                for i in 0..6 {
                    ikc[(i, off + a)] -= k[(i, a)];
                }
            }
            post.state.x = s.x + k * nu;
            post.state.p = ikc * s.p * ikc.transpose() + k * r * k.transpose();
            if off == 0 {
                post.position_applied = true;
                post.nis = Some((nu.transpose() * s_inv * nu)[0]);
            } else {
                post.velocity_applied = true;
            }
        }
        finish(prior, post)
    }
}
