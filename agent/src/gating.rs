//! Gating and data association (paper eq. mahalanobis_dist).
//!
//! Every candidate p_o gets its own innovation covariance S_o = C_pos P_{k|k−1} C_posᵀ + R_pos(pr_o);
//! it is admitted when (p_o − p̂)ᵀ S_o⁻¹ (p_o − p̂) ≤ τ_p², and the admitted candidate with the
//! smallest distance is associated. No admitted candidate is a missed measurement (β_k = 1).
//! The reference code compares √d² with τ_p, which is the same test for τ_p ≥ 0.

use crate::filter::GaussianState;
use crate::linalg::ShiftedQuadratic;
use crate::localization::Candidate;
use crate::range::{Range, RangeError, count};
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// Gate parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GateConfig {
    /// τ_p of eq. mahalanobis_dist (2.4476 ≈ √χ²₂(0.95)).
    pub tau: f64,
    /// Boxes per frame beyond which the rest are counted as over capacity and not examined.
    pub max_candidates: usize,
    /// Which admitted candidate is associated: `"nearest"` (the smallest d², the paper's
    /// "take the minimum") or `"most_confident"` (the highest detector confidence inside the
    /// gate, the other reading of the reference code's loop; `advswarm reproduce --variant` measures both).
    pub association: Association,
}

impl Default for GateConfig {
    fn default() -> Self {
        Self { tau: 2.4476, max_candidates: 65_536, association: Association::Nearest }
    }
}

/// The association rule among the admitted candidates ([`GateConfig::association`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Association {
    /// Global nearest neighbour by Mahalanobis distance ([`NearestNeighbour`]).
    #[default]
    Nearest,
    /// The most confident admitted box ([`MostConfident`]).
    MostConfident,
}

/// A fresh associator of a rule, for one step: static dispatch, no allocation per frame.
#[derive(Debug, Clone, Copy)]
pub enum AnyAssociator {
    /// [`Association::Nearest`].
    Nearest(NearestNeighbour),
    /// [`Association::MostConfident`].
    MostConfident(MostConfident),
}

impl Association {
    /// A fresh associator of this rule.
    pub fn associator(self) -> AnyAssociator {
        match self {
            Self::Nearest => AnyAssociator::Nearest(NearestNeighbour::default()),
            Self::MostConfident => AnyAssociator::MostConfident(MostConfident::default()),
        }
    }
}

impl Associator for AnyAssociator {
    #[inline]
    fn offer(&mut self, c: Candidate, d2: f64, conf: f64) {
        match self {
            Self::Nearest(a) => a.offer(c, d2, conf),
            Self::MostConfident(a) => a.offer(c, d2, conf),
        }
    }

    fn chosen(&self) -> Option<(Candidate, f64)> {
        match self {
            Self::Nearest(a) => a.chosen(),
            Self::MostConfident(a) => a.chosen(),
        }
    }
}

/// Most boxes per frame a gate may be asked to examine (`max_candidates`).
pub const MAX_CANDIDATES: usize = 1 << 24;

impl GateConfig {
    /// τ_p in [0, 1000] (a gate of a thousand standard deviations admits everything already);
    /// `max_candidates` in [1, 2²⁴] (0 would examine no box at all).
    ///
    /// # Errors
    /// [`RangeError`] naming the field.
    pub fn validate(&self) -> Result<(), RangeError> {
        Range::closed(0.0, 1000.0).check("tau", self.tau)?;
        count("max_candidates", self.max_candidates, 1, MAX_CANDIDATES)?;
        Ok(())
    }
}

/// Measures how far a candidate is from the predicted position and decides admission.
pub trait Gate {
    /// Squared Mahalanobis distance d² of a candidate, `None` when it cannot be computed
    /// (S not positive definite, non-finite numbers).
    fn distance2(&self, c: &Candidate) -> Option<f64>;
    /// Whether a distance passes the gate.
    fn admits(&self, d2: f64) -> bool;
}

/// The Mahalanobis gate for one step, built from the predicted belief. S_o differs between
/// candidates only by the isotropic part of R_pos, so C P Cᵀ + R_const is decomposed once and
/// each candidate costs a handful of flops (see [`ShiftedQuadratic`]).
#[derive(Debug, Clone)]
pub struct MahalanobisGate {
    centre: Vector3<f64>,
    quadratic: ShiftedQuadratic,
    tau2: f64,
}

impl MahalanobisGate {
    /// Builds the gate around x̂_{k|k−1} with P_{k|k−1}'s position block plus R_const.
    pub fn new(prior: &GaussianState, r_const: &Matrix3<f64>, tau: f64) -> Self {
        let b = prior.p.fixed_view::<3, 3>(0, 0) + r_const;
        Self {
            centre: prior.x.fixed_rows::<3>(0).into_owned(),
            quadratic: ShiftedQuadratic::new(&b),
            tau2: tau * tau,
        }
    }
}

impl Gate for MahalanobisGate {
    #[inline]
    fn distance2(&self, c: &Candidate) -> Option<f64> {
        self.quadratic.eval(&(c.position - self.centre), c.r_iso)
    }

    #[inline]
    fn admits(&self, d2: f64) -> bool {
        d2 <= self.tau2
    }
}

/// Chooses one measurement among the admitted candidates, one offer at a time (no allocation).
pub trait Associator {
    /// Offers an admitted candidate with its distance and its box's confidence pr.
    fn offer(&mut self, c: Candidate, d2: f64, conf: f64);
    /// The association made so far.
    fn chosen(&self) -> Option<(Candidate, f64)>;
}

/// Global nearest neighbour: the smallest d² wins; ties go to the earlier box, so the choice
/// does not depend on anything but the input order.
#[derive(Debug, Clone, Copy, Default)]
pub struct NearestNeighbour {
    best: Option<(Candidate, f64)>,
}

impl Associator for NearestNeighbour {
    #[inline]
    fn offer(&mut self, c: Candidate, d2: f64, _conf: f64) {
        if self.best.is_none_or(|(_, b)| d2 < b) {
            self.best = Some((c, d2));
        }
    }

    fn chosen(&self) -> Option<(Candidate, f64)> {
        self.best
    }
}

/// The most confident admitted candidate; ties go to the smaller d², then to the earlier box.
/// A spurious box of the attack model carries min(1.1 pr, 0.99) and so wins whenever it is
/// admitted: the rule under which the spurious-box attack is strongest.
#[derive(Debug, Clone, Copy, Default)]
pub struct MostConfident {
    best: Option<(Candidate, f64, f64)>,
}

impl Associator for MostConfident {
    #[inline]
    fn offer(&mut self, c: Candidate, d2: f64, conf: f64) {
        // A NaN confidence never wins (the estimator screens those out before the gate).
        let better = match self.best {
            None => !conf.is_nan(),
            Some((_, best_d2, best_conf)) => {
                conf > best_conf || (conf == best_conf && d2 < best_d2)
            }
        };
        if better {
            self.best = Some((c, d2, conf));
        }
    }

    fn chosen(&self) -> Option<(Candidate, f64)> {
        self.best.map(|(c, d2, _)| (c, d2))
    }
}
