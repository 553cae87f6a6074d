//! The drop of eq. obs_quality's ratio below what a nominal miss rate would give.
//!
//! [`crate::observability`] accumulates, per step k of n, with τ_k the elapsed time and
//! w_k = 1 + τ_k²: Tr W_AD\[n\] = Σ_k (β̄_k w_k + 1) and Tr W_SD\[n\] = Σ_k (w_k + 1) = Σ_k (2 + τ_k²).
//! Tr W_SD is fixed by the time stamps alone; only the β̄_k are random. If every frame is
//! measured independently with probability 1 − p0 (β̄_k ~ Bernoulli(1 − p0)), then
//!
//! - E[Tr W_AD] = (1 − p0) Σ w_k + n, so E = E\[ratio\] = ((1 − p0) Σ w_k + n) / Σ (2 + τ_k²);
//! - Var[Tr W_AD] = p0 (1 − p0) Σ w_k², so σ = √(p0 (1 − p0) Σ w_k²) / Σ (2 + τ_k²).
//!
//! The monitor alarms when ratio < E − z_{1−α} σ, i.e. when the standardised drop
//! (E − ratio)/σ exceeds z_{1−α}, which is the statistic it reports. Σ w_k, Σ w_k² and the traces
//! are running sums, O(1) per step. The weights grow as τ², so the ratio weighs recent frames
//! most: the effective number of frames is (Σ w)²/Σ w² ≈ 5n/9 for even sampling, and the normal
//! approximation behind z holds once that is some tens (hence [`ObservabilityConfig::min_steps`]).

use serde::{Deserialize, Serialize};
use statrs::distribution::{ContinuousCDF, Normal};

use super::{MonitorError, false_alarm_range};
use crate::observability::ObservabilityQuality;
use crate::range::{Range, count};

/// The most steps `min_steps` may wait.
pub const MAX_MIN_STEPS: u64 = 1_000_000;

/// `[monitor.observability]`: the drop of eq. obs_quality below its nominal value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObservabilityConfig {
    /// Whether the monitor runs (default true).
    pub enabled: bool,
    /// Nominal miss rate p0 in (0, 1); unset (the default) takes `[monitor.misses] p0`.
    pub p0: Option<f64>,
    /// α per step, in [1e-12, 0.5]: the alarm is at z_{1−α} standard deviations (default 1e-4).
    pub false_alarm: f64,
    /// Steps before the first evaluation, in [1, 10⁶] (default 30), while too few frames make
    /// the normal approximation poor.
    pub min_steps: u64,
}

impl Default for ObservabilityConfig {
    fn default() -> Self {
        Self { enabled: true, p0: None, false_alarm: 1e-4, min_steps: 30 }
    }
}

impl ObservabilityConfig {
    /// `p0` (when set) in (0, 1), `false_alarm` and `min_steps` in their ranges.
    ///
    /// # Errors
    /// [`MonitorError::Range`] naming `observability.<field>`.
    pub fn validate(&self) -> Result<(), MonitorError> {
        if let Some(p0) = self.p0 {
            Range::open(0.0, 1.0).check("observability.p0", p0)?;
        }
        false_alarm_range().check("observability.false_alarm", self.false_alarm)?;
        count("observability.min_steps", self.min_steps, 1, MAX_MIN_STEPS)?;
        Ok(())
    }
}

/// z_{1−α} of the standard normal, `None` for α outside (0, 1) or a non-finite quantile.
pub fn normal_upper_quantile(alpha: f64) -> Option<f64> {
    if !(alpha > 0.0 && alpha < 1.0) {
        return None;
    }
    // −Φ⁻¹(α) rather than Φ⁻¹(1 − α): no rounding of 1 − α for small α.
    let z = -Normal::standard().inverse_cdf(alpha);
    z.is_finite().then_some(z)
}

/// One evaluation: the ratio, what p0 predicts, and the alarm's bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObservabilityDrop {
    /// Tr W_AD / Tr W_SD, as [`crate::observability::ObservabilityQuality::ratio`].
    pub ratio: f64,
    /// E, the ratio's mean under the nominal miss rate.
    pub expected: f64,
    /// σ, its standard deviation under independent misses.
    pub sigma: f64,
    /// E − z σ: the alarm is `ratio < lower`.
    pub lower: f64,
    /// (E − ratio)/σ, compared with z.
    pub drop: f64,
}

/// The running sums.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObservabilityMonitor {
    p0: f64,
    z: f64,
    min_steps: u64,
    /// The ratio itself, by the estimator's own accumulator.
    quality: ObservabilityQuality,
    sum_w: f64,
    sum_w2: f64,
    ignored: u64,
}

impl ObservabilityMonitor {
    /// Fresh sums; `default_p0` is used when the config leaves `p0` unset.
    ///
    /// # Errors
    /// As [`ObservabilityConfig::validate`] (and for `default_p0` outside (0, 1)), or
    /// [`MonitorError::Threshold`] when z cannot be computed.
    pub fn new(cfg: &ObservabilityConfig, default_p0: f64) -> Result<Self, MonitorError> {
        cfg.validate()?;
        let p0 = Range::open(0.0, 1.0).check("observability.p0", cfg.p0.unwrap_or(default_p0))?;
        let z = normal_upper_quantile(cfg.false_alarm)
            .ok_or(MonitorError::Threshold { field: "observability.false_alarm".into() })?;
        Ok(Self {
            p0,
            z,
            min_steps: cfg.min_steps,
            quality: ObservabilityQuality::new(),
            sum_w: 0.0,
            sum_w2: 0.0,
            ignored: 0,
        })
    }

    /// Adds step k to the estimator's own accumulator ([`ObservabilityQuality::step`]: `dt` from
    /// step k − 1, unused at k = 0; a NaN, infinite or negative `dt` counts as 0 and is counted
    /// here) and the weights' sums, and evaluates once `min_steps` steps are in.
    pub fn step(&mut self, dt: f64, measured: bool) -> Option<ObservabilityDrop> {
        if !(dt.is_finite() && dt >= 0.0) {
            self.ignored += 1;
        }
        self.quality.step(dt, measured);
        let tau = self.quality.elapsed();
        let w = 1.0 + tau * tau;
        self.sum_w += w;
        self.sum_w2 += w * w;
        if self.quality.steps() < self.min_steps {
            return None;
        }
        self.evaluate()
    }

    /// The drop now, `None` before any step or when the sums have overflowed.
    pub fn evaluate(&self) -> Option<ObservabilityDrop> {
        let n = self.quality.steps() as f64;
        let trace_sd = self.quality.trace_sd();
        let expected = ((1.0 - self.p0) * self.sum_w + n) / trace_sd;
        let sigma = (self.p0 * (1.0 - self.p0) * self.sum_w2).sqrt() / trace_sd;
        let ratio = self.ratio();
        let drop = (expected - ratio) / sigma;
        let ok = [expected, sigma, drop].iter().all(|v| v.is_finite()) && sigma > 0.0;
        ok.then_some(ObservabilityDrop {
            ratio,
            expected,
            sigma,
            lower: expected - self.z * sigma,
            drop,
        })
    }

    /// Tr W_AD / Tr W_SD in [0, 1]; 1 before any step.
    pub fn ratio(&self) -> f64 {
        self.quality.ratio()
    }

    /// z_{1−α}, the threshold on the drop.
    pub fn threshold(&self) -> f64 {
        self.z
    }

    /// Steps n.
    pub fn steps(&self) -> u64 {
        self.quality.steps()
    }

    /// Time steps whose `dt` was NaN, infinite or negative.
    pub fn ignored(&self) -> u64 {
        self.ignored
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::observability::ObservabilityQuality;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn monitor() -> ObservabilityMonitor {
        ObservabilityMonitor::new(&ObservabilityConfig::default(), 0.1).unwrap()
    }

    #[test]
    fn the_ratio_is_eq_obs_quality_exactly() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (mut m, mut q) = (monitor(), ObservabilityQuality::new());
        for k in 0..5000 {
            let dt = if k % 97 == 0 { f64::NAN } else { rng.random_range(0.02..0.05) };
            let measured = rng.random_bool(0.7);
            let r = q.step(dt, measured);
            m.step(dt, measured);
            assert_eq!(m.ratio(), r, "step {k}");
        }
        assert_eq!(m.ignored(), 52);
    }

    #[test]
    fn expectation_and_spread_by_hand() {
        // Two steps, dt = 1: τ = 0, 1; w = 1, 2; Σ(2 + τ²) = 5. Measured then missed:
        // Tr W_AD = (1 + 1) + (0 + 1) = 3, ratio 3/5. E = (0.9·3 + 2)/5 = 0.94,
        // σ = √(0.09·5)/5 = 0.1341641.
        let cfg = ObservabilityConfig { min_steps: 1, ..ObservabilityConfig::default() };
        let mut m = ObservabilityMonitor::new(&cfg, 0.1).unwrap();
        m.step(0.0, true);
        let d = m.step(1.0, false).unwrap();
        assert!((d.ratio - 0.6).abs() < 1e-15);
        assert!((d.expected - 0.94).abs() < 1e-12);
        assert!((d.sigma - 0.1341641).abs() < 1e-7);
        assert!((d.drop - 0.34 / 0.1341641).abs() < 1e-5);
        // z at 1e-4 from a normal table.
        assert!((m.threshold() - 3.7190165).abs() < 1e-6);
    }

    #[test]
    fn no_alarm_at_the_nominal_rate_and_one_after_a_blackout() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut m = monitor();
        let mut alarms = 0;
        for _ in 0..3000 {
            // 100 s at 30 Hz, missing 10 % independently.
            if m.step(1.0 / 30.0, !rng.random_bool(0.1)).is_some_and(|d| d.drop > m.threshold()) {
                alarms += 1;
            }
        }
        assert_eq!(alarms, 0);
        // A blackout at n = 3000: each missed frame lowers the ratio by about
        // 0.9·3/n = 9·10⁻⁴ against zσ ≈ 3.72·√(0.09·1.8/n) = 0.0273: about 30 frames, give or
        // take the ±2σ where the ratio happened to be.
        let delay =
            (1..=300).find(|_| m.step(1.0 / 30.0, false).is_some_and(|d| d.drop > m.threshold()));
        assert!(delay.is_some_and(|d| (5..=60).contains(&d)), "{delay:?}");
    }

    #[test]
    fn bad_config_is_named() {
        let bad = ObservabilityConfig { p0: Some(1.0), ..ObservabilityConfig::default() };
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.starts_with("observability.p0"), "{e}");
        let bad = ObservabilityConfig { min_steps: 0, ..ObservabilityConfig::default() };
        assert!(bad.validate().unwrap_err().to_string().starts_with("observability.min_steps"));
        assert!(ObservabilityMonitor::new(&ObservabilityConfig::default(), f64::NAN).is_err());
    }
}
