//! The parameters of one directed link, as the `[network.links]` section gives them.

use serde::{Deserialize, Serialize};

/// How messages are lost, before range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Loss {
    /// Each message is lost with this probability, independently of the others.
    Bernoulli(f64),
    /// Bursts of loss: a two-state Markov chain stepped once a tick.
    GilbertElliott(GilbertElliott),
}

/// The Gilbert–Elliott channel: a good and a bad state, each with its own loss probability;
/// the chain starts good and moves once a tick. Its long-run loss rate is
/// (b·loss_good + g·loss_bad) / (g + b) with g = `good_to_bad`, b = `bad_to_good`, and a bad
/// spell lasts 1 / b ticks on average.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GilbertElliott {
    /// Probability per tick of going from the good state to the bad one.
    pub good_to_bad: f64,
    /// Probability per tick of going from the bad state back to the good one.
    pub bad_to_good: f64,
    /// Loss probability in the good state (default 0).
    #[serde(default)]
    pub loss_good: f64,
    /// Loss probability in the bad state (default 1).
    #[serde(default = "one")]
    pub loss_bad: f64,
}

fn one() -> f64 {
    1.0
}

impl GilbertElliott {
    /// The long-run fraction of messages lost.
    pub fn stationary_loss(&self) -> f64 {
        let (g, b) = (self.good_to_bad, self.bad_to_good);
        if g + b == 0.0 {
            return self.loss_good; // the chain never leaves the good state it starts in
        }
        (b * self.loss_good + g * self.loss_bad) / (g + b)
    }
}

impl Loss {
    /// The long-run fraction of messages this law loses.
    pub fn mean(&self) -> f64 {
        match self {
            Loss::Bernoulli(p) => *p,
            Loss::GilbertElliott(ge) => ge.stationary_loss(),
        }
    }
}

/// The random part of a delay, added to the fixed `delay_s` (the sum is clamped at 0). Each
/// law is bounded, so that a receiver knows how long to keep a message that may still arrive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "law", rename_all = "snake_case", deny_unknown_fields)]
pub enum Jitter {
    /// Uniform on [−scale_s, +scale_s].
    Uniform {
        /// Half-width, s.
        scale_s: f64,
    },
    /// Normal with standard deviation scale_s, cut at ±4 σ.
    Normal {
        /// Standard deviation, s.
        scale_s: f64,
    },
    /// Exponential with mean scale_s (only ever later), cut at 10 means.
    Exponential {
        /// Mean, s.
        scale_s: f64,
    },
}

impl Jitter {
    /// The law's scale, s.
    pub fn scale_s(&self) -> f64 {
        match *self {
            Jitter::Uniform { scale_s } | Jitter::Normal { scale_s } => scale_s,
            Jitter::Exponential { scale_s } => scale_s,
        }
    }

    /// The largest value the law can add, s.
    pub fn max_s(&self) -> f64 {
        match *self {
            Jitter::Uniform { scale_s } => scale_s,
            Jitter::Normal { scale_s } => 4.0 * scale_s,
            Jitter::Exponential { scale_s } => 10.0 * scale_s,
        }
    }
}

/// How delivery depends on the distance d between the two robots' true positions at the tick
/// the message was sent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Range {
    /// Delivered when d ≤ R, never beyond.
    Disc {
        /// The radius R, m.
        disc_m: f64,
    },
    /// Delivered with probability 1 / (1 + exp((d − d50) / width)): ½ at d50, falling from
    /// 88 % to 12 % over d50 ± 2·width.
    Logistic {
        /// The distance at which half the messages arrive, m.
        d50_m: f64,
        /// How sharply the ratio falls, m (> 0).
        width_m: f64,
    },
}

impl Range {
    /// The probability that a message over distance `d_m` arrives (before loss).
    pub fn delivery_ratio(&self, d_m: f64) -> f64 {
        match *self {
            Range::Disc { disc_m } => f64::from(u8::from(d_m <= disc_m)),
            Range::Logistic { d50_m, width_m } => 1.0 / (1.0 + ((d_m - d50_m) / width_m).exp()),
        }
    }
}

/// One directed link's parameters over a span of ticks. The default is a perfect link: no
/// loss, no delay, no limit, any range.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LinkParams {
    /// The loss law; None = nothing lost.
    pub loss: Option<Loss>,
    /// The fixed part of the delay, s.
    pub delay_s: f64,
    /// The random part of the delay; None = none.
    pub jitter: Option<Jitter>,
    /// At most this many messages a second pass: the first sent in each slot [n / rate_hz,
    /// (n + 1) / rate_hz) of the run clock, the others of the slot are dropped; None = no limit.
    pub rate_hz: Option<f64>,
    /// The range law; None = every distance.
    pub range: Option<Range>,
}

impl LinkParams {
    /// Whether the link is perfect: it changes nothing.
    pub fn is_perfect(&self) -> bool {
        self.loss.is_none_or(|l| l.mean() == 0.0)
            && self.delay_s == 0.0
            && self.jitter.is_none_or(|j| j.scale_s() == 0.0)
            && self.rate_hz.is_none()
            && self.range.is_none()
    }

    /// The longest delay a message can have, s.
    pub fn max_delay_s(&self) -> f64 {
        (self.delay_s + self.jitter.map_or(0.0, |j| j.max_s())).max(0.0)
    }

    /// Every value checked, with the failing field named (relative to the link's own table).
    ///
    /// # Errors
    /// A probability outside [0, 1], a negative or non-finite delay or scale, a rate or a
    /// width that is not positive, a negative radius.
    pub fn validate(&self) -> Result<(), String> {
        let prob = |name: &str, p: f64| {
            if (0.0..=1.0).contains(&p) {
                Ok(())
            } else {
                Err(format!("{name} = {p}: a probability must be in [0, 1]"))
            }
        };
        match self.loss {
            None => {}
            Some(Loss::Bernoulli(p)) => prob("loss", p)?,
            Some(Loss::GilbertElliott(ge)) => {
                prob("loss.good_to_bad", ge.good_to_bad)?;
                prob("loss.bad_to_good", ge.bad_to_good)?;
                prob("loss.loss_good", ge.loss_good)?;
                prob("loss.loss_bad", ge.loss_bad)?;
            }
        }
        let non_negative = |name: &str, x: f64| {
            if x.is_finite() && x >= 0.0 {
                Ok(())
            } else {
                Err(format!("{name} = {x}: must be finite and >= 0"))
            }
        };
        let positive = |name: &str, x: f64| {
            if x.is_finite() && x > 0.0 {
                Ok(())
            } else {
                Err(format!("{name} = {x}: must be finite and > 0"))
            }
        };
        non_negative("delay_s", self.delay_s)?;
        if let Some(j) = self.jitter {
            non_negative("jitter.scale_s", j.scale_s())?;
        }
        if let Some(r) = self.rate_hz {
            positive("rate_hz", r)?;
        }
        match self.range {
            None => {}
            Some(Range::Disc { disc_m }) => non_negative("range.disc_m", disc_m)?,
            Some(Range::Logistic { d50_m, width_m }) => {
                non_negative("range.d50_m", d50_m)?;
                positive("range.width_m", width_m)?;
            }
        }
        Ok(())
    }
}
