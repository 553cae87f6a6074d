//! Multi-robot consensus-based coordination (paper Sec. II-E, label `sec:coordination`).
//!
//! The chain for one robot and one tick k:
//! 1. [`reference`](mod@reference): the shared reference velocity v_ref(k) and its rate v̇_ref (paper Sec. IV).
//! 2. [`consensus`]: the distributed protocol of eq. ctrl_pr, u_i = −α Σ_j a_ij (p̃_i − p̃_j) − γ ṽ_i + v̇_ref,
//!    in the x-y plane of the world frame W (FLU).
//! 3. [`tilt`]: the desired pitch/roll deviations [Δθ, Δφ] = (1/g) R(ψ)⁻¹ u (eq. ol_sys__), with the
//!    paper's typo in R(ψ) corrected (see [`tilt::yaw_matrix`]).
//! 4. [`altitude`]: the separate altitude loop (the paper's footnote to eq. ctrl_pr: robots coordinate
//!    at the same altitude through "other control approaches").
//! 5. [`tello_rc`]: the final step to the Tello SDK `rc a b c d` percentages, shared by the paper path
//!    (tilt from eq. ol_sys__) and the reference-code path (TelloSwarm's direct formula).
//!
//! Everything here is pure arithmetic on `f64` in SI units; degrees and percent appear only in
//! [`tello_rc`]. Bad input never panics and never yields NaN: it gives a [`CoordinationError`] or a
//! documented safe output (zero command plus a flag).

pub mod altitude;
pub mod consensus;
pub mod reference;
pub mod resilient;
pub mod robustness;
pub mod tello_rc;
pub mod tilt;

pub use altitude::{AltitudeOutput, AltitudePid, AltitudePidConfig, AltitudeStatus};
pub use consensus::{
    ConsensusController, ConsensusGains, ConsensusOutput, ConsensusTerm, Neighbour, OwnEstimate,
    neighbours_from_adjacency,
};
pub use reference::ReferenceVelocity;
pub use resilient::{ResilientConfig, TrimmedTerm, trimmed_term};
pub use robustness::{Robustness, robustness};
pub use tello_rc::{RcCommand, RcFlags, RcOutput, TelloRcConfig, reference_rc, to_rc_percent};
pub use tilt::{
    GRAVITY, Tilt, TiltSaturation, acceleration_from_tilt, tilt_from_acceleration, yaw_matrix,
};

use crate::range::RangeError;
use thiserror::Error;

/// Errors of the coordination layer. Every one of them names the offending input, so the caller
/// (the node runtime) can log it and fall back to a safe command (hover: zero tilt, zero vertical
/// speed) for this tick instead of flying on a corrupted value.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CoordinationError {
    /// An input that the law cannot do without (own estimate, own offset, a gain, v̇_ref, yaw,
    /// a sample time) is NaN or infinite.
    #[error("non-finite input: {what}")]
    NonFinite {
        /// Which input.
        what: &'static str,
    },
    /// A sample time T_s that must be positive is zero or negative.
    #[error("sample time must be > 0 s, got {value}")]
    NonPositiveSampleTime {
        /// The rejected T_s in seconds.
        value: f64,
    },
    /// A configuration value is outside its range (a negative gain, P = 0, a tilt limit of
    /// 90°): the field below `[coordination]` (`saturation.max_abs_rad`), the range, the value.
    #[error(transparent)]
    Range(#[from] RangeError),
    /// Adjacency matrix, position list and offset list disagree in size, or the matrix is not square.
    #[error("size mismatch: {what} (expected {expected}, got {got})")]
    SizeMismatch {
        /// Which size.
        what: &'static str,
        /// The size implied by the other inputs.
        expected: usize,
        /// The size found.
        got: usize,
    },
    /// The robot index is not a row of the adjacency matrix.
    #[error("robot index {index} out of range for {n} robots")]
    IndexOutOfRange {
        /// The requested robot index.
        index: usize,
        /// Number of robots.
        n: usize,
    },
}

/// Checks that `x` is finite, naming it in the error otherwise.
pub(crate) fn finite(x: f64, what: &'static str) -> Result<f64, CoordinationError> {
    if x.is_finite() { Ok(x) } else { Err(CoordinationError::NonFinite { what }) }
}

/// Checks that both components of a 2-vector are finite.
pub(crate) fn finite2(
    v: &nalgebra::Vector2<f64>,
    what: &'static str,
) -> Result<nalgebra::Vector2<f64>, CoordinationError> {
    if v.iter().all(|c| c.is_finite()) {
        Ok(*v)
    } else {
        Err(CoordinationError::NonFinite { what })
    }
}
