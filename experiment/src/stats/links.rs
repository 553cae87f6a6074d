//! What an agent's links did over the run (`agent-<robot>.stats.json` → `links`).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A silence in one neighbour's states longer than the timeout.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gap {
    /// The neighbour.
    pub robot: String,
    /// Run time of the tick at which its data came back, s.
    pub resumed_at_s: f64,
    /// How long no state arrived, s.
    pub duration_s: f64,
}

/// What the links did over the run (in `agent-<robot>.stats.json`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)] // a counter added later reads as 0 from an earlier run
pub struct LinkStats {
    /// Realtime: neighbour-ticks with a_ij > 0 whose data were too old (slow or cut link).
    pub slow: u64,
    /// Realtime: neighbour-ticks with a_ij > 0 whose liveliness token was gone.
    pub gone: u64,
    /// Neighbour-ticks with a_ij > 0 left out because the neighbour was not localized yet.
    pub unlocalized: u64,
    /// Realtime: ticks run before any topology arrived (no neighbours used).
    pub ticks_without_topology: u64,
    /// Graphs received (distinct first ticks).
    pub graphs_received: u64,
    /// Per neighbour: how often its token disappeared.
    pub left: BTreeMap<String, u64>,
    /// Per neighbour: how often its token came back after disappearing.
    pub returned: BTreeMap<String, u64>,
    /// Silences longer than the timeout, in order.
    pub gaps: Vec<Gap>,
}
