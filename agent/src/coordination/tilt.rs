//! From the consensus acceleration u to desired pitch/roll deviations (eq. ol_sys__):
//! u = g R(ψ) [Δθ, Δφ]^T, hence [Δθ, Δφ]^T = (1/g) R(ψ)⁻¹ u.
//!
//! # The paper's R(ψ) is a typo
//! The paper prints R(ψ) = [[cos ψ, sin ψ], [cos ψ, −cos ψ]]. Its determinant
//! −cos ψ (cos ψ + sin ψ) vanishes at ψ = π/2 and ψ = 3π/4, so the inverse R⁻¹(ψ) that the paper
//! itself uses would not exist there. The consistent matrix, from the reduced-order model
//! (small-angle tilt of the thrust vector), is
//!
//! R(ψ) = [[cos ψ, sin ψ], [sin ψ, −cos ψ]] = Rot(ψ) · diag(1, −1),
//!
//! whose columns are the body's forward axis and its *right* axis in the world x-y plane. It is a
//! reflection (det = −1) and therefore its own inverse. With ψ = 0: u_x = g Δθ (pitching forward
//! accelerates toward +x) and u_y = −g Δφ (rolling right accelerates toward −y, since y points left
//! in FLU). This also matches the reference code's rc mapping (rc roll = −u_y, rc pitch = u_x).
//!
//! Sign convention of [`Tilt`]: Δθ > 0 tilts the thrust toward the body's forward axis (nose down),
//! Δφ > 0 toward its right side — the same signs as the Tello `rc` pitch and roll channels.

use nalgebra::{Matrix2, Rotation2, Vector2};
use serde::{Deserialize, Serialize};

use super::{CoordinationError, finite, finite2};
use crate::range::Range;

/// Gravitational acceleration g = 9.81 m/s², the value of the paper's model (eq. ol_sys__) and of
/// the reference code (it divides by 9.81). Kept at this rounded value, not the standard
/// 9.80665 m/s², on purpose so that the rc outputs reproduce the reference implementation.
pub const GRAVITY: f64 = 9.81;

/// Desired tilt deviations [Δθ, Δφ] in radians (eq. ol_sys__).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tilt {
    /// Δθ: pitch deviation (rad), > 0 = nose down, accelerating forward.
    pub pitch: f64,
    /// Δφ: roll deviation (rad), > 0 = right side down, accelerating to the right.
    pub roll: f64,
}

impl Tilt {
    /// A tilt from pitch Δθ and roll Δφ in radians.
    pub fn new(pitch: f64, roll: f64) -> Self {
        Self { pitch, roll }
    }

    /// As the vector [Δθ, Δφ]^T of eq. ol_sys__.
    pub fn as_vector(&self) -> Vector2<f64> {
        Vector2::new(self.pitch, self.roll)
    }

    fn is_finite(&self) -> bool {
        self.pitch.is_finite() && self.roll.is_finite()
    }
}

/// R(ψ) of eq. ol_sys__, corrected (see the module documentation):
/// [[cos ψ, sin ψ], [sin ψ, −cos ψ]] = Rot(ψ) · diag(1, −1).
///
/// Built from a `Rotation2` so that the structure (yaw rotation of the body's forward/right axes)
/// is explicit; `yaw` in radians. A non-finite yaw yields a NaN matrix: callers go through
/// [`tilt_from_acceleration`] / [`acceleration_from_tilt`], which reject it first.
pub fn yaw_matrix(yaw: f64) -> Matrix2<f64> {
    // diag(1, −1) turns the body's left axis (FLU +y) into its right axis, the roll direction.
    Rotation2::new(yaw).into_inner() * Matrix2::new(1.0, 0.0, 0.0, -1.0)
}

/// [Δθ, Δφ] = (1/g) R(ψ)⁻¹ u (eq. ol_sys__), with u the horizontal acceleration from eq. ctrl_pr
/// (m/s², world x-y) and ψ = `yaw` (rad). R(ψ) is its own inverse, so no inversion is computed.
///
/// No saturation here; apply [`TiltSaturation`] separately if the platform needs it.
///
/// # Errors
/// [`CoordinationError::NonFinite`] for a non-finite u or yaw.
pub fn tilt_from_acceleration(u: &Vector2<f64>, yaw: f64) -> Result<Tilt, CoordinationError> {
    let u = finite2(u, "acceleration u")?;
    let yaw = finite(yaw, "yaw psi")?;
    // R(ψ)⁻¹ = R(ψ): a reflection is an involution.
    let t = yaw_matrix(yaw) * u / GRAVITY;
    Ok(Tilt::new(t.x, t.y))
}

/// u = g R(ψ) [Δθ, Δφ]^T (eq. ol_sys__): the horizontal acceleration a tilt produces in the
/// reduced-order model. The inverse of [`tilt_from_acceleration`]; used by the simulator.
///
/// # Errors
/// [`CoordinationError::NonFinite`] for a non-finite tilt or yaw.
pub fn acceleration_from_tilt(tilt: &Tilt, yaw: f64) -> Result<Vector2<f64>, CoordinationError> {
    let t = finite2(&tilt.as_vector(), "tilt")?;
    let yaw = finite(yaw, "yaw psi")?;
    Ok(GRAVITY * yaw_matrix(yaw) * t)
}

/// Optional per-axis tilt clamp |Δθ|, |Δφ| ≤ limit. Not part of eq. ol_sys__ (whose small-angle
/// model has no limit) but of the platform: the Tello's rc ±100 % spans ±10°.
///
/// `Default` is the Tello's ±10° (the paper gives no value).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiltSaturation {
    /// Largest |Δθ| and |Δφ| in radians.
    pub max_abs_rad: f64,
}

impl Default for TiltSaturation {
    fn default() -> Self {
        Self { max_abs_rad: 10f64.to_radians() }
    }
}

impl TiltSaturation {
    /// The limit must be an angle in (0, π/2) rad, i.e. (0°, 90°): at 90° the drone would be on
    /// its side, and the small-angle model of eq. ol_sys__ is long gone.
    ///
    /// # Errors
    /// [`CoordinationError::Range`] naming `saturation.max_abs_rad`.
    pub fn validate(&self) -> Result<(), CoordinationError> {
        Range::open(0.0, std::f64::consts::FRAC_PI_2)
            .unit("rad")
            .check("saturation.max_abs_rad", self.max_abs_rad)?;
        Ok(())
    }

    /// Clamps each axis to ±limit. Returns the clamped tilt and whether it was changed.
    ///
    /// Safe outputs: a non-finite tilt, or an invalid limit (see [`validate`](Self::validate)),
    /// gives the level attitude [0, 0] (hover) and `true`, because NaN passes through
    /// `f64::clamp` and must not reach the motors.
    pub fn apply(&self, tilt: &Tilt) -> (Tilt, bool) {
        if !tilt.is_finite() || self.validate().is_err() {
            return (Tilt::default(), true);
        }
        let m = self.max_abs_rad;
        let clamped = Tilt::new(tilt.pitch.clamp(-m, m), tilt.roll.clamp(-m, m));
        (clamped, clamped != *tilt)
    }
}
