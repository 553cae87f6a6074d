//! `clock`: the swarm's time base.

use serde::{Deserialize, Serialize};

use super::impl_message;
use crate::{Header, Topic};

/// How time advances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockMode {
    /// The world publishes tick k and waits for every command of k (`"lockstep"` on the wire).
    Lockstep,
    /// Wall clock, latest-value semantics (`"realtime"` on the wire).
    Realtime,
}

/// A clock tick (key `advswarm/<swarm>/clock`), published by `sim` (lockstep) or the launcher.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    /// Common header; `robot` is the first robot of the experiment (the simulator and the
    /// coordinator both write it; a receiver tells who sent a clock by the run, not by this).
    pub header: Header,
    /// Iteration k (same as `header.tick`).
    pub tick: u64,
    /// Time of tick k since the epoch, s.
    pub t_s: f64,
    /// Step T_s = t_k - t_{k-1}, s.
    pub dt_s: f64,
    /// Clock mode of the run.
    pub mode: ClockMode,
    /// Set on the last message of a run: every process stops.
    pub stop: bool,
    /// The `header.tick` of the `topology` message in force at this tick (the first tick of the
    /// current graph of σ(t)), so that a lockstep agent knows which graph tick k uses without
    /// waiting for a message at every tick. Absent: no topology is published.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub topology_tick: Option<u64>,
}

impl_message!(Clock, Topic::Clock);
