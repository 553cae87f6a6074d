//! A compromised robot (`[attack.compromised]`): its own agent, taken over, publishes on its own
//! `state` key a position that is not its estimate — the attack input u^a of eq. ctrl_pr seen from
//! its neighbours, in the classic false-data forms: a constant bias, a drift that grows, an
//! oscillation, noise, or its own past replayed. It still flies on its true estimate (the
//! attacker wants the others to move, not itself to crash). Impersonating another robot is the
//! bus security's to stop; this is the lie a robot tells on its own keys, which only the
//! defences (monitors, sight checks, W-MSR) can answer.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

use crate::{AttackError, Window};

/// The longest replay delay, ticks (a ring of that many past states is kept).
pub const MAX_REPLAY_TICKS: u64 = 100_000;

/// `[attack.compromised]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CompromisedConfig {
    /// The compromised robot (a robot name of the experiment).
    pub robot: String,
    /// What it claims.
    pub lie: Lie,
    /// When it lies; absent = the whole run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub window: Option<Window>,
}

/// The forms of the lie, added to (or, for `replay`, put in place of) the x-y position the
/// compromised robot publishes; z and the velocity stay true.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Lie {
    /// A constant offset, m.
    Bias {
        /// x, y.
        offset_m: [f64; 2],
    },
    /// An offset growing at a constant rate from the window's start, m/s.
    Drift {
        /// x, y.
        rate_m_s: [f64; 2],
    },
    /// A sinusoidal offset a·sin(2π (t − t₀) / period), m.
    Oscillation {
        /// x, y amplitudes.
        amplitude_m: [f64; 2],
        /// Period, s.
        period_s: f64,
    },
    /// Zero-mean Gaussian noise of standard deviation σ per axis, m (seeded per run and robot).
    Noise {
        /// σ, m.
        sigma_m: f64,
    },
    /// The position it published `delay_ticks` ticks ago, as if time stood still for it (its
    /// first states are replayed until the delay has passed).
    Replay {
        /// How far back, ticks.
        delay_ticks: u64,
    },
}

impl CompromisedConfig {
    /// Finite offsets, rates and amplitudes (at most 1 km, 1 km/s), a positive period, σ in
    /// [0, 1000] m, a replay delay in [1, [`MAX_REPLAY_TICKS`]], a window that ends after it
    /// starts.
    ///
    /// # Errors
    /// [`AttackError::Invalid`] naming the field under `attack.compromised`.
    pub fn validate(&self) -> Result<(), AttackError> {
        let bad = |field: &str, reason: String| AttackError::Invalid {
            field: format!("attack.compromised.{field}"),
            reason,
        };
        let pair = |field: &str, v: [f64; 2], max: f64| {
            if v.iter().all(|c| c.is_finite() && c.abs() <= max) {
                Ok(())
            } else {
                Err(bad(field, format!("{v:?} must be finite and within ±{max}")))
            }
        };
        match self.lie {
            Lie::Bias { offset_m } => pair("lie.offset_m", offset_m, 1000.0)?,
            Lie::Drift { rate_m_s } => pair("lie.rate_m_s", rate_m_s, 1000.0)?,
            Lie::Oscillation { amplitude_m, period_s } => {
                pair("lie.amplitude_m", amplitude_m, 1000.0)?;
                if !(period_s.is_finite() && period_s > 0.0) {
                    return Err(bad("lie.period_s", format!("{period_s} must be > 0 s")));
                }
            }
            Lie::Noise { sigma_m } => {
                if !(sigma_m.is_finite() && (0.0..=1000.0).contains(&sigma_m)) {
                    return Err(bad("lie.sigma_m", format!("{sigma_m} must be in [0, 1000] m")));
                }
            }
            Lie::Replay { delay_ticks } => {
                if !(1..=MAX_REPLAY_TICKS).contains(&delay_ticks) {
                    return Err(bad(
                        "lie.delay_ticks",
                        format!("{delay_ticks} must be in [1, {MAX_REPLAY_TICKS}]"),
                    ));
                }
            }
        }
        if let Some(w) = &self.window
            && w.end_tick.is_some_and(|e| e <= w.start_tick)
        {
            return Err(bad("window.end_tick", "must be after start_tick".into()));
        }
        Ok(())
    }
}

/// The compromised robot's lie, tick by tick.
#[derive(Debug, Clone)]
pub struct Compromise {
    lie: Lie,
    window: Window,
    /// Time of the first tick inside the window (t₀ of drift and oscillation).
    started_s: Option<f64>,
    /// Replay: the positions published, newest last.
    past: VecDeque<[f64; 2]>,
    rng: ChaCha8Rng,
}

impl Compromise {
    /// The lie of `cfg`, its noise seeded by the run's `seed` and the robot's `stream`.
    ///
    /// # Errors
    /// A `cfg` that fails [`CompromisedConfig::validate`].
    pub fn new(cfg: &CompromisedConfig, seed: u64, stream: u64) -> Result<Self, AttackError> {
        cfg.validate()?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xC0_4D_15_ED);
        rng.set_stream(stream);
        Ok(Self {
            lie: cfg.lie,
            window: cfg.window.unwrap_or(Window { start_tick: 0, end_tick: None }),
            started_s: None,
            past: VecDeque::new(),
            rng,
        })
    }

    /// The x-y position to publish at tick `k` (time `t_s`) for the true estimate `truth`;
    /// `truth` itself outside the window. Call once per tick, in order.
    pub fn claim(&mut self, k: u64, t_s: f64, truth: [f64; 2]) -> [f64; 2] {
        let active = self.window.contains(k);
        let out = if active {
            let t0 = *self.started_s.get_or_insert(t_s);
            let add = |o: [f64; 2]| [truth[0] + o[0], truth[1] + o[1]];
            match self.lie {
                Lie::Bias { offset_m } => add(offset_m),
                Lie::Drift { rate_m_s } => {
                    let dt = (t_s - t0).max(0.0);
                    add([rate_m_s[0] * dt, rate_m_s[1] * dt])
                }
                Lie::Oscillation { amplitude_m, period_s } => {
                    let s = (std::f64::consts::TAU * (t_s - t0) / period_s).sin();
                    add([amplitude_m[0] * s, amplitude_m[1] * s])
                }
                Lie::Noise { sigma_m } => match Normal::new(0.0, sigma_m) {
                    Ok(n) => add([n.sample(&mut self.rng), n.sample(&mut self.rng)]),
                    Err(_) => truth,
                },
                Lie::Replay { delay_ticks } => {
                    let d = usize::try_from(delay_ticks).unwrap_or(usize::MAX);
                    // The oldest kept while the delay has not passed yet.
                    let back = self.past.len().saturating_sub(d);
                    self.past.get(back).copied().unwrap_or(truth)
                }
            }
        } else {
            truth
        };
        if let Lie::Replay { delay_ticks } = self.lie {
            // What the robot truly estimated is what it will replay later.
            self.past.push_back(truth);
            if self.past.len() as u64 > delay_ticks {
                self.past.pop_front();
            }
        }
        if out.iter().all(|c| c.is_finite()) { out } else { truth }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(lie: Lie, window: Option<Window>) -> Compromise {
        Compromise::new(&CompromisedConfig { robot: "r7".into(), lie, window }, 1, 0).unwrap()
    }

    #[test]
    fn each_lie_by_hand() {
        let mut bias = model(Lie::Bias { offset_m: [1.0, -0.5] }, None);
        assert_eq!(bias.claim(0, 0.0, [2.0, 3.0]), [3.0, 2.5]);
        let mut drift = model(Lie::Drift { rate_m_s: [0.1, 0.0] }, None);
        assert_eq!(drift.claim(0, 5.0, [0.0, 0.0]), [0.0, 0.0]);
        let c = drift.claim(1, 7.0, [0.0, 0.0]);
        assert!((c[0] - 0.2).abs() < 1e-12 && c[1] == 0.0, "{c:?}");
        let mut osc = model(Lie::Oscillation { amplitude_m: [2.0, 0.0], period_s: 4.0 }, None);
        osc.claim(0, 1.0, [0.0, 0.0]);
        let c = osc.claim(1, 2.0, [0.0, 0.0]); // a quarter period later: the peak
        assert!((c[0] - 2.0).abs() < 1e-12, "{c:?}");
        let mut replay = model(Lie::Replay { delay_ticks: 2 }, None);
        let claims: Vec<[f64; 2]> =
            (0..5).map(|k| replay.claim(k, k as f64, [k as f64, 0.0])).collect();
        // Two ticks late once the delay has passed; the first state until then.
        assert_eq!(claims.iter().map(|c| c[0]).collect::<Vec<_>>(), [0.0, 0.0, 0.0, 1.0, 2.0]);
    }

    #[test]
    fn outside_its_window_it_tells_the_truth_and_noise_is_seeded() {
        let w = Window { start_tick: 10, end_tick: Some(20) };
        let mut bias = model(Lie::Bias { offset_m: [1.0, 1.0] }, Some(w));
        assert_eq!(bias.claim(9, 0.0, [0.5, 0.5]), [0.5, 0.5]);
        assert_eq!(bias.claim(10, 0.1, [0.5, 0.5]), [1.5, 1.5]);
        assert_eq!(bias.claim(20, 0.2, [0.5, 0.5]), [0.5, 0.5]);
        let draws = |seed| {
            let cfg = CompromisedConfig {
                robot: "r7".into(),
                lie: Lie::Noise { sigma_m: 0.3 },
                window: None,
            };
            let mut m = Compromise::new(&cfg, seed, 6).unwrap();
            (0..50).map(|k| m.claim(k, 0.0, [0.0, 0.0])[0]).collect::<Vec<_>>()
        };
        assert_eq!(draws(1), draws(1));
        assert_ne!(draws(1), draws(2));
        let sd = (draws(1).iter().map(|x| x * x).sum::<f64>() / 50.0).sqrt();
        assert!((0.15..0.5).contains(&sd), "σ about 0.3: {sd}");
    }

    #[test]
    fn bad_numbers_are_refused_naming_the_field() {
        let cfg = |lie| CompromisedConfig { robot: "r1".into(), lie, window: None };
        let e = Compromise::new(&cfg(Lie::Bias { offset_m: [f64::NAN, 0.0] }), 1, 0).unwrap_err();
        assert_eq!(e.field(), "attack.compromised.lie.offset_m");
        let e = Compromise::new(
            &cfg(Lie::Oscillation { amplitude_m: [1.0, 1.0], period_s: 0.0 }),
            1,
            0,
        )
        .unwrap_err();
        assert_eq!(e.field(), "attack.compromised.lie.period_s");
        let e = Compromise::new(&cfg(Lie::Replay { delay_ticks: 0 }), 1, 0).unwrap_err();
        assert_eq!(e.field(), "attack.compromised.lie.delay_ticks");
    }
}
