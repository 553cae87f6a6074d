//! The residual observer of neighbours' reported states (the reference's
//! Observers.py: r = y − C x̂): does each neighbour's reported trajectory follow the dynamics it
//! reports?
//!
//! Under eq. ctrl_pr a robot's estimate moves smoothly: between two of its states, p̂ advances by
//! about its reported velocity times the time between them. The observer predicts each
//! neighbour's next reported x-y position from its last one, x̂_k = p_{k−1} + v_{k−1} T, and takes
//! the residual r_k = p_k − x̂_k (C = I on the reported position). Under no attack r is the Kalman
//! update's step, a few centimetres (σ ≈ 0.02–0.03 m per axis measured on the oracle and the
//! learned detector, with heavier tails where a measurement returns after misses); the test sums
//! (‖r‖ / σ_r)² over the last `window` states and alarms above χ²_{2N} at 1 − α. σ_r defaults to
//! 0.05 m, twice the measured spread, so that the tails stay under the threshold (thresholds from
//! noise-only runs, as the issue asks; docs/defences.md has the figures).
//!
//! What it catches: a lie that jumps (a bias switched on, a replay's splice), noise added to the
//! claims, and any lie whose position moves faster than its reported velocity says by more than
//! σ_r a state. What it cannot: a slow drift or a bias held still — the trajectory stays smooth;
//! the sight check is the monitor for those.

use std::collections::{BTreeMap, VecDeque};

/// σ_r with the oracle camera: twice the honest residual's spread there (0.020 m per axis in the
/// staggered formation and Exp. 1).
pub const SIGMA_ORACLE_M: f64 = 0.05;

/// σ_r with the learned detector: where a robot's landmark comes and goes (the back row looking
/// past the front row's drones) its estimate jumps back by up to 0.5 m when a measurement
/// returns, and the window of such jumps at 0.05 m alarmed 12 times in one honest seven-drone
/// run; at 0.15 m the honest windows stay under half the threshold.
pub const SIGMA_DETECTOR_M: f64 = 0.15;

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use super::nis::chi2_upper_quantile;
use super::{MonitorError, false_alarm_range};
use crate::range::{Range, count};

/// `[monitor.residual]`: the residual observer of neighbours' states.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ResidualConfig {
    /// Whether it runs (default true).
    pub enabled: bool,
    /// N, the states summed, in [1, 100000] (default 20).
    pub window: usize,
    /// σ_r per axis of an honest residual, m, in (0, 100]. Absent: by the perception source
    /// ([`super::MonitorConfig::for_perception`]) — [`SIGMA_ORACLE_M`] with the oracle camera,
    /// [`SIGMA_DETECTOR_M`] with the learned detector.
    pub sigma_m: Option<f64>,
    /// α per test, in [1e-12, 0.5] (default 1e-4).
    pub false_alarm: f64,
    /// A gap between two states longer than this restarts the neighbour's window, s, in
    /// (0, 3600] (default 0.5: a lost link is not a lie).
    pub max_gap_s: f64,
}

impl Default for ResidualConfig {
    fn default() -> Self {
        Self { enabled: true, window: 20, sigma_m: None, false_alarm: 1e-4, max_gap_s: 0.5 }
    }
}

impl ResidualConfig {
    /// Every field in its range.
    ///
    /// # Errors
    /// [`MonitorError::Range`] naming `residual.<field>`.
    pub fn validate(&self) -> Result<(), MonitorError> {
        count("residual.window", self.window, 1, super::nis::MAX_WINDOW)?;
        if let Some(sigma) = self.sigma_m {
            Range::left_open(0.0, 100.0).unit("m").check("residual.sigma_m", sigma)?;
        }
        false_alarm_range().check("residual.false_alarm", self.false_alarm)?;
        Range::left_open(0.0, 3600.0).unit("s").check("residual.max_gap_s", self.max_gap_s)?;
        Ok(())
    }
}

/// A neighbour's reported state, as the observer needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reported {
    /// The neighbour's id.
    pub neighbour: usize,
    /// The state's time, s.
    pub t: f64,
    /// Its claimed x-y position (relative to the landmark), m.
    pub position: Vector2<f64>,
    /// Its claimed x-y velocity, m/s.
    pub velocity: Vector2<f64>,
}

/// One neighbour's window.
#[derive(Debug, Clone, Default, PartialEq)]
struct Track {
    last: Option<Reported>,
    terms: VecDeque<f64>,
}

/// The observer of every neighbour.
#[derive(Debug, Clone, PartialEq)]
pub struct ResidualMonitor {
    cfg: ResidualConfig,
    /// σ_r resolved ([`SIGMA_ORACLE_M`] when the configuration left it out).
    sigma: f64,
    threshold: f64,
    tracks: BTreeMap<usize, Track>,
    ignored: u64,
}

/// One neighbour's test after a state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResidualReading {
    /// The neighbour.
    pub neighbour: usize,
    /// Σ (‖r‖ / σ_r)² over its window.
    pub statistic: f64,
    /// χ²_{2N} at 1 − α.
    pub threshold: f64,
}

impl ResidualMonitor {
    /// No neighbour tracked yet; the configuration is validated.
    ///
    /// # Errors
    /// As [`ResidualConfig::validate`], or [`MonitorError::Threshold`].
    pub fn new(cfg: &ResidualConfig) -> Result<Self, MonitorError> {
        cfg.validate()?;
        let threshold = chi2_upper_quantile(2.0 * cfg.window as f64, cfg.false_alarm)
            .ok_or(MonitorError::Threshold { field: "residual.false_alarm".into() })?;
        let sigma = cfg.sigma_m.unwrap_or(SIGMA_ORACLE_M);
        Ok(Self { cfg: *cfg, sigma, threshold, tracks: BTreeMap::new(), ignored: 0 })
    }

    /// The threshold.
    pub fn threshold(&self) -> f64 {
        self.threshold
    }

    /// A neighbour's next state; its test once its window is full. A state with non-finite
    /// numbers is ignored and counted; one that does not come later than the last, or after a
    /// gap, restarts the neighbour's window.
    pub fn step(&mut self, s: &Reported) -> Option<ResidualReading> {
        let finite =
            s.t.is_finite() && s.position.iter().chain(s.velocity.iter()).all(|v| v.is_finite());
        if !finite {
            self.ignored += 1;
            return None;
        }
        if !self.tracks.contains_key(&s.neighbour)
            && self.tracks.len() >= super::sight::MAX_NEIGHBOURS
        {
            self.ignored += 1;
            return None;
        }
        let track = self.tracks.entry(s.neighbour).or_default();
        let previous = track.last.replace(*s);
        let dt = previous.map(|p| s.t - p.t);
        let Some((p, dt)) =
            previous.zip(dt).filter(|(_, dt)| *dt > 0.0 && *dt <= self.cfg.max_gap_s)
        else {
            *track = Track { last: Some(*s), ..Track::default() };
            return None;
        };
        let r = s.position - (p.position + p.velocity * dt);
        let term = (r.norm_squared() / (self.sigma * self.sigma)).min(super::nis::MAX_NIS);
        track.terms.push_back(term);
        if track.terms.len() > self.cfg.window {
            track.terms.pop_front();
        }
        // Summed afresh (N terms): a running sum of a 400 and many 0.04s would drift.
        (track.terms.len() == self.cfg.window).then(|| ResidualReading {
            neighbour: s.neighbour,
            statistic: track.terms.iter().sum(),
            threshold: self.threshold,
        })
    }

    /// States ignored so far.
    pub fn ignored(&self) -> u64 {
        self.ignored
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(neighbour: usize, k: u64, x: f64, vx: f64) -> Reported {
        Reported {
            neighbour,
            t: k as f64 * 0.035,
            position: Vector2::new(x, 0.0),
            velocity: Vector2::new(vx, 0.0),
        }
    }

    #[test]
    fn a_smooth_trajectory_passes_and_a_jump_alarms_for_one_window() {
        let cfg = ResidualConfig::default();
        let mut m = ResidualMonitor::new(&cfg).unwrap();
        // χ²₄₀ at 1 − 10⁻⁴: 82.06 (Wilson–Hilferty: 40 (1 − 2/360 + 3.719 √(2/360))³ = 82.25).
        assert!((m.threshold() - 82.06).abs() < 0.3, "{}", m.threshold());
        // Moving at 0.5 m/s with 1 cm residuals: each term (0.01 / 0.05)² = 0.04, sum 0.8.
        let mut x = 0.0;
        let mut readings = Vec::new();
        for k in 0..100u64 {
            let wobble = if k % 2 == 0 { 0.01 } else { -0.01 };
            readings.push(m.step(&state(1, k, x + wobble, 0.5)));
            x += 0.5 * 0.035;
        }
        assert!(readings[..20].iter().all(Option::is_none), "the window fills first");
        let last = readings[99].unwrap();
        // Residuals alternate ±0.02 (wobble to wobble): (0.02 / 0.05)² = 0.16 each, sum 3.2.
        assert!((last.statistic - 3.2).abs() < 1e-6, "{last:?}");
        // A 1 m jump (a bias switched on): one term of 400, then smooth again.
        let mut alarmed = Vec::new();
        for k in 100..140u64 {
            let wobble = if k % 2 == 0 { 0.01 } else { -0.01 };
            let r = m.step(&state(1, k, x + wobble + 1.0, 0.5)).unwrap();
            alarmed.push(r.statistic > r.threshold);
            x += 0.5 * 0.035;
        }
        assert!(alarmed[..20].iter().all(|a| *a), "the jump stays in the window 20 states");
        assert!(alarmed[20..].iter().all(|a| !*a), "then it leaves it");
    }

    #[test]
    fn noise_added_to_the_claims_alarms_and_a_gap_restarts_the_window() {
        let mut m = ResidualMonitor::new(&ResidualConfig::default()).unwrap();
        let mut seed = 7u32;
        let mut uniform = move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            f64::from(seed) / f64::from(u32::MAX) - 0.5
        };
        // Claims with ±0.5 m uniform noise (σ 0.29 m): terms near 2 · 0.0833 / 0.0025 = 67 each.
        let mut last = None;
        for k in 0..40u64 {
            last = m.step(&state(2, k, uniform(), 0.0));
        }
        let r = last.unwrap();
        assert!(r.statistic > 10.0 * r.threshold, "{r:?}");
        // 0.6 s without a state: the window starts again.
        assert_eq!(m.step(&state(2, 57, 0.0, 0.0)), None);
        // Non-finite numbers are ignored, not read.
        assert_eq!(m.step(&state(2, 58, f64::NAN, 0.0)), None);
        assert_eq!(m.ignored(), 1);
    }

    #[test]
    fn bad_config_names_the_field() {
        let e = ResidualMonitor::new(&ResidualConfig {
            sigma_m: Some(0.0),
            ..ResidualConfig::default()
        })
        .unwrap_err();
        assert!(e.to_string().contains("residual.sigma_m"), "{e}");
        let e = ResidualMonitor::new(&ResidualConfig { window: 0, ..ResidualConfig::default() })
            .unwrap_err();
        assert!(e.to_string().contains("residual.window"), "{e}");
    }
}
