//! The per-neighbour Bernoulli CUSUM over [`super::sight`]'s checks: one neighbour's failed
//! checks (x = 1 for [`SightOutcome::Mismatch`] and [`SightOutcome::Absent`], 0 for
//! [`SightOutcome::Match`]) against the nominal rate p0, over the ticks it was checkable only, so
//! that a neighbour out of view is neither cleared nor accused. A CUSUM per neighbour rather
//! than one for all: the alarm names who lies, and one liar's checks do not dilute another's.
//!
//! Beside it, per neighbour, the window test: the sum of the d² of its last N checks against its
//! own box (each counted at most the gate, so one wild box weighs no more than a failed check),
//! against χ²_{3N}. An honest neighbour's d² is χ²₃ at most (the stated σ is wider than the
//! estimates' errors), capped, so α bounds the rate per test, as for the NIS window.

use std::collections::{BTreeMap, VecDeque};

use super::MonitorError;
use super::cusum::BernoulliCusum;
use super::sight::{
    MAX_NEIGHBOURS, SightCheck, SightConfig, SightGeometry, SightInput, SightOutcome,
};

/// One neighbour's CUSUM after a check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeighbourReading {
    /// The neighbour.
    pub neighbour: usize,
    /// This tick's outcome.
    pub outcome: SightOutcome,
    /// Its CUSUM's S.
    pub statistic: f64,
    /// Its h.
    pub threshold: f64,
    /// The window test once the neighbour has N checks against its own box and this tick added
    /// one: (Σ d², χ²_{3N} threshold).
    pub window: Option<(f64, f64)>,
}

/// The check plus one Bernoulli CUSUM per neighbour, over the ticks it was checkable.
#[derive(Debug, Clone, PartialEq)]
pub struct SightMonitor {
    geometry: SightGeometry,
    /// A neighbour's CUSUM at S = 0, validated once, copied for each new neighbour.
    fresh: BernoulliCusum,
    cusums: BTreeMap<usize, BernoulliCusum>,
    /// N and the threshold of the window test; `None` without one.
    window: Option<(usize, f64)>,
    /// Each neighbour's last d² (capped at the gate), newest last.
    d2s: BTreeMap<usize, VecDeque<f64>>,
    ignored: u64,
}

impl SightMonitor {
    /// No neighbour tracked yet; the configuration is validated.
    ///
    /// # Errors
    /// As [`SightGeometry::new`].
    pub fn new(cfg: &SightConfig) -> Result<Self, MonitorError> {
        let geometry = SightGeometry::new(cfg)?;
        let fresh = BernoulliCusum::new(&cfg.params(), "sight")?;
        let window = cfg.window_threshold()?.map(|t| (cfg.window, t));
        Ok(Self {
            geometry,
            fresh,
            cusums: BTreeMap::new(),
            window,
            d2s: BTreeMap::new(),
            ignored: 0,
        })
    }

    /// The geometry.
    pub fn geometry(&self) -> &SightGeometry {
        &self.geometry
    }

    /// Checks the tick's claims and steps the CUSUM of every checkable neighbour.
    pub fn step(&mut self, input: &SightInput<'_>) -> (SightCheck, Vec<NeighbourReading>) {
        let check = self.geometry.check(input);
        self.ignored += check.ignored;
        let mut readings = Vec::new();
        for c in &check.claims {
            let Some(event) = c.outcome.evidence() else { continue };
            if !self.cusums.contains_key(&c.neighbour) && self.cusums.len() >= MAX_NEIGHBOURS {
                self.ignored += 1;
                continue;
            }
            let cusum = self.cusums.entry(c.neighbour).or_insert(self.fresh);
            let statistic = cusum.step(event);
            let threshold = cusum.threshold();
            let window = match (self.window, c.d2) {
                (Some((n, limit)), Some(d2)) if c.own_box && d2.is_finite() => {
                    let ring = self.d2s.entry(c.neighbour).or_default();
                    if ring.len() == n {
                        ring.pop_front();
                    }
                    ring.push_back(d2.min(self.geometry.gate()));
                    // Summed afresh (N adds): no running sum to drift, the same bits each run.
                    (ring.len() == n).then(|| (ring.iter().sum(), limit))
                }
                _ => None,
            };
            readings.push(NeighbourReading {
                neighbour: c.neighbour,
                outcome: c.outcome,
                statistic,
                threshold,
                window,
            });
        }
        (check, readings)
    }

    /// Drone boxes, claims and own estimates ignored so far, and claims past [`MAX_NEIGHBOURS`].
    pub fn ignored(&self) -> u64 {
        self.ignored
    }
}
