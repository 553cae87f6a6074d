//! The lockstep clock: when each tick happens in simulated time.
//!
//! By default tick k is at k · T_s (`experiment.dt_s`). The paper's loop did not tick that
//! evenly: it "took 35 ms on average (+74/−15 ms)", so its T_s ranged from 20 to 109 ms.
//! `[experiment] dt_jitter` draws each tick's T_s from a stated law instead, seeded by the run's
//! seed, so a jittered run is still bit-identical for its seed: every process of the run (the
//! simulator that steps the world by T_s_k and stamps tick k with t_k, the agents and the
//! attacker that refuse a message whose stamp is not its tick's) computes the same table of
//! stamps from (config, seed) alone.

use anyhow::ensure;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Most ticks of a jittered run: its stamps are a table held by every process (8 MB at most,
/// 9.7 hours at the paper's 35 ms).
pub const MAX_JITTERED_TICKS: u64 = 1_000_000;

/// The ChaCha8 stream of the tick lengths, apart from the simulator's (2i, 2i + 1 per drone)
/// and the attacker's, so that turning the jitter on changes no other draw of the run.
const CLOCK_STREAM: u64 = 1 << 62;

/// `[experiment] dt_jitter`: the law each lockstep tick's length T_s_k is drawn from, s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TickJitter {
    /// Uniform on `[min_s, max_s]`.
    Uniform {
        /// Shortest tick, s.
        min_s: f64,
        /// Longest tick, s.
        max_s: f64,
    },
    /// `min_s` plus an exponential of mean `mean_s − min_s`, truncated at `max_s` (drawn by the
    /// truncated law's inverse CDF: one uniform per tick, never a redraw). A loop's time is a
    /// floor plus rare long stalls; the paper's figures give all three parameters
    /// (`min_s = 0.020, mean_s = 0.035, max_s = 0.109`) and nothing is fitted.
    ShiftedExponential {
        /// Shortest tick, s.
        min_s: f64,
        /// Mean of the untruncated law, s (the truncated mean is lower by
        /// (max − min) e^{−(max − min)/β} / (1 − e^{−(max − min)/β}), β = mean − min: 0.24 ms
        /// for the paper's figures).
        mean_s: f64,
        /// Longest tick, s.
        max_s: f64,
    },
}

impl TickJitter {
    /// Checks the bounds: every length a duration, `min_s ≤ max_s`, and for the shifted
    /// exponential `min_s < mean_s ≤ max_s`. Errors name the field below `experiment.dt_jitter`.
    pub fn validate(&self) -> anyhow::Result<()> {
        use advswarm_agent::range::Range;
        let d = Range::duration();
        match *self {
            TickJitter::Uniform { min_s, max_s } => {
                d.check("experiment.dt_jitter.min_s", min_s)?;
                d.check("experiment.dt_jitter.max_s", max_s)?;
                ensure!(
                    min_s <= max_s,
                    "experiment.dt_jitter: min_s ({min_s}) must not exceed max_s ({max_s})"
                );
            }
            TickJitter::ShiftedExponential { min_s, mean_s, max_s } => {
                d.check("experiment.dt_jitter.min_s", min_s)?;
                d.check("experiment.dt_jitter.mean_s", mean_s)?;
                d.check("experiment.dt_jitter.max_s", max_s)?;
                ensure!(
                    min_s < mean_s && mean_s <= max_s,
                    "experiment.dt_jitter: need min_s < mean_s <= max_s, got {min_s}, {mean_s}, {max_s}"
                );
            }
        }
        Ok(())
    }

    /// T_s for the uniform draw `u` in [0, 1).
    fn length(&self, u: f64) -> f64 {
        match *self {
            TickJitter::Uniform { min_s, max_s } => min_s + u * (max_s - min_s),
            TickJitter::ShiftedExponential { min_s, mean_s, max_s } => {
                let beta = mean_s - min_s;
                // Mass of the untruncated law below max_s; the truncated inverse CDF.
                let mass = -(-(max_s - min_s) / beta).exp_m1();
                (min_s - beta * (-u * mass).ln_1p()).min(max_s)
            }
        }
    }
}

/// When each lockstep tick is: k · T_s, or a table of seeded jittered stamps.
#[derive(Debug, Clone, PartialEq)]
pub struct LockstepClock {
    dt_s: f64,
    /// Stamps of ticks 0..ticks, ns, when jittered (stamps[0] = 0).
    stamps_ns: Option<Arc<[u64]>>,
}

impl LockstepClock {
    /// Every tick `dt_s` long.
    pub fn fixed(dt_s: f64) -> Self {
        Self { dt_s, stamps_ns: None }
    }

    /// `ticks` ticks whose lengths are drawn from `jitter` with `seed`; tick 0 is at t = 0.
    /// Call after [`TickJitter::validate`] and with `ticks ≤` [`MAX_JITTERED_TICKS`].
    pub fn jittered(dt_s: f64, jitter: &TickJitter, ticks: u64, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(CLOCK_STREAM);
        let n = ticks.min(MAX_JITTERED_TICKS) as usize;
        let mut stamps = Vec::with_capacity(n);
        let mut t_ns = 0u64;
        for k in 0..n {
            if k > 0 {
                let u: f64 = rng.random();
                // Whole nanoseconds, at least one: T_s_k is then exactly the stamps' difference.
                let step = (jitter.length(u) * 1e9).round().max(1.0) as u64;
                t_ns = t_ns.saturating_add(step);
            }
            stamps.push(t_ns);
        }
        Self { dt_s, stamps_ns: Some(stamps.into()) }
    }

    /// Whether the ticks are drawn, not fixed.
    pub fn is_jittered(&self) -> bool {
        self.stamps_ns.is_some()
    }

    /// The stamp of tick k, ns. Past the table's end (the stop tick) the ticks go on at `dt_s`.
    pub fn stamp_ns(&self, k: u64) -> u64 {
        match &self.stamps_ns {
            None => (k as f64 * self.dt_s * 1e9).round() as u64,
            Some(s) => match s.get(k as usize) {
                Some(t) => *t,
                None => {
                    let last = s.len().saturating_sub(1) as u64;
                    let tail = ((k - last) as f64 * self.dt_s * 1e9).round() as u64;
                    s.last().copied().unwrap_or(0).saturating_add(tail)
                }
            },
        }
    }

    /// The time of tick k, s.
    pub fn time_s(&self, k: u64) -> f64 {
        match &self.stamps_ns {
            // As the fixed clock always computed it (bit-identical with earlier runs).
            None => k as f64 * self.dt_s,
            Some(_) => self.stamp_ns(k) as f64 / 1e9,
        }
    }

    /// T_s_k = t_k − t_{k−1}, s (the nominal `dt_s` for k = 0).
    pub fn dt_s(&self, k: u64) -> f64 {
        match (&self.stamps_ns, k) {
            (None, _) | (_, 0) => self.dt_s,
            (Some(_), k) => (self.stamp_ns(k) - self.stamp_ns(k - 1)) as f64 / 1e9,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAPER: TickJitter =
        TickJitter::ShiftedExponential { min_s: 0.020, mean_s: 0.035, max_s: 0.109 };

    #[test]
    fn the_fixed_clock_is_k_times_dt() {
        let c = LockstepClock::fixed(0.035);
        assert_eq!(c.stamp_ns(0), 0);
        assert_eq!(c.stamp_ns(3), 105_000_000);
        assert_eq!(c.time_s(1000), 1000.0 * 0.035);
        assert_eq!(c.dt_s(7), 0.035);
        assert!(!c.is_jittered());
    }

    #[test]
    fn the_paper_law_gives_the_papers_figures() {
        let n = 200_000;
        let c = LockstepClock::jittered(0.035, &PAPER, n, 7);
        let dts: Vec<f64> = (1..n).map(|k| c.dt_s(k)).collect();
        let mean = dts.iter().sum::<f64>() / dts.len() as f64;
        let min = dts.iter().copied().fold(f64::INFINITY, f64::min);
        let max = dts.iter().copied().fold(0.0, f64::max);
        // Truncated mean: 35 ms − 0.24 ms (hand-derived in the field's doc), ± 3 standard errors.
        let se = 0.015 / (n as f64).sqrt();
        assert!((mean - (0.035 - 0.000_24)).abs() < 3.0 * se + 1e-5, "mean {mean}");
        assert!((0.020 - 1e-9..0.0201).contains(&min), "min {min}");
        assert!(max <= 0.109 + 1e-9 && max > 0.100, "max {max}");
        // P(T_s > 50 ms) on the truncated law: (e^{-2} − e^{-L/β}) / (1 − e^{-L/β}), L/β = 89/15.
        let cut = (-89.0f64 / 15.0).exp();
        let tail = ((-2.0f64).exp() - cut) / (1.0 - cut);
        let above = dts.iter().filter(|d| **d > 0.050).count() as f64 / dts.len() as f64;
        assert!((above - tail).abs() < 0.003, "tail {above} against {tail}");
    }

    #[test]
    fn stamps_are_the_sum_of_the_lengths_and_a_function_of_the_seed() {
        let a = LockstepClock::jittered(0.035, &PAPER, 1000, 1);
        let b = LockstepClock::jittered(0.035, &PAPER, 1000, 1);
        let c = LockstepClock::jittered(0.035, &PAPER, 1000, 2);
        assert_eq!(a, b);
        assert_ne!(a, c);
        let mut t = 0.0;
        for k in 1..1000 {
            t += a.dt_s(k);
            assert!((a.time_s(k) - t).abs() < 1e-9);
            assert!(a.stamp_ns(k) > a.stamp_ns(k - 1));
        }
        // The stop tick, one past the table, is one nominal tick after the last.
        assert_eq!(a.stamp_ns(1000), a.stamp_ns(999) + 35_000_000);
    }

    #[test]
    fn uniform_stays_in_its_bounds_and_bad_bounds_are_named() {
        let u = TickJitter::Uniform { min_s: 0.03, max_s: 0.04 };
        let c = LockstepClock::jittered(0.035, &u, 5000, 3);
        assert!((1..5000).all(|k| (0.03 - 1e-9..=0.04 + 1e-9).contains(&c.dt_s(k))));
        let bad = TickJitter::Uniform { min_s: 0.05, max_s: 0.04 };
        assert!(bad.validate().unwrap_err().to_string().contains("dt_jitter"));
        let bad = TickJitter::ShiftedExponential { min_s: 0.02, mean_s: 0.02, max_s: 0.1 };
        assert!(bad.validate().unwrap_err().to_string().contains("min_s < mean_s"));
        let bad = TickJitter::Uniform { min_s: f64::NAN, max_s: 0.04 };
        assert!(bad.validate().unwrap_err().to_string().contains("dt_jitter.min_s"));
    }
}
