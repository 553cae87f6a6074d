//! Why a candidate box did not become a measurement, counted per reason.
//!
//! Bad input is never fatal: every box that is not used is counted under exactly one reason.

use serde::{Deserialize, Serialize};

/// The reason a box was not used as a measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Rejection {
    /// A confidence or box coordinate is NaN or infinite, or the geometry gave no finite position.
    NonFinite,
    /// Class id outside the detector's class map.
    UnknownClass,
    /// A known class that is not the landmark (not an error; counted to show what was seen).
    OtherClass,
    /// Confidence outside [0, 1].
    ConfidenceOutOfRange,
    /// Width or height ≤ 0 (e.g. a degenerate spurious box with x2 ≤ x1).
    NonPositiveSize,
    /// Box centre outside the image.
    CentreOutsideImage,
    /// Localized, but beyond the Mahalanobis gate τ_p (eq. mahalanobis_dist), or no distance
    /// could be computed because S was not positive definite.
    GatedOut,
    /// Beyond the configured maximum number of candidates per frame.
    OverCapacity,
}

/// Counts of rejected boxes per reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rejections {
    /// See [`Rejection::NonFinite`].
    pub non_finite: u64,
    /// See [`Rejection::UnknownClass`].
    pub unknown_class: u64,
    /// See [`Rejection::OtherClass`].
    pub other_class: u64,
    /// See [`Rejection::ConfidenceOutOfRange`].
    pub confidence_out_of_range: u64,
    /// See [`Rejection::NonPositiveSize`].
    pub non_positive_size: u64,
    /// See [`Rejection::CentreOutsideImage`].
    pub centre_outside_image: u64,
    /// See [`Rejection::GatedOut`].
    pub gated_out: u64,
    /// See [`Rejection::OverCapacity`].
    pub over_capacity: u64,
}

impl Rejections {
    /// Counts one rejection.
    #[inline]
    pub fn count(&mut self, reason: Rejection) {
        self.count_n(reason, 1);
    }

    /// Counts `n` rejections of one reason.
    #[inline]
    pub fn count_n(&mut self, reason: Rejection, n: u64) {
        let slot = match reason {
            Rejection::NonFinite => &mut self.non_finite,
            Rejection::UnknownClass => &mut self.unknown_class,
            Rejection::OtherClass => &mut self.other_class,
            Rejection::ConfidenceOutOfRange => &mut self.confidence_out_of_range,
            Rejection::NonPositiveSize => &mut self.non_positive_size,
            Rejection::CentreOutsideImage => &mut self.centre_outside_image,
            Rejection::GatedOut => &mut self.gated_out,
            Rejection::OverCapacity => &mut self.over_capacity,
        };
        *slot = slot.saturating_add(n);
    }

    /// Total rejected boxes.
    pub fn total(&self) -> u64 {
        [
            self.non_finite,
            self.unknown_class,
            self.other_class,
            self.confidence_out_of_range,
            self.non_positive_size,
            self.centre_outside_image,
            self.gated_out,
            self.over_capacity,
        ]
        .iter()
        .fold(0u64, |a, b| a.saturating_add(*b))
    }

    /// Adds another set of counts into this one.
    pub fn add(&mut self, other: &Rejections) {
        self.count_n(Rejection::NonFinite, other.non_finite);
        self.count_n(Rejection::UnknownClass, other.unknown_class);
        self.count_n(Rejection::OtherClass, other.other_class);
        self.count_n(Rejection::ConfidenceOutOfRange, other.confidence_out_of_range);
        self.count_n(Rejection::NonPositiveSize, other.non_positive_size);
        self.count_n(Rejection::CentreOutsideImage, other.centre_outside_image);
        self.count_n(Rejection::GatedOut, other.gated_out);
        self.count_n(Rejection::OverCapacity, other.over_capacity);
    }
}
