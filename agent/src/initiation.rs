//! Track initiation (one role, as Stone Soup's initiators; beside the predictor, updater and
//! gate of [`crate::filter`] and [`crate::gating`]): where the filter's first belief comes from
//! ([`TrackInit`], `[estimator] init`), and when a robot's track counts as started, so that its
//! estimate may steer the robot and its neighbours may trust it ([`TrackStart`]).
//!
//! Where the first belief comes from. The paper states x̂₀ and P₀ and runs the filter from
//! k = 0; the reference code does the same with P₀ = diag(I, 0.05 I). That is
//! [`TrackInit::Prior`], the default. A robot that starts metres from the landmark then sees its
//! first boxes fall outside the gate of that prior, and P grows for about ten ticks before the
//! first fix (`advswarm reproduce --variant` measures what this does to the paper's sup ‖P‖₂). Under
//! [`TrackInit::FirstDetection`] the filter does not run until a landmark box passes the
//! localizer's validity checks (no gate: there is no belief to gate against yet); that box sets
//! the position, with the box's own R_pos(pr) as its covariance, the velocity keeps the prior's,
//! and the filter runs from that frame on.
//!
//! When the track counts as started. Whichever the first belief, the robot has no position
//! before its first fix (under the prior, x̂₀ = 0 is metres from the truth when a robot starts
//! away from the landmark). Under [`TrackStart::HoldUntilFix`] the track is tentative
//! until the first position is associated: the robot hovers and its state says it is not
//! localized yet, so that its neighbours leave it out. Under [`TrackStart::Prior`] the track is
//! confirmed from the first tick (the paper's text, which flies on x̂₀ from k = 0).

use crate::filter::GaussianState;
use crate::localization::Candidate;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// `[estimator] init`: where the filter's first belief comes from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackInit {
    /// The configured prior (x̂₀, P₀) from k = 0: the paper's text and the reference code.
    #[default]
    Prior,
    /// The first valid landmark box sets the position, with P from that box's R_pos(pr).
    FirstDetection,
}

/// The box a first detection starts the track from: the most confident of the frame's valid
/// candidates (`(candidate, pr)` pairs), the earliest on a tie.
pub fn first_fix(
    candidates: impl IntoIterator<Item = (Candidate, f64)>,
) -> Option<(Candidate, f64)> {
    candidates.into_iter().fold(None, |best, (c, conf)| match best {
        Some((_, b)) if b >= conf => best,
        _ => Some((c, conf)),
    })
}

/// The belief a first detection starts the filter from: x̂ = [p_o; v̂₀], P = blockdiag(R_pos,
/// P₀,vv) (the prior's velocity block; the cross terms are zero, as the box says nothing of
/// the velocity).
pub fn from_detection(
    prior: &GaussianState,
    position: &Vector3<f64>,
    r_pos: &Matrix3<f64>,
) -> GaussianState {
    let mut state = *prior;
    state.x.fixed_rows_mut::<3>(0).copy_from(position);
    state.p.fixed_view_mut::<3, 3>(0, 0).copy_from(r_pos);
    state.p.fixed_view_mut::<3, 3>(0, 3).fill(0.0);
    state.p.fixed_view_mut::<3, 3>(3, 0).fill(0.0);
    state
}

/// When a track counts as started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackStart {
    /// Confirmed at once: the prior x̂₀, P₀ steers from tick 0.
    Prior,
    /// Tentative until the first associated position; hover meanwhile (the default).
    #[default]
    HoldUntilFix,
}

/// One robot's track initiator.
#[derive(Debug, Clone)]
pub struct Initiator {
    rule: TrackStart,
    /// Whether a position has ever been associated: before that x̂ is still x̂₀.
    fixed: bool,
}

impl Initiator {
    /// A fresh initiator under `rule`.
    pub fn new(rule: TrackStart) -> Self {
        Self { rule, fixed: false }
    }

    /// Takes one estimator step into account: whether it associated a box (a fix confirms a
    /// held track for good).
    pub fn observe(&mut self, associated: bool) {
        self.fixed |= associated;
    }

    /// Whether the estimate may steer the robot (eq. ctrl_pr) at this tick.
    pub fn confirmed(&self) -> bool {
        match self.rule {
            TrackStart::Prior => true,
            TrackStart::HoldUntilFix => self.fixed,
        }
    }

    /// What the robot's state message says of its localization: `Some(fixed)` when neighbours
    /// must wait for the fix, `None` when the rule never holds a track back.
    pub fn claim(&self) -> Option<bool> {
        match self.rule {
            TrackStart::Prior => None,
            TrackStart::HoldUntilFix => Some(self.fixed),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_track_is_confirmed_by_its_first_fix_and_stays_so() {
        let mut i = Initiator::new(TrackStart::HoldUntilFix);
        assert!(!i.confirmed());
        assert_eq!(i.claim(), Some(false));
        i.observe(false);
        assert!(!i.confirmed(), "a missed measurement does not start the track");
        i.observe(true);
        i.observe(false);
        assert!(i.confirmed(), "a later miss does not undo the fix");
        assert_eq!(i.claim(), Some(true));
    }

    #[test]
    fn a_prior_track_steers_from_the_start_and_claims_nothing() {
        let mut i = Initiator::new(TrackStart::Prior);
        assert!(i.confirmed());
        i.observe(false);
        assert!(i.confirmed());
        assert_eq!(i.claim(), None);
    }
}
