//! Attack monitors, one bank per agent: each turns one symptom of an attack on the
//! perception into a statistic and compares it with a threshold derived from a stated
//! false-alarm rate, so that "how often does this cry wolf" is a config value, not a tuning.
//!
//! - [`nis`]: the windowed χ² test on the NIS of accepted position measurements
//!   (eq. kalman_filter's innovation) — mislocalization that passes the gate;
//! - [`cusum`]: Bernoulli CUSUMs on missed measurements (β_k of eq. kalman_filter) and on gated-out
//!   landmark boxes (eq. mahalanobis_dist) — misclassification, blackout, mislocalization;
//! - [`observability`]: eq. obs_quality's ratio against what a nominal miss rate gives;
//! - [`sight`]: each neighbour's claimed position against the drone boxes this robot sees, and
//!   [`neighbours`]: a CUSUM per neighbour over those checks and a window test of their d² — a
//!   compromised neighbour, one that lies far or one that keeps lying a little;
//! - [`residual`]: each neighbour's reported trajectory against the dynamics it reports
//!   (r = y − C x̂) — a lie that jumps or is noisy.
//!
//! [`Monitors::step`] takes one tick's [`TickObservation`] (plain numbers, no I/O) and returns a
//! [`Reading`] per monitor evaluated. An alarm is active while its statistic exceeds its
//! threshold (for every kind: the observability monitor's statistic is its standardised drop);
//! a monitor not evaluated on a tick keeps its state. Onsets are counted once per interval.

pub mod cusum;
pub mod neighbours;
pub mod nis;
pub mod observability;
pub mod residual;
pub mod sight;

#[cfg(test)]
mod tests;

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::range::{Range, RangeError};
use cusum::{BernoulliCusum, GatedConfig, MissesConfig};
use neighbours::SightMonitor;
use nis::{NisConfig, NisMonitor};
use observability::{ObservabilityConfig, ObservabilityDrop, ObservabilityMonitor};
use residual::{Reported, ResidualConfig, ResidualMonitor};
use sight::{SightCheck, SightConfig, SightInput};

/// Every false-alarm rate: [1e-12, 0.5]. Below 1e-12, 1 − α rounds too near 1 for a quantile;
/// above ½ an "alarm" is the usual case.
pub fn false_alarm_range() -> Range {
    Range::closed(1e-12, 0.5)
}

/// Why a monitor configuration cannot be used; the message names the field below `[monitor]`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MonitorError {
    /// A value out of its range.
    #[error(transparent)]
    Range(#[from] RangeError),
    /// No finite threshold comes out of this false-alarm rate.
    #[error("{field}: no finite threshold for this false-alarm rate")]
    Threshold {
        /// The false-alarm rate's field.
        field: String,
    },
}

/// `[monitor]`: which monitors run and their false-alarm rates. Every section may be left out.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MonitorConfig {
    /// The windowed χ² test on NIS (window 20, α = 1e-4 per test).
    pub nis: NisConfig,
    /// The CUSUM on missed measurements (p0 = 0.1, p1 = 0.5, α = 1e-4).
    pub misses: MissesConfig,
    /// The CUSUM on ticks with a gated-out landmark box (p0 = 0.05, p1 = 0.5, α = 1e-4).
    pub gated: GatedConfig,
    /// The observability ratio's drop (p0 = `misses.p0`, α = 1e-4, after 30 steps).
    pub observability: ObservabilityConfig,
    /// The neighbour check by sight (drone class 80, 5 % depth error on the oracle and 15 % on
    /// the learned detector, estimates to 0.1 m, 6 m, gate at 1e-3, a window of 20 checks).
    pub sight: SightConfig,
    /// The residual observer of neighbours' reported states (window 20, σ_r = 0.05 m on the
    /// oracle and 0.15 m on the learned detector, α = 1e-4).
    pub residual: ResidualConfig,
}

impl MonitorConfig {
    /// This configuration with the values it left to the perception source filled in: the
    /// sight check's depth error and the residual observer's σ_r, which the learned detector
    /// needs wider than the oracle camera (its drone boxes' widths and its robots' estimate
    /// jumps; [`sight::DEPTH_ERROR_DETECTOR`], [`residual::SIGMA_DETECTOR_M`]).
    pub fn for_perception(mut self, learned_detector: bool) -> Self {
        let (depth, sigma) = if learned_detector {
            (sight::DEPTH_ERROR_DETECTOR, residual::SIGMA_DETECTOR_M)
        } else {
            (sight::DEPTH_ERROR_ORACLE, residual::SIGMA_ORACLE_M)
        };
        self.sight.depth_error.get_or_insert(depth);
        self.residual.sigma_m.get_or_insert(sigma);
        self
    }

    /// Every section, enabled or not.
    ///
    /// # Errors
    /// [`MonitorError`] naming the first bad field (`misses.p1`, `nis.window`).
    pub fn validate(&self) -> Result<(), MonitorError> {
        self.nis.validate()?;
        self.misses.params().validate("misses")?;
        self.gated.params().validate("gated")?;
        self.observability.validate()?;
        self.sight.validate()?;
        self.residual.validate()
    }
}

/// Which monitor a reading or an alarm is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(tag = "monitor", rename_all = "snake_case")]
pub enum MonitorKind {
    /// [`nis`].
    Nis,
    /// [`cusum`] on missed measurements.
    Misses,
    /// [`cusum`] on gated-out boxes.
    Gated,
    /// [`observability`].
    Observability,
    /// [`sight`], about one neighbour.
    Sight {
        /// The neighbour's id, as in [`sight::Claim::neighbour`].
        neighbour: usize,
    },
    /// [`neighbours`]' window test of sight d², about one neighbour.
    SightWindow {
        /// The neighbour's id, as in [`sight::Claim::neighbour`].
        neighbour: usize,
    },
    /// [`residual`], about one neighbour.
    Residual {
        /// The neighbour's id, as in [`residual::Reported::neighbour`].
        neighbour: usize,
    },
}

/// One monitor's evaluation on one tick.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Reading {
    /// The monitor.
    pub kind: MonitorKind,
    /// Its statistic (finite).
    pub statistic: f64,
    /// Its threshold from the false-alarm rate.
    pub threshold: f64,
    /// statistic > threshold.
    pub alarm: bool,
}

/// An active alarm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Alarm {
    /// The monitor.
    pub kind: MonitorKind,
    /// The tick of its onset.
    pub since: u64,
    /// The latest statistic.
    pub statistic: f64,
    /// The threshold.
    pub threshold: f64,
}

/// One monitor's counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct MonitorCounts {
    /// Ticks it was evaluated.
    pub evaluated: u64,
    /// Of those, ticks in alarm.
    pub alarm_ticks: u64,
    /// Alarm intervals begun.
    pub onsets: u64,
}

/// What the bank needs from one tick, as the estimator produced it.
#[derive(Debug, Clone, Copy, Default)]
pub struct TickObservation<'a> {
    /// The NIS of the accepted position measurement (`StepOutput::nis`), if any.
    pub nis: Option<f64>,
    /// Whether a position measurement was applied (β̄_k; `StepOutput::accepted.is_some()`).
    pub measured: bool,
    /// Whether at least one landmark box was gated out (`Rejection::GatedOut` counted).
    pub any_gated: bool,
    /// T_s from the previous step, s, as given to [`crate::observability::ObservabilityQuality`].
    pub dt: f64,
    /// What the neighbour check needs; `None` skips it this tick.
    pub sight: Option<SightInput<'a>>,
    /// The neighbours' states new this tick, for the residual observer.
    pub reported: &'a [Reported],
}

/// The monitors of one agent.
#[derive(Debug, Clone)]
pub struct Monitors {
    nis: Option<NisMonitor>,
    misses: Option<BernoulliCusum>,
    gated: Option<BernoulliCusum>,
    observability: Option<ObservabilityMonitor>,
    sight: Option<SightMonitor>,
    residual: Option<ResidualMonitor>,
    active: BTreeMap<MonitorKind, Alarm>,
    counts: BTreeMap<MonitorKind, MonitorCounts>,
    ticks: u64,
    last_observability: Option<ObservabilityDrop>,
    last_sight: Option<SightCheck>,
}

impl Monitors {
    /// The enabled monitors of a configuration, validated as a whole.
    ///
    /// # Errors
    /// [`MonitorError`] naming the first bad field.
    pub fn new(cfg: &MonitorConfig) -> Result<Self, MonitorError> {
        cfg.validate()?;
        Ok(Self {
            nis: cfg.nis.enabled.then(|| NisMonitor::new(&cfg.nis)).transpose()?,
            misses: cfg
                .misses
                .enabled
                .then(|| BernoulliCusum::new(&cfg.misses.params(), "misses"))
                .transpose()?,
            gated: cfg
                .gated
                .enabled
                .then(|| BernoulliCusum::new(&cfg.gated.params(), "gated"))
                .transpose()?,
            observability: cfg
                .observability
                .enabled
                .then(|| ObservabilityMonitor::new(&cfg.observability, cfg.misses.p0))
                .transpose()?,
            sight: cfg.sight.enabled.then(|| SightMonitor::new(&cfg.sight)).transpose()?,
            residual: cfg
                .residual
                .enabled
                .then(|| ResidualMonitor::new(&cfg.residual))
                .transpose()?,
            active: BTreeMap::new(),
            counts: BTreeMap::new(),
            ticks: 0,
            last_observability: None,
            last_sight: None,
        })
    }

    /// Feeds one tick to every enabled monitor; returns the readings of those evaluated: NIS,
    /// misses, gated, observability, then the neighbours in the order of their claims.
    pub fn step(&mut self, tick: u64, obs: &TickObservation<'_>) -> Vec<Reading> {
        self.ticks += 1;
        let mut readings = Vec::new();
        if let (Some(m), Some(nis)) = (self.nis.as_mut(), obs.nis)
            && let Some(sum) = m.push(nis)
        {
            readings.push((MonitorKind::Nis, sum, m.threshold()));
        }
        if let Some(c) = self.misses.as_mut() {
            readings.push((MonitorKind::Misses, c.step(!obs.measured), c.threshold()));
        }
        if let Some(c) = self.gated.as_mut() {
            readings.push((MonitorKind::Gated, c.step(obs.any_gated), c.threshold()));
        }
        if let Some(m) = self.observability.as_mut()
            && let Some(d) = m.step(obs.dt, obs.measured)
        {
            readings.push((MonitorKind::Observability, d.drop, m.threshold()));
            self.last_observability = Some(d);
        }
        if let (Some(m), Some(input)) = (self.sight.as_mut(), obs.sight.as_ref()) {
            let (check, each) = m.step(input);
            for r in &each {
                readings.push((
                    MonitorKind::Sight { neighbour: r.neighbour },
                    r.statistic,
                    r.threshold,
                ));
                if let Some((sum, limit)) = r.window {
                    readings.push((
                        MonitorKind::SightWindow { neighbour: r.neighbour },
                        sum,
                        limit,
                    ));
                }
            }
            self.last_sight = Some(check);
        }
        if let Some(m) = self.residual.as_mut() {
            for s in obs.reported {
                if let Some(r) = m.step(s) {
                    readings.push((
                        MonitorKind::Residual { neighbour: r.neighbour },
                        r.statistic,
                        r.threshold,
                    ));
                }
            }
        }
        readings
            .into_iter()
            .filter(|(_, s, t)| s.is_finite() && t.is_finite())
            .map(|(kind, statistic, threshold)| self.record(tick, kind, statistic, threshold))
            .collect()
    }

    /// Counts a reading and moves its alarm's onset or clearing.
    fn record(&mut self, tick: u64, kind: MonitorKind, statistic: f64, threshold: f64) -> Reading {
        let alarm = statistic > threshold;
        let counts = self.counts.entry(kind).or_default();
        counts.evaluated += 1;
        if alarm {
            counts.alarm_ticks += 1;
            let entry = self.active.entry(kind).or_insert_with(|| {
                counts.onsets += 1;
                Alarm { kind, since: tick, statistic, threshold }
            });
            entry.statistic = statistic;
        } else {
            self.active.remove(&kind);
        }
        Reading { kind, statistic, threshold, alarm }
    }

    /// The active alarms, in the order of [`MonitorKind`].
    pub fn alarms(&self) -> impl Iterator<Item = &Alarm> + '_ {
        self.active.values()
    }

    /// One monitor's counters (zero when never evaluated).
    pub fn counts(&self, kind: MonitorKind) -> MonitorCounts {
        self.counts.get(&kind).copied().unwrap_or_default()
    }

    /// Every evaluated monitor's counters, in the order of [`MonitorKind`].
    pub fn all_counts(&self) -> impl Iterator<Item = (MonitorKind, MonitorCounts)> + '_ {
        self.counts.iter().map(|(k, c)| (*k, *c))
    }

    /// Ticks stepped.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Non-finite or unusable inputs ignored so far, over all monitors.
    pub fn ignored(&self) -> u64 {
        self.nis.as_ref().map_or(0, NisMonitor::ignored)
            + self.observability.as_ref().map_or(0, ObservabilityMonitor::ignored)
            + self.sight.as_ref().map_or(0, SightMonitor::ignored)
            + self.residual.as_ref().map_or(0, ResidualMonitor::ignored)
    }

    /// The observability monitor's latest evaluation (ratio, E, σ), for telemetry.
    pub fn last_observability(&self) -> Option<&ObservabilityDrop> {
        self.last_observability.as_ref()
    }

    /// The latest sight check (every claim's outcome), for telemetry.
    pub fn last_sight(&self) -> Option<&SightCheck> {
        self.last_sight.as_ref()
    }
}
