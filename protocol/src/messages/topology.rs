//! `topology`: the communication graph σ(t).

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::impl_message;
use crate::{Header, RobotId, Topic};

/// Why a [`Topology`] is inconsistent.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum TopologyError {
    /// `adjacency` does not have `robots.len()²` entries.
    #[error("adjacency has {found} entries, {n} robots need {expected}")]
    AdjacencyLength {
        /// Number of robots.
        n: usize,
        /// Entries found.
        found: usize,
        /// n².
        expected: usize,
    },
    /// A robot appears twice in `robots`.
    #[error("robot {0} is listed twice")]
    DuplicateRobot(RobotId),
}

/// The weighted communication graph (key `advswarm/<swarm>/topology`). Validated on decode:
/// `adjacency.len() == robots.len()²` and no robot twice.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "TopologyWire")]
pub struct Topology {
    /// Common header; `robot` is the first robot of the experiment (as in the clock) and `tick`
    /// the first tick of this graph (the one `Clock::topology_tick` names).
    pub header: Header,
    /// The robots, in the order of the adjacency rows and columns.
    pub robots: Vec<RobotId>,
    /// a_ij, row-major n×n: `adjacency[i * n + j]` is the weight robot i gives robot j.
    pub adjacency: Vec<f64>,
}

/// The wire shape of [`Topology`] before validation.
#[derive(Deserialize)]
struct TopologyWire {
    header: Header,
    robots: Vec<RobotId>,
    adjacency: Vec<f64>,
}

impl TryFrom<TopologyWire> for Topology {
    type Error = TopologyError;
    fn try_from(w: TopologyWire) -> Result<Self, TopologyError> {
        Topology::new(w.header, w.robots, w.adjacency)
    }
}

impl Topology {
    /// A checked topology (see [`Topology::validate`]).
    pub fn new(
        header: Header,
        robots: Vec<RobotId>,
        adjacency: Vec<f64>,
    ) -> Result<Self, TopologyError> {
        let t = Topology { header, robots, adjacency };
        t.validate()?;
        Ok(t)
    }

    /// Checks `adjacency.len() == n²` and that no robot is listed twice.
    pub fn validate(&self) -> Result<(), TopologyError> {
        let n = self.robots.len();
        let expected = n.saturating_mul(n);
        if self.adjacency.len() != expected {
            return Err(TopologyError::AdjacencyLength {
                n,
                found: self.adjacency.len(),
                expected,
            });
        }
        for (i, r) in self.robots.iter().enumerate() {
            if self.robots[..i].contains(r) {
                return Err(TopologyError::DuplicateRobot(r.clone()));
            }
        }
        Ok(())
    }

    /// Number of robots n.
    pub fn len(&self) -> usize {
        self.robots.len()
    }

    /// Whether the graph has no robots.
    pub fn is_empty(&self) -> bool {
        self.robots.is_empty()
    }

    /// a_ij by index, `None` out of range.
    pub fn weight(&self, i: usize, j: usize) -> Option<f64> {
        let n = self.robots.len();
        if i < n && j < n { self.adjacency.get(i * n + j).copied() } else { None }
    }

    /// Index of a robot in `robots`.
    pub fn index_of(&self, robot: &RobotId) -> Option<usize> {
        self.robots.iter().position(|r| r == robot)
    }
}

impl_message!(Topology, Topic::Topology);
