//! Resilient consensus: W-MSR (weighted mean-subsequence-reduced; LeBlanc, Zhang, Koutsoukos and
//! Sundaram 2013) applied to the consensus term of eq. ctrl_pr.
//!
//! Per axis of the x-y plane, robot i sorts its neighbours' values p̃_j = p̂_j − p*_j against its
//! own p̃_i: of those above its own it drops the f largest (all of them if fewer than f), of those
//! below the f smallest, and keeps the rest — values equal to its own always stay. U_i is then eq.
//! ctrl_pr's Σ_j a_ij (p̃_i − p̃_j) over what is kept. Up to f neighbours that lie, however they
//! lie, are then either trimmed or bracketed by honest values, so that they cannot pull robot i
//! outside its honest neighbours' range. The guarantee (the honest robots reach consensus with
//! up to f faulty robots anywhere, the F-total model) needs the graph in force to be
//! (f+1, f+1)-robust ([`super::robustness`](mod@super::robustness)); on a graph that is not, W-MSR still trims, and may
//! cut a robot off from the formation (two robots and f = 1: each trims the other).

use std::borrow::Borrow;

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use super::consensus::Neighbour;
use super::{CoordinationError, finite2};

/// The largest f accepted (a formation with more than 2·16 + 1 neighbours per robot is beyond
/// anything this project flies).
pub const MAX_F: usize = 16;

/// `[coordination] resilient`: how the consensus term resists lying neighbours.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "method", rename_all = "snake_case", deny_unknown_fields)]
pub enum ResilientConfig {
    /// W-MSR: per axis, the f largest values above one's own and the f smallest below are
    /// dropped (`{ method = "wmsr", f = 1 }`).
    Wmsr {
        /// How many lying neighbours to withstand.
        f: usize,
        /// Run it even where a graph of σ(t) is not (f + 1, f + 1)-robust, where W-MSR has no
        /// guarantee and may trim neighbours the formation needs (the run's report names the
        /// graphs that fail). Without it such a config is refused at load.
        #[serde(default)]
        unguaranteed: bool,
    },
}

impl ResilientConfig {
    /// The f of the method.
    pub fn f(&self) -> usize {
        match self {
            ResilientConfig::Wmsr { f, .. } => *f,
        }
    }

    /// Whether the config asks to run without the robustness guarantee.
    pub fn unguaranteed(&self) -> bool {
        match self {
            ResilientConfig::Wmsr { unguaranteed, .. } => *unguaranteed,
        }
    }

    /// f in [0, [`MAX_F`]].
    ///
    /// # Errors
    /// [`CoordinationError::Range`] naming `resilient.f`.
    pub fn validate(&self) -> Result<(), CoordinationError> {
        crate::range::count("resilient.f", self.f(), 0, MAX_F)?;
        Ok(())
    }
}

/// The trimmed consensus term and what was trimmed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrimmedTerm {
    /// U_i over the kept values, per axis (m·weight, world x-y).
    pub value: Vector2<f64>,
    /// Neighbours with a_ij > 0 and finite data (before trimming).
    pub contributing: usize,
    /// Neighbours dropped for non-finite or negative data, as [`super::ConsensusTerm::skipped`].
    pub skipped: usize,
    /// Values trimmed on x and on y.
    pub trimmed: [usize; 2],
}

/// W-MSR's U_i = Σ_{j kept} a_ij (p̃_i − p̃_j) per axis, keeping on each axis all but the `f`
/// largest values above p̃_i and the `f` smallest below it.
///
/// # Errors
/// [`CoordinationError::NonFinite`] for a non-finite own position or offset, or an overflow.
pub fn trimmed_term<I, N>(
    own_position: &Vector2<f64>,
    own_offset: &Vector2<f64>,
    neighbours: I,
    f: usize,
) -> Result<TrimmedTerm, CoordinationError>
where
    I: IntoIterator<Item = N>,
    N: Borrow<Neighbour>,
{
    let own = finite2(own_position, "own position")? - finite2(own_offset, "own offset p*_i")?;
    let mut skipped = 0;
    // (weight, p̃_j) of every usable neighbour.
    let mut usable: Vec<(f64, Vector2<f64>)> = Vec::new();
    for n in neighbours {
        let n = n.borrow();
        if n.weight == 0.0 {
            continue; // no link (eq. ctrl_pr's a_ij = 0), as in ConsensusTerm
        }
        let p = n.position - n.offset;
        if !n.weight.is_finite() || n.weight < 0.0 || !p.iter().all(|c| c.is_finite()) {
            skipped += 1;
            continue;
        }
        usable.push((n.weight, p));
    }
    let mut value = Vector2::zeros();
    let mut trimmed = [0; 2];
    let mut axis: Vec<(f64, f64)> = Vec::with_capacity(usable.len());
    for c in 0..2 {
        axis.clear();
        axis.extend(usable.iter().map(|(w, p)| (p[c], *w)));
        axis.sort_by(|a, b| a.0.total_cmp(&b.0));
        let below = axis.iter().take_while(|(v, _)| *v < own[c]).count();
        let above = axis.iter().rev().take_while(|(v, _)| *v > own[c]).count();
        let (drop_low, drop_high) = (below.min(f), above.min(f));
        trimmed[c] = drop_low + drop_high;
        let kept = &axis[drop_low..axis.len() - drop_high];
        value[c] = kept.iter().map(|(v, w)| w * (own[c] - v)).sum();
    }
    finite2(&value, "resilient consensus term U_i (overflow)")?;
    Ok(TrimmedTerm { value, contributing: usable.len(), skipped, trimmed })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::coordination::ConsensusTerm;

    fn n(x: f64, y: f64) -> Neighbour {
        Neighbour::new(1.0, Vector2::new(x, y), Vector2::zeros())
    }

    #[test]
    fn with_f_zero_it_is_eq_ctrl_pr() {
        let own = Vector2::new(0.3, -0.2);
        let off = Vector2::new(0.1, 0.0);
        let ns = [
            n(1.0, 2.0),
            n(-0.5, 0.1),
            Neighbour::new(0.5, Vector2::new(0.2, 0.2), Vector2::new(0.1, 0.0)),
        ];
        let plain = ConsensusTerm::compute(&own, &off, ns).unwrap();
        let w = trimmed_term(&own, &off, ns, 0).unwrap();
        assert!((plain.value - w.value).norm() < 1e-12, "{plain:?} {w:?}");
        assert_eq!((w.contributing, w.trimmed), (3, [0, 0]));
    }

    #[test]
    fn the_f_extremes_on_each_side_are_trimmed_by_hand() {
        // Own p̃ = (0, 0); x values −3, −1, 1, 2, 50 and y values 0, 0, 0, 0, −40.
        let ns = [n(-3.0, 0.0), n(-1.0, 0.0), n(1.0, 0.0), n(2.0, 0.0), n(50.0, -40.0)];
        let t = trimmed_term(&Vector2::zeros(), &Vector2::zeros(), ns, 1).unwrap();
        // x: drop −3 (lowest below) and 50 (highest above): U_x = (0 − −1) + (0 − 1) + (0 − 2).
        assert!((t.value.x - (1.0 - 1.0 - 2.0)).abs() < 1e-12, "{t:?}");
        // y: nothing above 0; below, only −40, dropped; the zeros equal one's own stay.
        assert!(t.value.y.abs() < 1e-12, "{t:?}");
        assert_eq!(t.trimmed, [2, 1]);
        assert_eq!(t.contributing, 5);
    }

    #[test]
    fn one_liar_among_three_honest_neighbours_moves_nothing_beyond_the_honest_range() {
        // Honest neighbours agree with us to within 0.1 m; one claims 100 m on both axes.
        let honest = [n(0.1, -0.1), n(-0.1, 0.1), n(0.05, 0.0)];
        let liar = n(100.0, 100.0);
        let own = Vector2::zeros();
        let clean = trimmed_term(&own, &own, honest, 1).unwrap();
        let attacked = trimmed_term(&own, &own, honest.iter().chain([&liar]), 1).unwrap();
        // The liar is the one trimmed above on both axes; the honest lowest below goes too.
        assert!(attacked.value.norm() <= 0.3, "{attacked:?}");
        let plain = ConsensusTerm::compute(&own, &own, honest.iter().chain([&liar])).unwrap();
        assert!(plain.value.norm() > 100.0, "without trimming the liar dominates: {plain:?}");
        assert!(clean.value.norm() <= 0.3);
    }

    #[test]
    fn bad_data_is_skipped_and_bad_config_refused() {
        let ns = [
            n(f64::NAN, 0.0),
            Neighbour::new(-1.0, Vector2::zeros(), Vector2::zeros()),
            n(1.0, 1.0),
        ];
        let t = trimmed_term(&Vector2::zeros(), &Vector2::zeros(), ns, 0).unwrap();
        assert_eq!((t.skipped, t.contributing), (2, 1));
        assert!(trimmed_term(&Vector2::new(f64::NAN, 0.0), &Vector2::zeros(), ns, 1).is_err());
        assert!(ResilientConfig::Wmsr { f: MAX_F + 1, unguaranteed: false }.validate().is_err());
        assert!(ResilientConfig::Wmsr { f: 1, unguaranteed: false }.validate().is_ok());
    }
}
