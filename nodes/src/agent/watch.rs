//! The agent's attack monitors (`[monitor]`, `advswarm_agent::monitor`): each processed tick's
//! estimator step, its boxes and the neighbours' claims go through the bank; an alarm raised or
//! cleared is said on `<robot>/alarm`, the alarms in force fill the log's `alarms` column, and
//! every alarm's interval goes into the agent's stats, from which the report and
//! `compare-defences` count detections and false alarms. With `[defence]` a neighbour the sight
//! check accuses leaves eq. ctrl_pr until `hold_s` after its alarm clears.
//!
//! The monitors watch a running track: until the estimator has its first fix (under
//! `init = "first_detection"`) there is nothing to test, and the ticks before count as neither
//! misses nor checks.

use advswarm_agent::camera::PinholeCamera;
use advswarm_agent::localization::BoxObservation;
use advswarm_agent::monitor::residual::Reported;
use advswarm_agent::monitor::sight::{Claim, SightInput};
use advswarm_agent::monitor::{MonitorKind, Monitors, Reading, TickObservation};
use advswarm_agent::pipeline::{NeighbourState, TickReport};
use advswarm_experiment::Experiment;
use advswarm_experiment::stats::{MonitorRecord, MonitorStats};
use advswarm_protocol::{AlarmMonitor, State};
use anyhow::Context;
use nalgebra::{Matrix3, UnitQuaternion, Vector2, Vector3};
use std::collections::BTreeMap;

/// An alarm raised or cleared at a tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Change {
    /// The monitor.
    pub kind: MonitorKind,
    /// Raised (true) or cleared.
    pub raised: bool,
    /// Its onset tick.
    pub since: u64,
    /// Its statistic at the change.
    pub statistic: f64,
    /// Its threshold.
    pub threshold: f64,
}

/// The wire monitor and the neighbour index of a bank's kind.
pub fn wire(kind: MonitorKind) -> (AlarmMonitor, Option<usize>) {
    match kind {
        MonitorKind::Nis => (AlarmMonitor::Nis, None),
        MonitorKind::Misses => (AlarmMonitor::Misses, None),
        MonitorKind::Gated => (AlarmMonitor::Gated, None),
        MonitorKind::Observability => (AlarmMonitor::Observability, None),
        MonitorKind::Sight { neighbour } => (AlarmMonitor::Sight, Some(neighbour)),
        MonitorKind::SightWindow { neighbour } => (AlarmMonitor::SightWindow, Some(neighbour)),
        MonitorKind::Residual { neighbour } => (AlarmMonitor::Residual, Some(neighbour)),
    }
}

/// A neighbour's state as the monitors use it: its claim (p̂_j − p_r and P_j,pos; none while it
/// is on its prior) and whom its own sight check accuses.
#[derive(Debug, Clone, Default)]
struct Heard {
    claim: Option<Claim>,
    accuses: Vec<usize>,
    /// For the residual observer (none while on the prior).
    reported: Option<Reported>,
}

/// The team indices a state's `accuses` names: unknown names and the sender itself left out,
/// each robot once — a state that names a robot twice is still one accuser, so one liar cannot
/// make a quorum alone.
fn accused_by(names: &[String], from: usize, accuses: &[advswarm_protocol::RobotId]) -> Vec<usize> {
    let mut out: Vec<usize> = accuses
        .iter()
        .filter_map(|r| names.iter().position(|n| n == r.as_str()))
        .filter(|&j| j != from)
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}

/// The neighbours' states a tick's monitors use: their claims, how many of them accuse each
/// robot (by index), and the states new to the residual observer.
struct Neighbours {
    claims: Vec<Claim>,
    accusers: Vec<usize>,
    reported: Vec<Reported>,
}

/// One agent's monitors.
pub struct Watch {
    monitors: Monitors,
    camera: PinholeCamera,
    names: Vec<String>,
    /// What each robot's states said, by robot index and tick.
    heard: Vec<BTreeMap<u64, Heard>>,
    /// Per robot, the tick of its last state given to the residual observer.
    fed: Vec<Option<u64>>,
    lockstep: bool,
    last_t: Option<f64>,
    /// Alarms in force after the last tick: kind → onset.
    active: BTreeMap<MonitorKind, u64>,
    /// Per kind: its alarm intervals so far.
    intervals: BTreeMap<MonitorKind, Vec<[u64; 2]>>,
    thresholds: BTreeMap<MonitorKind, f64>,
    /// `[defence]`: hold after clearing, s, and the accusers that leave a robot out; per
    /// robot, the time until which it is left out.
    defence: Option<(f64, usize)>,
    isolated_until: Vec<Option<f64>>,
    me: usize,
    first_tick: Option<u64>,
    last_tick: Option<u64>,
    ticks: u64,
    isolated: u64,
}

impl Watch {
    /// The monitors of robot `index` of `exp`.
    pub fn new(exp: &Experiment, index: usize) -> anyhow::Result<Self> {
        let n = exp.robots.len();
        anyhow::ensure!(index < n, "robot index {index} outside the team of {n}");
        Ok(Self {
            monitors: Monitors::new(&exp.monitor.for_perception(exp.perception.uses_detector()))
                .context("monitor")?,
            camera: PinholeCamera::new(&exp.estimator.camera).context("estimator.camera")?,
            names: exp.robots.iter().map(|r| r.name.clone()).collect(),
            heard: (0..n).map(|_| BTreeMap::new()).collect(),
            fed: vec![None; n],
            lockstep: exp.experiment.clock == advswarm_experiment::ClockKind::Lockstep,
            last_t: None,
            active: BTreeMap::new(),
            intervals: BTreeMap::new(),
            thresholds: BTreeMap::new(),
            defence: exp.defence.filter(|d| d.isolate).map(|d| (d.hold_s, d.quorum)),
            isolated_until: vec![None; n],
            me: index,
            first_tick: None,
            last_tick: None,
            ticks: 0,
            isolated: 0,
        })
    }

    /// A neighbour's state: its claim and accusations, kept for the tick that uses them
    /// (lockstep: the next, so that a tick's outcome does not depend on arrival order;
    /// realtime: the newest). A neighbour still on its prior claims nothing.
    pub fn on_state(&mut self, from: usize, state: &State) {
        let Some(heard) = self.heard.get_mut(from) else { return };
        let claim = (state.localized != Some(false)).then(|| {
            let c = &state.covariance.0;
            Claim {
                neighbour: from,
                position: Vector3::from(state.position),
                cov: Matrix3::from_fn(|i, j| c[i * 6 + j]),
            }
        });
        let accuses = accused_by(&self.names, from, &state.accuses);
        let reported = claim.map(|c| Reported {
            neighbour: from,
            t: state.header.stamp_ns as f64 * 1e-9,
            position: c.position.xy(),
            velocity: Vector2::new(state.velocity[0], state.velocity[1]),
        });
        if !self.lockstep {
            heard.clear();
        }
        heard.insert(state.header.tick, Heard { claim, accuses, reported });
    }

    /// Whether robot `j` is left out of eq. ctrl_pr at time `t` (`[defence]`).
    pub fn isolated(&self, j: usize, t: f64) -> bool {
        self.isolated_until.get(j).copied().flatten().is_some_and(|until| t <= until)
    }

    /// The neighbours of a tick at time `t` without those `[defence]` leaves out (counted);
    /// `None` when it leaves out none.
    pub fn trusted(
        &mut self,
        neighbours: &[NeighbourState],
        t: f64,
    ) -> Option<Vec<NeighbourState>> {
        if !neighbours.iter().any(|n| self.isolated(n.index, t)) {
            return None;
        }
        let kept: Vec<NeighbourState> =
            neighbours.iter().filter(|n| !self.isolated(n.index, t)).copied().collect();
        self.isolated += (neighbours.len() - kept.len()) as u64;
        Some(kept)
    }

    /// Tick k's report (with its boxes in the calibrated camera's pixels and the VIO attitude
    /// R_WB at the frame) through the monitors; the alarms raised or cleared.
    pub fn tick(
        &mut self,
        report: &TickReport,
        boxes: &[BoxObservation],
        attitude: &UnitQuaternion<f64>,
    ) -> Vec<Change> {
        let k = report.k;
        if report.localized == Some(false) {
            return Vec::new();
        }
        let dt = self.last_t.map_or(0.0, |t0| (report.t - t0).max(0.0));
        self.last_t = Some(report.t);
        let Neighbours { claims, accusers, reported } = self.neighbours_for(k);
        let state = &report.step.state;
        let sight = SightInput {
            camera: &self.camera,
            r_wc: self.camera.r_wc(attitude),
            boxes,
            own_position: state.x.fixed_rows::<3>(0).into_owned(),
            own_cov: state.p.fixed_view::<3, 3>(0, 0).into_owned(),
            claims: &claims,
        };
        let obs = TickObservation {
            nis: report.step.nis,
            measured: report.accepted(),
            any_gated: report.step.rejections.gated_out > 0,
            dt,
            sight: Some(sight),
            reported: &reported,
        };
        let readings = self.monitors.step(k, &obs);
        if tracing::enabled!(tracing::Level::TRACE)
            && let Some(check) = self.monitors.last_sight()
        {
            for c in &check.claims {
                tracing::trace!(tick = k, neighbour = c.neighbour, outcome = ?c.outcome, d2 = ?c.d2, "sight");
            }
        }
        self.first_tick.get_or_insert(k);
        self.last_tick = Some(k);
        self.ticks += 1;
        let changes = self.alarm_changes(k, &readings);
        if let Some((hold, quorum)) = self.defence {
            // Accused by this robot's own sight, or by `quorum` others: with at most quorum − 1
            // liars, at least one accuser is honest.
            let own = self.accused();
            for (j, until) in self.isolated_until.iter_mut().enumerate() {
                if j != self.me && (own.contains(&j) || accusers[j] >= quorum) {
                    *until = Some(report.t + hold);
                }
            }
        }
        changes
    }

    /// What the neighbours' states for tick k say: the states of the tick before (lockstep)
    /// or the newest (realtime), older ones pruned; each state goes to the residual observer
    /// once.
    fn neighbours_for(&mut self, k: u64) -> Neighbours {
        let n = self.heard.len();
        let (mut claims, mut accusers, mut reported) = (Vec::new(), vec![0usize; n], Vec::new());
        for (j, by_tick) in self.heard.iter_mut().enumerate() {
            let wanted = if self.lockstep {
                k.checked_sub(1).and_then(|prev| by_tick.get_key_value(&prev))
            } else {
                by_tick.iter().next_back()
            };
            if let Some((&tick, h)) = wanted {
                claims.extend(h.claim);
                for &a in &h.accuses {
                    accusers[a] += 1;
                }
                // Each state once: realtime holds the newest over several ticks.
                if self.fed[j].is_none_or(|last| tick > last) {
                    self.fed[j] = Some(tick);
                    reported.extend(h.reported);
                }
            }
            if self.lockstep {
                *by_tick = by_tick.split_off(&k.saturating_sub(1));
            }
        }
        Neighbours { claims, accusers, reported }
    }

    /// Tick k's readings against the alarms in force: each alarm raised or cleared (a cleared
    /// one's interval kept for the stats), with every monitor's threshold noted.
    fn alarm_changes(&mut self, k: u64, readings: &[Reading]) -> Vec<Change> {
        let mut changes = Vec::new();
        for r in readings {
            self.thresholds.insert(r.kind, r.threshold);
            match (r.alarm, self.active.get(&r.kind).copied()) {
                (true, None) => {
                    self.active.insert(r.kind, k);
                    changes.push(Change {
                        kind: r.kind,
                        raised: true,
                        since: k,
                        statistic: r.statistic,
                        threshold: r.threshold,
                    });
                }
                (false, Some(since)) => {
                    self.active.remove(&r.kind);
                    self.intervals.entry(r.kind).or_default().push([since, k]);
                    changes.push(Change {
                        kind: r.kind,
                        raised: false,
                        since,
                        statistic: r.statistic,
                        threshold: r.threshold,
                    });
                }
                _ => {}
            }
        }
        changes
    }

    /// The robots this robot's sight check accuses now (its sight alarms in force: the failed
    /// checks' CUSUM or the window of d²), each once.
    pub fn accused(&self) -> Vec<usize> {
        let mut out: Vec<usize> = self
            .active
            .keys()
            .filter_map(|kind| match kind {
                MonitorKind::Sight { neighbour } | MonitorKind::SightWindow { neighbour } => {
                    Some(*neighbour)
                }
                _ => None,
            })
            .collect();
        out.sort_unstable();
        out.dedup();
        out
    }

    /// The alarms in force, for the log: `misses`, `gated`, `sight:r2`, … (empty when none).
    pub fn labels(&self) -> Vec<String> {
        self.active
            .keys()
            .map(|kind| {
                let (monitor, about) = wire(*kind);
                match about {
                    Some(j) => {
                        let name = self.names.get(j).map_or("?", String::as_str);
                        format!("{}:{name}", monitor.name())
                    }
                    None => monitor.name().to_owned(),
                }
            })
            .collect()
    }

    /// The name of robot `j` (for an alarm's `about`).
    pub fn name(&self, j: usize) -> Option<&str> {
        self.names.get(j).map(String::as_str)
    }

    /// The run's monitoring, for the stats file; alarms still raised end after the last tick.
    pub fn stats(&self) -> MonitorStats {
        let end = self.last_tick.map_or(0, |k| k + 1);
        let monitors = self
            .monitors
            .all_counts()
            .map(|(kind, counts)| {
                let (monitor, about) = wire(kind);
                let mut intervals = self.intervals.get(&kind).cloned().unwrap_or_default();
                if let Some(since) = self.active.get(&kind) {
                    intervals.push([*since, end]);
                }
                MonitorRecord {
                    monitor: monitor.name().to_owned(),
                    about: about.and_then(|j| self.name(j)).map(str::to_owned),
                    evaluated: counts.evaluated,
                    alarm_ticks: counts.alarm_ticks,
                    threshold: self.thresholds.get(&kind).copied(),
                    intervals,
                }
            })
            .collect();
        MonitorStats {
            ticks: self.ticks,
            first_tick: self.first_tick,
            ignored: self.monitors.ignored(),
            isolated: self.isolated,
            monitors,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::accused_by;
    use advswarm_protocol::RobotId;

    #[test]
    fn an_accusation_counts_each_robot_once_and_never_the_sender_or_a_stranger() {
        let names: Vec<String> = ["r1", "r2", "r3"].map(String::from).to_vec();
        let ids = |v: &[&str]| v.iter().map(|s| RobotId::new(*s).unwrap()).collect::<Vec<_>>();
        // r2 names r3 twice, itself, and a robot of no team of ours.
        assert_eq!(accused_by(&names, 1, &ids(&["r3", "r3", "r2", "r9", "r1"])), [0, 2]);
        assert!(accused_by(&names, 0, &ids(&["r1"])).is_empty());
    }
}
