//! What an agent's attack monitors said over the run (`agent-<robot>.stats.json` → `monitors`).

use serde::{Deserialize, Serialize};

/// One monitor's alarms over the run (`agent-<robot>.stats.json` → `monitors.monitors[]`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MonitorRecord {
    /// The monitor's wire name (`nis`, `misses`, `gated`, `observability`, `sight`, `residual`).
    pub monitor: String,
    /// The neighbour it is about (sight, residual), by name.
    pub about: Option<String>,
    /// Ticks it was evaluated.
    pub evaluated: u64,
    /// Of those, ticks in alarm.
    pub alarm_ticks: u64,
    /// Its threshold (the last one used).
    pub threshold: Option<f64>,
    /// Its alarms, `[onset tick, clearing tick]`; an alarm still raised at the end has the last
    /// monitored tick + 1 as its end.
    pub intervals: Vec<[u64; 2]>,
}

/// An agent's monitors over the run (`agent-<robot>.stats.json` → `monitors`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MonitorStats {
    /// Ticks monitored (from the track's first fix on).
    pub ticks: u64,
    /// The first monitored tick.
    pub first_tick: Option<u64>,
    /// Inputs the monitors ignored as non-finite or unusable.
    pub ignored: u64,
    /// Neighbour-ticks left out of eq. ctrl_pr under `[defence]` (an accused neighbour).
    pub isolated: u64,
    /// Every monitor that was evaluated, in the order of the bank.
    pub monitors: Vec<MonitorRecord>,
}
