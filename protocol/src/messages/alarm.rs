//! `<robot>/alarm`: a monitor of one robot raised or cleared an alarm.
//!
//! Each agent runs monitors on its own perception (NIS, misses, gated-out boxes, the
//! observability ratio) and on its neighbours (what it sees of them against what they claim,
//! their reported trajectories against the consensus dynamics). An alarm is said twice: when its
//! statistic first crosses the threshold (`raised`) and when it falls back (`raised = false`,
//! with the same `since_tick`), so a listener holds every alarm's interval from two messages.

use serde::{Deserialize, Serialize};

use super::impl_message;
use crate::{Header, RobotId, Topic};

/// Which monitor spoke.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AlarmMonitor {
    /// Windowed χ² test on the NIS of accepted landmark measurements (`"nis"`).
    Nis,
    /// CUSUM on ticks without an accepted landmark measurement (`"misses"`).
    Misses,
    /// CUSUM on ticks with landmark boxes gated out (`"gated"`).
    Gated,
    /// The observability ratio (eq. obs_quality) below its band under the nominal miss rate
    /// (`"observability"`).
    Observability,
    /// A neighbour seen where it does not claim to be, or not seen where it claims to be
    /// (`"sight"`; `about` names it).
    Sight,
    /// A neighbour seen, check after check, farther from its claims than the estimates' stated
    /// accuracy allows: the window test of the sight check's d² (`"sight_window"`; `about`
    /// names it).
    SightWindow,
    /// A neighbour's reported trajectory inconsistent with the consensus dynamics
    /// (`"residual"`; `about` names it).
    Residual,
}

impl AlarmMonitor {
    /// The wire name (`"nis"`, `"misses"`, …), also the log's and report's.
    pub const fn name(self) -> &'static str {
        match self {
            AlarmMonitor::Nis => "nis",
            AlarmMonitor::Misses => "misses",
            AlarmMonitor::Gated => "gated",
            AlarmMonitor::Observability => "observability",
            AlarmMonitor::Sight => "sight",
            AlarmMonitor::SightWindow => "sight_window",
            AlarmMonitor::Residual => "residual",
        }
    }
}

/// An alarm's change (key `advswarm/<swarm>/<robot>/alarm`); the header's `robot` is the
/// monitoring robot and its tick the tick of the change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alarm {
    /// Common header.
    pub header: Header,
    /// The monitor.
    pub monitor: AlarmMonitor,
    /// The neighbour the alarm is about (sight and residual monitors); absent for the robot's
    /// own perception.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub about: Option<RobotId>,
    /// Raised (the statistic crossed the threshold at this tick) or cleared (it fell back).
    pub raised: bool,
    /// The tick the alarm was raised (equal to the header's tick on raising).
    pub since_tick: u64,
    /// The monitor's statistic at this tick (its units are the monitor's: a χ² sum, a CUSUM
    /// log-likelihood ratio, a ratio's standard score).
    pub statistic: f64,
    /// The threshold the statistic is compared with, set from the monitor's false-alarm rate.
    pub threshold: f64,
}

impl_message!(Alarm, Topic::Alarm);
