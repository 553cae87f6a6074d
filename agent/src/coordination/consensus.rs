//! The distributed consensus protocol of eq. ctrl_pr, in the x-y plane of the world frame W:
//!
//! u_i = −α Σ_j a_ij^σ(t) (p̃_i − p̃_j) − γ ṽ_i + v̇_ref,  p̃ = p − p*,  ṽ_i = v_i − v_ref.
//!
//! The paper's footnote to eq. ctrl_pr restricts the law to the 2-D positions in the x-y plane; the
//! altitude is held by a separate loop ([`super::altitude`]). The adjacency σ(t) changes per tick
//! (links break, the attacker may isolate a robot), so the neighbours are passed per call and
//! nothing about the graph is stored here.

use std::borrow::Borrow;

use nalgebra::{DMatrix, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::{CoordinationError, finite2};
use crate::range::Range;

/// Gains α (position coupling) and γ (velocity damping) of eq. ctrl_pr.
///
/// `Default` is the paper's Sec. IV: α = 0.72828, γ = 1.09242.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConsensusGains {
    /// α in eq. ctrl_pr (1/s²): weight of the formation error Σ a_ij (p̃_i − p̃_j).
    pub alpha: f64,
    /// γ in eq. ctrl_pr (1/s): weight of the velocity error ṽ_i.
    pub gamma: f64,
}

impl Default for ConsensusGains {
    fn default() -> Self {
        Self { alpha: 0.72828, gamma: 1.09242 }
    }
}

impl ConsensusGains {
    /// Both gains must be in [0, 1000] (the paper: "positive constants"; 0 is allowed so a test
    /// or an ablation can switch a term off). A negative gain would make the closed loop unstable;
    /// one above a thousand is a typo (the paper's are about 1).
    ///
    /// # Errors
    /// [`CoordinationError::Range`] naming `gains.alpha` or `gains.gamma`.
    pub fn validate(&self) -> Result<(), CoordinationError> {
        Range::closed(0.0, 1000.0).check("gains.alpha", self.alpha)?;
        Range::closed(0.0, 1000.0).check("gains.gamma", self.gamma)?;
        Ok(())
    }
}

/// One neighbour j of robot i at this tick, as robot i sees it (eq. ctrl_pr).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Neighbour {
    /// a_ij^σ(t): 1 when i and j communicate at this tick, 0 otherwise (the paper); any finite
    /// weight ≥ 0 is accepted for weighted graphs.
    pub weight: f64,
    /// p̂_j: the neighbour's position estimate (m, world x-y), received over the network.
    pub position: Vector2<f64>,
    /// p*_j: the neighbour's formation offset (m, world x-y), from the shared configuration.
    pub offset: Vector2<f64>,
}

impl Neighbour {
    /// A neighbour with weight a_ij, position estimate p̂_j and formation offset p*_j.
    pub fn new(weight: f64, position: Vector2<f64>, offset: Vector2<f64>) -> Self {
        Self { weight, position, offset }
    }
}

/// Robot i's own estimate, as the law needs it: position and *velocity error* ṽ_i = v_i − v_ref.
///
/// Two entry points, because the Kalman filter (eq. kalman_filter) may run on either state:
/// - [`from_relative_velocity`](Self::from_relative_velocity): the filter already estimates
///   v − v_ref (as in the paper's state x_i = col(p̃_i, ṽ_i) of eq. ol_sys__); pass it unchanged.
/// - [`from_absolute_velocity`](Self::from_absolute_velocity): the filter estimates v; ṽ is formed
///   here as v − v_ref(k).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OwnEstimate {
    /// p̂_i (m, world x-y).
    pub position: Vector2<f64>,
    /// ṽ_i = v_i − v_ref (m/s, world x-y).
    pub velocity_error: Vector2<f64>,
}

impl OwnEstimate {
    /// From a position and a velocity that is already relative to v_ref (ṽ_i).
    pub fn from_relative_velocity(position: Vector2<f64>, velocity_error: Vector2<f64>) -> Self {
        Self { position, velocity_error }
    }

    /// From a position, an absolute velocity v_i and the reference v_ref(k): ṽ_i = v_i − v_ref.
    pub fn from_absolute_velocity(
        position: Vector2<f64>,
        velocity: Vector2<f64>,
        v_ref: Vector2<f64>,
    ) -> Self {
        Self { position, velocity_error: velocity - v_ref }
    }

    /// From the 3-D filter state [p; ṽ] (the velocity already relative to v_ref): keeps x and y,
    /// since eq. ctrl_pr acts in the x-y plane (its footnote).
    pub fn from_state3(position: &Vector3<f64>, velocity_error: &Vector3<f64>) -> Self {
        Self { position: position.xy(), velocity_error: velocity_error.xy() }
    }
}

/// The consensus term U_i = Σ_j a_ij (p̃_i − p̃_j) of eq. ctrl_pr, with bookkeeping about which
/// neighbours contributed. Exposed on its own because the reference code's rc mapping
/// ([`super::tello_rc::reference_rc`]) is written in terms of U_i.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConsensusTerm {
    /// U_i (m·weight, world x-y).
    pub value: Vector2<f64>,
    /// Neighbours with a_ij > 0 whose data were finite and used.
    pub contributing: usize,
    /// Neighbours dropped because their weight was non-finite or negative, or their position or
    /// offset was non-finite. They are skipped so that one corrupted message cannot poison u_i;
    /// the count lets the caller log it.
    pub skipped: usize,
}

impl ConsensusTerm {
    /// Computes U_i = Σ_j a_ij ((p̂_i − p*_i) − (p̂_j − p*_j)) over `neighbours` (eq. ctrl_pr).
    ///
    /// A neighbour with a_ij = 0 is absent at this tick: it contributes nothing and is not counted
    /// as skipped, whatever its (possibly stale or NaN) data. Entries for robot i itself, if any,
    /// contribute (p̃_i − p̃_i) = 0 naturally.
    ///
    /// # Errors
    /// [`CoordinationError::NonFinite`] if the own position or own offset is non-finite (the law
    /// has no meaning then), or if the sum overflows.
    pub fn compute<I, N>(
        own_position: &Vector2<f64>,
        own_offset: &Vector2<f64>,
        neighbours: I,
    ) -> Result<Self, CoordinationError>
    where
        I: IntoIterator<Item = N>,
        N: Borrow<Neighbour>,
    {
        let p_tilde_i =
            finite2(own_position, "own position")? - finite2(own_offset, "own offset p*_i")?;
        let mut value = Vector2::zeros();
        let mut contributing = 0;
        let mut skipped = 0;
        for n in neighbours {
            let n = n.borrow();
            // Exact zero test on purpose: a_ij = 0 is the paper's "no link", not a small weight.
            if n.weight == 0.0 {
                continue;
            }
            if !n.weight.is_finite() || n.weight < 0.0 {
                skipped += 1;
                continue;
            }
            let p_tilde_j = n.position - n.offset;
            let contribution = n.weight * (p_tilde_i - p_tilde_j);
            // Checking the product covers NaN/inf in position or offset and overflow alike.
            if contribution.iter().all(|c| c.is_finite()) {
                value += contribution;
                contributing += 1;
            } else {
                skipped += 1;
            }
        }
        finite2(&value, "consensus term U_i (overflow)")?;
        Ok(Self { value, contributing, skipped })
    }
}

/// Result of eq. ctrl_pr for one robot and one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConsensusOutput {
    /// u_i = −α U_i − γ ṽ_i + v̇_ref: the desired horizontal acceleration (m/s², world x-y).
    pub u: Vector2<f64>,
    /// U_i = Σ_j a_ij (p̃_i − p̃_j), see [`ConsensusTerm`].
    pub consensus: Vector2<f64>,
    /// Neighbours that contributed to U_i.
    pub contributing: usize,
    /// Neighbours skipped because of non-finite or negative data (see [`ConsensusTerm::skipped`]).
    pub skipped: usize,
    /// With W-MSR, the values trimmed on x and on y (else zero).
    pub trimmed: [usize; 2],
}

/// The consensus controller of eq. ctrl_pr with validated gains; `Default` has the paper's gains
/// and no trimming.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ConsensusController {
    gains: ConsensusGains,
    /// W-MSR's f when the term is trimmed ([`super::resilient`]).
    resilient: Option<super::ResilientConfig>,
}

impl ConsensusController {
    /// A controller with the given gains (eq. ctrl_pr).
    ///
    /// # Errors
    /// Gains that fail [`ConsensusGains::validate`].
    pub fn new(gains: ConsensusGains) -> Result<Self, CoordinationError> {
        gains.validate()?;
        Ok(Self { gains, resilient: None })
    }

    /// The same controller with its consensus term trimmed as `resilient` says (W-MSR), or
    /// plain with `None`.
    ///
    /// # Errors
    /// A `resilient` that fails [`super::ResilientConfig::validate`].
    pub fn resilient(
        mut self,
        resilient: Option<super::ResilientConfig>,
    ) -> Result<Self, CoordinationError> {
        if let Some(r) = &resilient {
            r.validate()?;
        }
        self.resilient = resilient;
        Ok(self)
    }

    /// The gains in use.
    pub fn gains(&self) -> ConsensusGains {
        self.gains
    }

    /// u_i = −α Σ_j a_ij (p̃_i − p̃_j) − γ ṽ_i + v̇_ref (eq. ctrl_pr), in m/s², world x-y.
    ///
    /// `own_offset` is p*_i; `neighbours` are this tick's (a_ij, p̂_j, p*_j); `v_ref_rate` is v̇_ref
    /// from [`super::ReferenceVelocity::rate`]. Non-finite neighbours are skipped and counted
    /// ([`ConsensusOutput::skipped`]).
    ///
    /// # Errors
    /// [`CoordinationError::NonFinite`] for a non-finite own estimate, own offset or v̇_ref, or an
    /// overflowing result.
    pub fn control<I, N>(
        &self,
        own: &OwnEstimate,
        own_offset: &Vector2<f64>,
        neighbours: I,
        v_ref_rate: &Vector2<f64>,
    ) -> Result<ConsensusOutput, CoordinationError>
    where
        I: IntoIterator<Item = N>,
        N: Borrow<Neighbour>,
    {
        let v_tilde = finite2(&own.velocity_error, "own velocity error")?;
        let ff = finite2(v_ref_rate, "reference rate v_ref_dot")?;
        let (value, contributing, skipped, trimmed) = match &self.resilient {
            None => {
                let t = ConsensusTerm::compute(&own.position, own_offset, neighbours)?;
                (t.value, t.contributing, t.skipped, [0, 0])
            }
            Some(r) => {
                let t = super::trimmed_term(&own.position, own_offset, neighbours, r.f())?;
                (t.value, t.contributing, t.skipped, t.trimmed)
            }
        };
        let u = -self.gains.alpha * value - self.gains.gamma * v_tilde + ff;
        finite2(&u, "control u_i (overflow)")?;
        Ok(ConsensusOutput { u, consensus: value, contributing, skipped, trimmed })
    }
}

/// Builds robot `i`'s neighbour list from a full adjacency matrix A^σ(t) (row i gives a_ij), the
/// position estimates p̂_j and the formation offsets p*_j of all robots. Useful for the simulator
/// and for tests that close the loop over the whole team; the diagonal a_ii is ignored.
///
/// # Errors
/// [`CoordinationError::SizeMismatch`] when A is not square or its size differs from the number of
/// positions or offsets; [`CoordinationError::IndexOutOfRange`] when `i` is not a robot.
pub fn neighbours_from_adjacency(
    i: usize,
    adjacency: &DMatrix<f64>,
    positions: &[Vector2<f64>],
    offsets: &[Vector2<f64>],
) -> Result<Vec<Neighbour>, CoordinationError> {
    let n = adjacency.nrows();
    if adjacency.ncols() != n {
        return Err(CoordinationError::SizeMismatch {
            what: "adjacency columns",
            expected: n,
            got: adjacency.ncols(),
        });
    }
    if positions.len() != n {
        return Err(CoordinationError::SizeMismatch {
            what: "positions vs adjacency",
            expected: n,
            got: positions.len(),
        });
    }
    if offsets.len() != n {
        return Err(CoordinationError::SizeMismatch {
            what: "offsets vs adjacency",
            expected: n,
            got: offsets.len(),
        });
    }
    if i >= n {
        return Err(CoordinationError::IndexOutOfRange { index: i, n });
    }
    Ok((0..n)
        .filter(|&j| j != i)
        .map(|j| Neighbour::new(adjacency[(i, j)], positions[j], offsets[j]))
        .collect())
}
