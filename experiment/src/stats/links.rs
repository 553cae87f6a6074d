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
    /// With `[network.links]`: what the medium did to the neighbours' messages to this robot.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub medium: Option<MediumStats>,
}

/// What the medium between robots (`[network.links]`) did to the messages one robot received,
/// per sending neighbour and in total.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MediumStats {
    /// Every neighbour together.
    pub total: MediumCounts,
    /// Per sending neighbour (by name).
    pub from: BTreeMap<String, MediumCounts>,
}

/// Messages over one or more links, by fate.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct MediumCounts {
    /// Messages the medium judged.
    pub offered: u64,
    /// Delivered (some later than they were sent).
    pub delivered: u64,
    /// Delivered with a delay of at least one tick.
    pub delayed: u64,
    /// Lost by the loss law.
    pub lost: u64,
    /// Dropped by the rate limit.
    pub rate_limited: u64,
    /// Dropped by the range law.
    pub out_of_range: u64,
    /// Cut by a fault of `[[faults]]` (a partition, an isolation).
    pub cut_by_fault: u64,
    /// Delivered behind a newer message of the same neighbour (reordered by jitter), so never
    /// used.
    pub overtaken: u64,
    /// Lockstep: ticks the neighbour's agent sent nothing, crashed or paused by `[[faults]]`.
    pub silent: u64,
}

impl MediumStats {
    /// Counts one message from `robot` with `f`.
    pub fn count(&mut self, robot: &str, f: impl Fn(&mut MediumCounts)) {
        f(&mut self.total);
        f(self.from.entry(robot.to_owned()).or_default());
    }
}
