//! The windowed χ² test on the normalised innovation squared (NIS) of accepted position
//! measurements.
//!
//! For a consistent filter the NIS ν_kᵀ S_k⁻¹ ν_k of eq. kalman_filter's position update is χ²
//! with 3 degrees of freedom, independent between steps; the sum over the last N accepted
//! measurements is χ²_{3N}, and the test alarms when it exceeds the χ²_{3N} quantile at 1 − α.
//! A window rather than a single NIS catches a bias too small to fail eq. mahalanobis_dist's
//! gate on any one frame (a mislocalization attack that drags the estimate slowly).
//!
//! The gate only admits candidates with d² ≤ τ_p², and the NIS of an accepted measurement is
//! that same d² (the innovation against the predicted position): under no attack the NIS is χ²₃
//! truncated at τ_p², so the windowed sum is stochastically smaller than χ²_{3N}, and α is an
//! upper bound on the false-alarm rate per test. Successive tests share N − 1 terms, so alarms
//! come in short runs, not independently.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};
use statrs::distribution::{ChiSquared, ContinuousCDF};

use super::{MonitorError, false_alarm_range};
use crate::range::count;

/// Degrees of freedom of one position measurement's NIS.
pub const DOF_PER_MEASUREMENT: usize = 3;

/// The longest window accepted (about an hour of frames at 30 Hz).
pub const MAX_WINDOW: usize = 100_000;

/// Each NIS is counted at most this large, so the windowed sum stays finite (the gate's τ_p is at
/// most 1000, so an accepted NIS is at most 10⁶).
pub const MAX_NIS: f64 = 1e12;

/// `[monitor.nis]`: the windowed χ² test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NisConfig {
    /// Whether the test runs (default true).
    pub enabled: bool,
    /// N, the accepted measurements summed, in [1, 100000] (default 20).
    pub window: usize,
    /// α per test, in [1e-12, 0.5] (default 1e-4).
    pub false_alarm: f64,
}

impl Default for NisConfig {
    fn default() -> Self {
        Self { enabled: true, window: 20, false_alarm: 1e-4 }
    }
}

impl NisConfig {
    /// `window` in [1, [`MAX_WINDOW`]], `false_alarm` in its range.
    ///
    /// # Errors
    /// [`MonitorError::Range`] naming `nis.window` or `nis.false_alarm`.
    pub fn validate(&self) -> Result<(), MonitorError> {
        count("nis.window", self.window, 1, MAX_WINDOW)?;
        false_alarm_range().check("nis.false_alarm", self.false_alarm)?;
        Ok(())
    }

    /// The test's threshold, χ²_{3N} at 1 − α.
    ///
    /// # Errors
    /// As [`Self::validate`], or [`MonitorError::Threshold`] when no finite quantile comes out.
    pub fn threshold(&self) -> Result<f64, MonitorError> {
        self.validate()?;
        let dof = (DOF_PER_MEASUREMENT * self.window) as f64;
        chi2_upper_quantile(dof, self.false_alarm)
            .ok_or(MonitorError::Threshold { field: "nis.false_alarm".into() })
    }
}

/// The χ²_dof quantile at 1 − α, `None` for a dof ≤ 0, an α outside (0, 1) or a quantile that
/// is not finite and positive (statrs' own checks would panic).
pub fn chi2_upper_quantile(dof: f64, alpha: f64) -> Option<f64> {
    if !(alpha > 0.0 && alpha < 1.0) {
        return None;
    }
    let q = ChiSquared::new(dof).ok()?.inverse_cdf(1.0 - alpha);
    (q.is_finite() && q > 0.0).then_some(q)
}

/// The window and its sum.
#[derive(Debug, Clone, PartialEq)]
pub struct NisMonitor {
    window: VecDeque<f64>,
    capacity: usize,
    sum: f64,
    /// Pushes since the sum was last recomputed from the window (against rounding drift).
    since_resum: usize,
    threshold: f64,
    ignored: u64,
}

impl NisMonitor {
    /// An empty window; the configuration is validated.
    ///
    /// # Errors
    /// As [`NisConfig::threshold`].
    pub fn new(cfg: &NisConfig) -> Result<Self, MonitorError> {
        let threshold = cfg.threshold()?;
        Ok(Self {
            window: VecDeque::with_capacity(cfg.window),
            capacity: cfg.window,
            sum: 0.0,
            since_resum: 0,
            threshold,
            ignored: 0,
        })
    }

    /// Adds one accepted measurement's NIS and returns the windowed sum once the window is full
    /// (`None` before, and for a NaN, infinite or negative NIS, which is ignored and counted).
    pub fn push(&mut self, nis: f64) -> Option<f64> {
        if !(nis.is_finite() && nis >= 0.0) {
            self.ignored += 1;
            return None;
        }
        let nis = nis.min(MAX_NIS);
        if self.window.len() == self.capacity
            && let Some(oldest) = self.window.pop_front()
        {
            self.sum -= oldest;
        }
        self.window.push_back(nis);
        self.sum += nis;
        self.since_resum += 1;
        if self.since_resum >= self.capacity {
            self.sum = self.window.iter().sum();
            self.since_resum = 0;
        }
        // Rounding may leave a hair below zero after large values leave the window.
        self.sum = self.sum.max(0.0);
        (self.window.len() == self.capacity).then_some(self.sum)
    }

    /// χ²_{3N} at 1 − α.
    pub fn threshold(&self) -> f64 {
        self.threshold
    }

    /// The current windowed sum (over fewer than N terms while filling).
    pub fn statistic(&self) -> f64 {
        self.sum
    }

    /// NIS values ignored as NaN, infinite or negative.
    pub fn ignored(&self) -> u64 {
        self.ignored
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, StandardNormal};

    /// Wilson–Hilferty: χ²_k quantile ≈ k (1 − 2/(9k) + z √(2/(9k)))³.
    fn wilson_hilferty(k: f64, z: f64) -> f64 {
        let c = 2.0 / (9.0 * k);
        k * (1.0 - c + z * c.sqrt()).powi(3)
    }

    #[test]
    fn threshold_for_window_20_at_1e_4() {
        let t = NisConfig::default().threshold().unwrap();
        // z_{0.9999} = 3.7190165 (a normal table); Wilson–Hilferty gives 109.66. The exact
        // χ²_60 quantile at 0.9999 is 109.50 (99.61 is the one at 0.999).
        let wh = wilson_hilferty(60.0, 3.7190165);
        assert!((wh - 109.66).abs() < 0.01, "{wh}");
        assert!((t - wh).abs() / wh < 0.01, "{t} vs {wh}");
        assert!((t - 109.50).abs() < 0.05, "{t}");
        let t999 = NisConfig { false_alarm: 1e-3, ..NisConfig::default() }.threshold().unwrap();
        assert!((t999 - 99.607).abs() < 0.01, "{t999}");
        // One measurement at 1e-3: χ²₃ 0.999 = 16.266 (a table).
        assert!((chi2_upper_quantile(3.0, 1e-3).unwrap() - 16.266).abs() < 0.001);
        assert!(chi2_upper_quantile(3.0, 0.0).is_none() && chi2_upper_quantile(0.0, 0.1).is_none());
    }

    fn chi2_3(rng: &mut ChaCha8Rng) -> f64 {
        (0..3)
            .map(|_| {
                let x: f64 = StandardNormal.sample(rng);
                x * x
            })
            .sum()
    }

    /// Alarmed tests over `ticks` χ²₃ draws (every one accepted, ×4 from `scale_from` on) and
    /// the first alarm from `scale_from` on.
    fn run(cfg: &NisConfig, ticks: usize, scale_from: usize, seed: u64) -> (usize, Option<usize>) {
        let mut m = NisMonitor::new(cfg).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mut alarms, mut first) = (0, None);
        for k in 0..ticks {
            let scale = if k >= scale_from { 4.0 } else { 1.0 };
            if m.push(scale * chi2_3(&mut rng)).is_some_and(|s| s > m.threshold()) {
                alarms += 1;
                if k >= scale_from {
                    first.get_or_insert(k);
                }
            }
        }
        (alarms, first)
    }

    #[test]
    fn chi2_data_alarms_at_most_at_the_stated_rate() {
        // At 1e-4, 10⁵ tests: 10 alarmed tests expected (untruncated χ² here, so the rate is
        // exact, not a bound); they come in runs, so the count spreads widely: allow 3×.
        let (alarms, _) = run(&NisConfig::default(), 100_000, usize::MAX, 1);
        assert!(alarms <= 30, "{alarms}");
        // At 1e-2 the count is large enough to check both ways: 1000 ± about 120.
        let cfg = NisConfig { false_alarm: 1e-2, ..NisConfig::default() };
        let (alarms, _) = run(&cfg, 100_000, usize::MAX, 2);
        assert!((700..=1300).contains(&alarms), "{alarms}");
    }

    #[test]
    fn an_inflated_nis_alarms_within_a_window() {
        // NIS ×4 from tick 1000: after m such terms the mean sum is 3(20 − m) + 12 m = 60 + 9m,
        // past 109.5 from m = 6; a full window has mean 240, 3 standard deviations above.
        for seed in 0..20 {
            let (_, first) = run(&NisConfig::default(), 1100, 1000, seed);
            let delay = first.map(|k| k - 1000);
            assert!(delay.is_some_and(|d| d < 20), "seed {seed}: {first:?}");
        }
    }

    #[test]
    fn full_window_only_and_bad_values_ignored() {
        let cfg = NisConfig { window: 3, ..NisConfig::default() };
        let mut m = NisMonitor::new(&cfg).unwrap();
        assert_eq!(m.push(1.0), None);
        assert_eq!(m.push(f64::NAN), None);
        assert_eq!(m.push(-1.0), None);
        assert_eq!(m.push(2.0), None);
        assert_eq!(m.push(3.0), Some(6.0));
        assert_eq!(m.push(f64::INFINITY), None);
        assert_eq!(m.push(10.0), Some(15.0));
        assert_eq!(m.ignored(), 3);
        let e = NisConfig { window: 0, ..cfg }.validate().unwrap_err().to_string();
        assert!(e.starts_with("nis.window must be in [1, 100000]"), "{e}");
    }
}
