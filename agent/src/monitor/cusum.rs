//! Page's CUSUM on a Bernoulli stream: is the rate of some per-tick event (a missed position
//! measurement, a landmark box gated out, a neighbour not where it says it is) still the nominal
//! p0, or has it risen to p1?
//!
//! Each tick adds the log-likelihood ratio of its outcome x ∈ {0, 1},
//! llr(x) = x ln(p1/p0) + (1 − x) ln((1 − p1)/(1 − p0)), and the statistic is
//! S_n = max(0, S_{n−1} + llr(x_n)), S_0 = 0. The alarm is S > h with h = ln(1/α): by Lorden's
//! bound (Lorden 1971) the mean time to a false alarm under p0 is ARL₀ ≥ e^h = 1/α ticks, so α is
//! a false-alarm rate per tick, and an upper bound on it. Under p1 the detection delay is about
//! h / KL(p1‖p0) ticks, KL(p1‖p0) = p1 ln(p1/p0) + (1 − p1) ln((1 − p1)/(1 − p0)).
//!
//! S is held at most [`HOLD_FACTOR`]·h: that changes nothing before an alarm, and after an
//! attack of any length it lets the alarm clear within about
//! (HOLD_FACTOR − 1)·h / ln((1 − p0)/(1 − p1)) clean ticks, where an unbounded S would keep it on
//! for as long as the attack lasted. When the alarm clears, S restarts at 0 (the usual CUSUM
//! renewal): without it S would hover just under h and a single event would raise the alarm
//! again, so one episode would count as many onsets; with it, Lorden's bound holds between
//! onsets.

use serde::{Deserialize, Serialize};

use super::{MonitorError, false_alarm_range};
use crate::range::Range;

/// S is clamped to at most this multiple of h (see the module doc).
pub const HOLD_FACTOR: f64 = 2.0;

/// The parameters of one Bernoulli CUSUM, as validated numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CusumParams {
    /// Nominal event rate p0, in (0, 1).
    pub p0: f64,
    /// Event rate under attack p1, in (p0, 1).
    pub p1: f64,
    /// False-alarm rate α per tick: h = ln(1/α).
    pub false_alarm: f64,
}

impl CusumParams {
    /// 0 < p0 < p1 < 1 and α in the false-alarm range; `section` prefixes the field names
    /// (`misses` gives `misses.p0`).
    ///
    /// # Errors
    /// [`MonitorError::Range`] naming the first bad field.
    pub fn validate(&self, section: &str) -> Result<(), MonitorError> {
        Range::open(0.0, 1.0).check(format!("{section}.p0"), self.p0)?;
        // p1 must exceed p0: the message shows p0 as the range's lower end.
        Range::open(self.p0, 1.0).check(format!("{section}.p1"), self.p1)?;
        false_alarm_range().check(format!("{section}.false_alarm"), self.false_alarm)?;
        Ok(())
    }

    /// h = ln(1/α).
    pub fn threshold(&self) -> f64 {
        -self.false_alarm.ln()
    }

    /// KL(p1‖p0), the mean increment of S under p1 (nats per tick).
    pub fn kl(&self) -> f64 {
        let (p0, p1) = (self.p0, self.p1);
        p1 * (p1 / p0).ln() + (1.0 - p1) * ((1.0 - p1) / (1.0 - p0)).ln()
    }
}

/// Generates a CUSUM monitor's config section, so that each has its own defaults (serde fills a
/// missing field from the section type's own `Default`).
macro_rules! cusum_config {
    ($(#[$doc:meta])* $name:ident, $p0:expr, $p1:expr) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
        #[serde(deny_unknown_fields, default)]
        pub struct $name {
            /// Whether the monitor runs (default true).
            pub enabled: bool,
            #[doc = concat!("Nominal event rate p0 per tick, in (0, 1) (default ", stringify!($p0), ").")]
            pub p0: f64,
            #[doc = concat!("Event rate to detect p1, in (p0, 1) (default ", stringify!($p1), ").")]
            pub p1: f64,
            /// False-alarm rate α per tick, in [1e-12, 0.5]; h = ln(1/α) (default 1e-4).
            pub false_alarm: f64,
        }

        impl Default for $name {
            fn default() -> Self {
                Self { enabled: true, p0: $p0, p1: $p1, false_alarm: 1e-4 }
            }
        }

        impl $name {
            /// The CUSUM's parameters.
            pub fn params(&self) -> CusumParams {
                CusumParams { p0: self.p0, p1: self.p1, false_alarm: self.false_alarm }
            }
        }
    };
}

cusum_config!(
    /// `[monitor.misses]`: the CUSUM on ticks that accepted no position measurement (β_k = 1 of
    /// eq. kalman_filter): a misclassification or blackout attack raises their rate.
    MissesConfig,
    0.1,
    0.5
);

cusum_config!(
    /// `[monitor.gated]`: the CUSUM on ticks with at least one landmark box gated out by
    /// eq. mahalanobis_dist: a mislocalization attack raises their rate.
    GatedConfig,
    0.05,
    0.5
);

/// One Bernoulli CUSUM's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BernoulliCusum {
    /// llr(1) = ln(p1/p0) > 0.
    up: f64,
    /// llr(0) = ln((1 − p1)/(1 − p0)) < 0.
    down: f64,
    /// h = ln(1/α).
    h: f64,
    /// S_n.
    s: f64,
}

impl BernoulliCusum {
    /// A CUSUM at S = 0, its parameters validated (`section` names them in the error).
    ///
    /// # Errors
    /// [`MonitorError::Range`] naming the first bad field.
    pub fn new(params: &CusumParams, section: &str) -> Result<Self, MonitorError> {
        params.validate(section)?;
        Ok(Self {
            up: (params.p1 / params.p0).ln(),
            down: ((1.0 - params.p1) / (1.0 - params.p0)).ln(),
            h: params.threshold(),
            s: 0.0,
        })
    }

    /// The log-likelihood ratio of one outcome.
    pub fn llr(&self, event: bool) -> f64 {
        if event { self.up } else { self.down }
    }

    /// Adds one tick's outcome (x = 1 when `event`) and returns the new S. When S falls back to
    /// h or below from an alarm, the CUSUM restarts at 0, so that one episode is one onset.
    pub fn step(&mut self, event: bool) -> f64 {
        let was = self.alarm();
        self.s = (self.s + self.llr(event)).clamp(0.0, HOLD_FACTOR * self.h);
        if was && !self.alarm() {
            self.s = 0.0;
        }
        self.s
    }

    /// The statistic S.
    pub fn statistic(&self) -> f64 {
        self.s
    }

    /// The threshold h = ln(1/α).
    pub fn threshold(&self) -> f64 {
        self.h
    }

    /// Whether S > h.
    pub fn alarm(&self) -> bool {
        self.s > self.h
    }

    /// Back to S = 0.
    pub fn reset(&mut self) {
        self.s = 0.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn misses() -> BernoulliCusum {
        BernoulliCusum::new(&MissesConfig::default().params(), "misses").unwrap()
    }

    #[test]
    fn statistic_after_a_short_sequence_by_hand() {
        // ln 5 = 1.6094379, ln(0.5/0.9) = −0.5877867.
        let mut c = misses();
        let want = [0.0, 1.6094379, 3.2188758, 2.6310892, 2.0433025, 1.4555158, 3.0649537];
        for (x, w) in [false, true, true, false, false, false, true].into_iter().zip(want) {
            let s = c.step(x);
            assert!((s - w).abs() < 1e-6, "{s} vs {w}");
        }
        // h = ln 10⁴ = 9.2103404.
        assert!((c.threshold() - 9.2103404).abs() < 1e-6);
        assert!(!c.alarm());
        // Six clean ticks take 3.0649537 to 3.0649537 − 6·0.5877867 < 0: floored at zero.
        for _ in 0..6 {
            c.step(false);
        }
        assert_eq!(c.statistic(), 0.0);
    }

    #[test]
    fn the_statistic_is_held_at_twice_h() {
        let mut c = misses();
        for _ in 0..1000 {
            c.step(true);
        }
        assert_eq!(c.statistic(), 2.0 * c.threshold());
        // Clears after ⌈h / 0.5877867⌉ = ⌈15.67⌉ = 16 clean ticks.
        let clean = (1..=100).find(|_| !{
            c.step(false);
            c.alarm()
        });
        assert_eq!(clean, Some(16));
        // …and restarts from zero: one event is not a new alarm.
        assert_eq!(c.statistic(), 0.0);
        assert!((c.step(true) - 1.6094379).abs() < 1e-6 && !c.alarm());
    }

    #[test]
    fn few_false_alarms_on_p0_data() {
        let mut rng = ChaCha8Rng::seed_from_u64(19);
        let mut c = misses();
        let (mut onsets, mut was) = (0, false);
        for _ in 0..100_000 {
            c.step(rng.random_bool(0.1));
            onsets += usize::from(c.alarm() && !was);
            was = c.alarm();
        }
        // Lorden: ARL₀ ≥ 1/α = 10⁴ ticks, so at most about 10⁵ · 10⁻⁴ = 10 onsets.
        assert!(onsets <= 10, "{onsets} false alarms");
    }

    #[test]
    fn p1_data_is_detected_within_the_expected_delay() {
        // KL(0.5‖0.1) = 0.5 ln 5 + 0.5 ln(5/9) = 0.5108256; h / KL = 18.03 ticks. By Wald's
        // identity E[N]·KL = E[S_N] − E[reflections] ≤ h + ln 5, so E[N] ≤ 21.18 ticks.
        let p = MissesConfig::default().params();
        assert!((p.kl() - 0.5108256).abs() < 1e-6);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let trials = 2000;
        let mut total = 0u64;
        for _ in 0..trials {
            let mut c = misses();
            let mut n = 0u64;
            while !c.alarm() && n < 10_000 {
                c.step(rng.random_bool(0.5));
                n += 1;
            }
            total += n;
        }
        let mean = total as f64 / f64::from(trials);
        // The sample mean's own spread over 2000 trials is about 0.2 ticks.
        assert!((16.0..=21.2 + 0.6).contains(&mean), "mean delay {mean}");
    }

    #[test]
    fn bad_rates_are_named() {
        let bad = |p0, p1| CusumParams { p0, p1, false_alarm: 1e-4 }.validate("gated");
        let e = bad(0.0, 0.5).unwrap_err().to_string();
        assert!(e.starts_with("gated.p0 must be in (0, 1)"), "{e}");
        let e = bad(0.5, 0.4).unwrap_err().to_string();
        assert!(e.starts_with("gated.p1 must be in (0.5, 1)"), "{e}");
        assert!(bad(0.1, f64::NAN).is_err());
        let e = CusumParams { p0: 0.1, p1: 0.5, false_alarm: 0.0 }.validate("misses");
        assert!(e.unwrap_err().to_string().starts_with("misses.false_alarm"));
    }
}
