//! `<robot>/telemetry`: what one agent iteration did, for metrics.

use serde::{Deserialize, Serialize};

use super::impl_message;
use crate::{Header, Topic};

/// Number of candidate boxes rejected, per reason. Absent reasons decode as 0.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(default)]
pub struct RejectCounts {
    /// A coordinate or the confidence is NaN or infinite.
    pub non_finite: u32,
    /// Width or height is zero or negative.
    pub non_positive_size: u32,
    /// Confidence outside [0, 1].
    pub confidence_out_of_range: u32,
    /// Box centre outside the image.
    pub centre_outside_image: u32,
    /// Class index not known to the detector.
    pub unknown_class: u32,
    /// A known class other than the landmark's.
    pub other_class: u32,
    /// Failed the Mahalanobis gate.
    pub gated_out: u32,
    /// Dropped because more candidates came than the estimator takes.
    pub over_capacity: u32,
}

impl RejectCounts {
    /// Sum over all reasons (saturating).
    pub fn total(&self) -> u32 {
        [
            self.non_finite,
            self.non_positive_size,
            self.confidence_out_of_range,
            self.centre_outside_image,
            self.unknown_class,
            self.other_class,
            self.gated_out,
            self.over_capacity,
        ]
        .into_iter()
        .fold(0u32, u32::saturating_add)
    }
}

/// Stage durations of one iteration, microseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    /// Perception (detector or pass-through), µs.
    pub perception: f64,
    /// Estimation (localization, gating, Kalman filter), µs.
    pub estimation: f64,
    /// Coordination (consensus law), µs.
    pub coordination: f64,
    /// The whole iteration, µs.
    pub total: f64,
}

/// Per-iteration telemetry of one agent (key `advswarm/<swarm>/<robot>/telemetry`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Telemetry {
    /// Common header.
    pub header: Header,
    /// Candidate boxes seen this iteration.
    pub candidates: u32,
    /// Index (in the detections message) of the accepted box, if any.
    pub accepted: Option<u32>,
    /// Rejected candidates per reason.
    #[serde(default)]
    pub rejected: RejectCounts,
    /// Normalised innovation squared of the accepted measurement, if any.
    pub nis: Option<f64>,
    /// Spectral norm ‖P_k‖₂ of the covariance after the update (the paper's metric).
    pub p_norm2: f64,
    /// Whether P_k was positive definite after the update.
    pub positive_definite: bool,
    /// Stage timings, µs.
    pub timings_us: Timings,
}

impl_message!(Telemetry, Topic::Telemetry);
