//! `[experiment]`: what a run is called, how long it lasts, its seed and how its clock ticks.

use serde::{Deserialize, Serialize};

/// How time advances (DESIGN.md, "Clock modes").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockKind {
    /// Every stage processes tick k exactly once; bit-identical for a seed.
    Lockstep,
    /// Wall clock at `rate_hz`, latest-value semantics.
    Realtime,
}

impl ClockKind {
    /// The name used in configs and reports.
    pub fn as_str(self) -> &'static str {
        match self {
            ClockKind::Lockstep => "lockstep",
            ClockKind::Realtime => "realtime",
        }
    }
}

/// `[experiment]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSection {
    /// Short name, used for the output directory and the report title.
    pub name: String,
    /// One line saying what the experiment is.
    #[serde(default)]
    pub description: String,
    /// Zenoh key prefix segment: `advswarm/<swarm>/…`.
    #[serde(default = "default_swarm")]
    pub swarm: String,
    /// Number of ticks K, 1 to 10⁸.
    pub ticks: u64,
    /// Seed of every random draw of the run (world noise, later the attacker).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// `lockstep` or `realtime`.
    #[serde(default = "default_clock")]
    pub clock: ClockKind,
    /// Lockstep tick length T_s, s, in (0, 86400] (the paper's loop averaged 35 ms).
    #[serde(default = "default_dt")]
    pub dt_s: f64,
    /// Lockstep: draw each tick's T_s from this law instead of `dt_s` (seeded by the run's seed;
    /// `dt_s` stays the T_s of tick 0 and of the stop tick). Absent (default) = every tick `dt_s`.
    /// Lockstep only, at most [`MAX_JITTERED_TICKS`](super::clock::MAX_JITTERED_TICKS) ticks.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt_jitter: Option<super::clock::TickJitter>,
    /// Realtime tick rate, Hz, in [0.001, 10 000].
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Formation RMS only over t ≥ this, s, in [0, a year] (the paper: 10 s).
    #[serde(default = "default_rms_from")]
    pub rms_from_s: f64,
    /// The most of the plan's ticks a robot may miss (not log) before the run is "degraded",
    /// in [0, 1] (default 0.01). Ticks a `[[faults]]` entry silences are the plan's, not missed.
    #[serde(default = "default_max_missed")]
    pub max_missed_fraction: f64,
}

impl ExperimentSection {
    /// The length of one tick, s: `dt_s` in lockstep, 1 / `rate_hz` in realtime.
    pub fn tick_s(&self) -> f64 {
        match self.clock {
            ClockKind::Lockstep => self.dt_s,
            ClockKind::Realtime => 1.0 / self.rate_hz,
        }
    }
}

fn default_swarm() -> String {
    "lab".into()
}
/// Also the default seed of `[topology.random]`.
pub(super) fn default_seed() -> u64 {
    1
}
fn default_clock() -> ClockKind {
    ClockKind::Lockstep
}
fn default_dt() -> f64 {
    0.035
}
fn default_rate() -> f64 {
    50.0
}
fn default_rms_from() -> f64 {
    10.0
}
fn default_max_missed() -> f64 {
    0.01
}
