//! Run metrics of the paper's Tables I–III (label tab:DoS_False_neg_data and the two that follow),
//! plus iteration-time statistics that a simulator adds.
//!
//! - [`FormationRms`]: RMS(p*_21, p̂_21), "calculated for the 2D position in the x-y plane for
//!   t ≥ 10 sec" (Table I, footnote 1).
//! - [`CovarianceStats`]: sup_{k≥1} ‖P_k‖₂ and Σ_{k=1}^{1000} ‖P_k‖₂ of robot 2's Kalman filter
//!   (eq. kalman_filter); k = 0, the initial P_0, is excluded.
//! - [`IterationTimes`]: per-iteration durations.
//! - [`RunMetrics`]: all of them for a `summary.json`.
//!
//! Accumulators never panic and never return NaN: non-finite samples are skipped and counted, and
//! a statistic over no sample is `None`.

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Parameters of [`FormationRms`]. `Default` is the paper's: t_start = 10 s, p*_21 = [−0.9, 0] m.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FormationRmsConfig {
    /// Samples with t < t_start are ignored, "to exclude the effects of initial conditions" (s).
    pub t_start_s: f64,
    /// p*_21 = p*_2 − p*_1: the desired position of robot 2 relative to robot 1 (m, world x-y).
    pub desired_offset_21: [f64; 2],
}

impl Default for FormationRmsConfig {
    fn default() -> Self {
        Self { t_start_s: 10.0, desired_offset_21: [-0.9, 0.0] }
    }
}

/// RMS(p*_21, p̂_21) of Tables I–III: with e_k = (p̂_2 − p̂_1) − p*_21 in the x-y plane,
///
/// RMS = sqrt( (1/N) Σ_k ‖e_k‖² ) over the N samples with t_k ≥ t_start,
///
/// i.e. the RMS of the 2-D error *vector* (not the per-axis RMS, which would be smaller by √2 for
/// isotropic errors). The same accumulator serves for estimates p̂ and for ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationRms {
    t_start_s: f64,
    desired: Vector2<f64>,
    sum_sq: f64,
    samples: usize,
    before_start: usize,
    invalid: usize,
}

impl Default for FormationRms {
    fn default() -> Self {
        Self::new(FormationRmsConfig::default())
    }
}

impl FormationRms {
    /// An empty accumulator. A non-finite t_start is treated as 0 (all samples count) and a
    /// non-finite component of p*_21 makes every sample invalid (so `rms()` is `None`), rather
    /// than producing NaN.
    pub fn new(config: FormationRmsConfig) -> Self {
        let t_start_s = if config.t_start_s.is_finite() { config.t_start_s } else { 0.0 };
        Self {
            t_start_s,
            desired: Vector2::from(config.desired_offset_21),
            sum_sq: 0.0,
            samples: 0,
            before_start: 0,
            invalid: 0,
        }
    }

    /// Adds the sample at time `t_s` with robot 1's and robot 2's position estimates (x-y).
    /// Returns whether it was counted.
    pub fn push(&mut self, t_s: f64, p1: &Vector2<f64>, p2: &Vector2<f64>) -> bool {
        let e = (p2 - p1) - self.desired;
        self.push_error(t_s, &e)
    }

    /// As [`push`](Self::push) from 3-D positions; z is ignored (the paper's x-y plane).
    pub fn push_xyz(&mut self, t_s: f64, p1: &Vector3<f64>, p2: &Vector3<f64>) -> bool {
        self.push(t_s, &p1.xy(), &p2.xy())
    }

    /// Adds an already formed error e_k = (p̂_2 − p̂_1) − p*_21. Returns whether it was counted:
    /// samples before t_start, and samples with a non-finite t or e (counted as invalid), are not.
    pub fn push_error(&mut self, t_s: f64, e: &Vector2<f64>) -> bool {
        let sq = e.norm_squared();
        if !t_s.is_finite() || !sq.is_finite() {
            self.invalid += 1;
            return false;
        }
        if t_s < self.t_start_s {
            self.before_start += 1;
            return false;
        }
        self.sum_sq += sq;
        self.samples += 1;
        true
    }

    /// sqrt(mean ‖e_k‖²) over the counted samples; `None` when no sample qualified.
    pub fn rms(&self) -> Option<f64> {
        // The filter only matters if the sum overflowed (errors ~1e154 m): None rather than inf.
        (self.samples > 0)
            .then(|| (self.sum_sq / self.samples as f64).sqrt())
            .filter(|r| r.is_finite())
    }

    /// Number of samples in the RMS.
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// Number of samples ignored because t < t_start.
    pub fn before_start(&self) -> usize {
        self.before_start
    }

    /// Number of samples ignored because t or e was non-finite.
    pub fn invalid(&self) -> usize {
        self.invalid
    }

    /// The summary for [`RunMetrics`].
    pub fn summary(&self) -> FormationSummary {
        FormationSummary {
            rms_m: self.rms(),
            samples: self.samples,
            before_start: self.before_start,
            invalid: self.invalid,
        }
    }
}

/// sup_{k≥1} ‖P_k‖₂ and Σ_{k=1}^{K} ‖P_k‖₂ of Tables I–III, from the spectral norms ‖P_k‖₂ that
/// the estimator computes (eq. kalman_filter's posterior covariance).
///
/// The iteration index is explicit so that k = 0 (the initial P_0 = diag(I3, 0.05 I3), whose
/// norm 1 would otherwise dominate the sup) is excluded exactly as in sup_{k≥1}.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CovarianceStats {
    sup: Option<f64>,
    sum: f64,
    count: usize,
    invalid: usize,
}

impl CovarianceStats {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }

    /// From a series where `norms[k]` = ‖P_k‖₂ for k = 0..=K; `norms[0]` (P_0) is excluded.
    pub fn from_series(norms: &[f64]) -> Self {
        let mut s = Self::new();
        for (k, &n) in norms.iter().enumerate() {
            s.push(k as u64, n);
        }
        s
    }

    /// Adds ‖P_k‖₂ of iteration `k`. Returns whether it was counted: k = 0 is excluded silently
    /// (by definition, not an error); a NaN, infinite or negative norm (a norm is ≥ 0) is
    /// skipped and counted in [`invalid`](Self::invalid).
    pub fn push(&mut self, k: u64, norm: f64) -> bool {
        if k == 0 {
            return false;
        }
        if !norm.is_finite() || norm < 0.0 {
            self.invalid += 1;
            return false;
        }
        self.sup = Some(self.sup.map_or(norm, |s| s.max(norm)));
        self.sum += norm;
        self.count += 1;
        true
    }

    /// sup_{k≥1} ‖P_k‖₂; `None` when no iteration k ≥ 1 was counted.
    pub fn sup(&self) -> Option<f64> {
        self.sup
    }

    /// Σ_{k≥1} ‖P_k‖₂ over the counted iterations (0 when none).
    pub fn sum(&self) -> f64 {
        self.sum
    }

    /// Number of counted iterations.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Number of skipped non-finite or negative norms.
    pub fn invalid(&self) -> usize {
        self.invalid
    }

    /// The summary for [`RunMetrics`].
    pub fn summary(&self) -> CovarianceSummary {
        CovarianceSummary { sup: self.sup, sum: self.sum, count: self.count, invalid: self.invalid }
    }
}

/// Per-iteration durations (s) and their statistics.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct IterationTimes {
    durations: Vec<f64>,
    invalid: usize,
}

impl IterationTimes {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one iteration's duration in seconds. NaN, infinite or negative durations are skipped
    /// and counted. Returns whether it was kept.
    pub fn push(&mut self, duration_s: f64) -> bool {
        if duration_s.is_finite() && duration_s >= 0.0 {
            self.durations.push(duration_s);
            true
        } else {
            self.invalid += 1;
            false
        }
    }

    /// Number of kept durations.
    pub fn count(&self) -> usize {
        self.durations.len()
    }

    /// Number of skipped durations.
    pub fn invalid(&self) -> usize {
        self.invalid
    }

    /// Mean, min, max, median and p99; `None` when empty.
    ///
    /// Quantiles use linear interpolation between the closest ranks (q at position q·(n−1) of
    /// the sorted list: numpy's default, R type 7), so the median of an even count is the mean
    /// of the two middle values. Sorting copies the data; call it once at the end of a run.
    pub fn summary(&self) -> Option<TimingSummary> {
        if self.durations.is_empty() {
            return None;
        }
        let mut sorted = self.durations.clone();
        sorted.sort_by(f64::total_cmp);
        let n = sorted.len();
        Some(TimingSummary {
            count: n,
            mean_s: sorted.iter().sum::<f64>() / n as f64,
            min_s: sorted[0],
            max_s: sorted[n - 1],
            median_s: quantile_sorted(&sorted, 0.5),
            p99_s: quantile_sorted(&sorted, 0.99),
        })
    }
}

/// Linear-interpolation quantile of a non-empty sorted slice, q in [0, 1].
fn quantile_sorted(sorted: &[f64], q: f64) -> f64 {
    let pos = q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64;
    // pos ≥ 0 and < len, so the casts are in range.
    let lo = pos.floor() as usize;
    let hi = pos.ceil() as usize;
    let frac = pos - lo as f64;
    sorted[lo] + frac * (sorted[hi] - sorted[lo])
}

/// Statistics of the iteration durations (s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TimingSummary {
    /// Number of durations.
    pub count: usize,
    /// Mean (s).
    pub mean_s: f64,
    /// Minimum (s).
    pub min_s: f64,
    /// Maximum (s).
    pub max_s: f64,
    /// Median (s), linear interpolation.
    pub median_s: f64,
    /// 99th percentile (s), linear interpolation.
    pub p99_s: f64,
}

/// The formation RMS of Tables I–III and its sample counts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FormationSummary {
    /// RMS(p*_21, p̂_21) in m; `None` (JSON null) when no sample had t ≥ t_start.
    pub rms_m: Option<f64>,
    /// Samples in the RMS.
    pub samples: usize,
    /// Samples before t_start.
    pub before_start: usize,
    /// Non-finite samples skipped.
    pub invalid: usize,
}

/// sup and Σ of ‖P_k‖₂, k ≥ 1, of Tables I–III.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CovarianceSummary {
    /// sup_{k≥1} ‖P_k‖₂; `None` when no iteration was counted.
    pub sup: Option<f64>,
    /// Σ_{k≥1} ‖P_k‖₂.
    pub sum: f64,
    /// Iterations counted.
    pub count: usize,
    /// Non-finite or negative norms skipped.
    pub invalid: usize,
}

/// All metrics of one run, for `summary.json` (serde). Everything is finite or `None`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunMetrics {
    /// RMS(p*_21, p̂_21) on the estimates, as in the paper's tables.
    pub formation: FormationSummary,
    /// The same RMS on ground truth, when a simulator provides it.
    pub formation_truth: Option<FormationSummary>,
    /// ‖P_k‖₂ statistics of the attacked robot (robot 2 in the paper).
    pub covariance: CovarianceSummary,
    /// Iteration-time statistics; `None` when no duration was recorded.
    pub iteration_times: Option<TimingSummary>,
    /// Durations skipped as non-finite or negative.
    pub iteration_times_invalid: usize,
}

impl RunMetrics {
    /// Bundles the accumulators' summaries; `truth` is the ground-truth RMS accumulator, if any.
    pub fn collect(
        formation: &FormationRms,
        truth: Option<&FormationRms>,
        covariance: &CovarianceStats,
        times: &IterationTimes,
    ) -> Self {
        Self {
            formation: formation.summary(),
            formation_truth: truth.map(FormationRms::summary),
            covariance: covariance.summary(),
            iteration_times: times.summary(),
            iteration_times_invalid: times.invalid(),
        }
    }
}
