//! One directed link's state, and the fate of each message sent over it.

use super::params::{Jitter, LinkParams, Loss};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Exp1, StandardNormal};

/// Why the medium dropped a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum DropCause {
    /// The loss law (independent or a Gilbert–Elliott burst).
    Loss,
    /// The link's rate limit: another message already went in this slot of 1 / rate_hz.
    RateLimit,
    /// The range law: too far (disc), or the logistic draw failed.
    Range,
    /// Cut outright, as a fault (a partition, an isolation) cuts a link; never a channel's own
    /// verdict.
    Cut,
}

impl DropCause {
    /// The name used in stats files and logs.
    pub fn as_str(self) -> &'static str {
        match self {
            DropCause::Loss => "loss",
            DropCause::RateLimit => "rate_limit",
            DropCause::Range => "range",
            DropCause::Cut => "cut",
        }
    }
}

/// What becomes of one message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fate {
    /// It arrives this long after it was sent, ns.
    Delivered {
        /// The delay, ns.
        delay_ns: u64,
    },
    /// It never arrives.
    Dropped(DropCause),
}

/// Words (u32) of the ChaCha8 stream each tick's message may use: the loss draw, the range
/// draw and the Gilbert–Elliott step (two words each), then the jitter draw, which may take
/// the rest of the 64-byte block.
const WORDS_PER_TICK: u128 = 16;

/// One directed link j → i: the Gilbert–Elliott state, stepped once per tick in tick order by
/// [`Channel::send`].
#[derive(Debug, Clone)]
pub struct Channel {
    rng: ChaCha8Rng,
    /// The next tick `send` may judge.
    next_tick: u64,
    /// The Gilbert–Elliott chain is in its bad state.
    bad: bool,
}

impl Channel {
    /// The link from robot `from` to robot `to` (config indices) of a medium seeded `seed`.
    pub fn new(seed: u64, from: usize, to: usize) -> Channel {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(((from as u64) << 32) | to as u64);
        Channel { rng, next_tick: 0, bad: false }
    }

    /// The next tick [`Channel::send`] can judge.
    pub fn next_tick(&self) -> u64 {
        self.next_tick
    }

    /// The fate of the message the sender sent at tick `k`: `sent_ns` and `previous_ns` are the
    /// run-clock times of ticks k and k − 1, `params_at` gives the link's parameters at a tick,
    /// `distance_m` the distance between the two robots at tick k (needed only when the
    /// parameters have a range law; None there counts as out of range).
    ///
    /// Ticks come in order, each once: one at or before a tick already judged returns None. The
    /// ticks skipped between calls step the Gilbert–Elliott chain with their own draws, so its
    /// state at tick k is the same whichever ticks were asked about.
    pub fn send(
        &mut self,
        k: u64,
        (previous_ns, sent_ns): (u64, u64),
        params_at: &dyn Fn(u64) -> LinkParams,
        distance_m: Option<f64>,
    ) -> Option<Fate> {
        if k < self.next_tick {
            return None;
        }
        for skipped in self.next_tick..k {
            if let Some(Loss::GilbertElliott(ge)) = params_at(skipped).loss {
                self.rng.set_word_pos(u128::from(skipped) * WORDS_PER_TICK + 4);
                let u: f64 = self.rng.random();
                self.bad = if self.bad { u >= ge.bad_to_good } else { u < ge.good_to_bad };
            }
        }
        self.next_tick = k + 1;
        let params = params_at(k);
        self.rng.set_word_pos(u128::from(k) * WORDS_PER_TICK);
        let u_loss: f64 = self.rng.random();
        let u_range: f64 = self.rng.random();
        let u_chain: f64 = self.rng.random();
        let lost = match params.loss {
            None => false,
            Some(Loss::Bernoulli(p)) => u_loss < p,
            Some(Loss::GilbertElliott(ge)) => {
                let p = if self.bad { ge.loss_bad } else { ge.loss_good };
                self.bad =
                    if self.bad { u_chain >= ge.bad_to_good } else { u_chain < ge.good_to_bad };
                u_loss < p
            }
        };
        if let Some(rate) = params.rate_hz
            && k > 0
            && slot(sent_ns, rate) == slot(previous_ns, rate)
        {
            return Some(Fate::Dropped(DropCause::RateLimit));
        }
        if lost {
            return Some(Fate::Dropped(DropCause::Loss));
        }
        if let Some(range) = params.range {
            let ratio = distance_m.map_or(0.0, |d| range.delivery_ratio(d));
            if u_range >= ratio {
                return Some(Fate::Dropped(DropCause::Range));
            }
        }
        let jitter_s = params.jitter.map_or(0.0, |j| self.jitter(j));
        let delay_s = (params.delay_s + jitter_s).max(0.0);
        Some(Fate::Delivered { delay_ns: (delay_s * 1e9).round() as u64 })
    }

    fn jitter(&mut self, j: Jitter) -> f64 {
        match j {
            Jitter::Uniform { scale_s } => (self.rng.random::<f64>() * 2.0 - 1.0) * scale_s,
            Jitter::Normal { scale_s } => {
                let z: f64 = StandardNormal.sample(&mut self.rng);
                z.clamp(-4.0, 4.0) * scale_s
            }
            Jitter::Exponential { scale_s } => {
                let e: f64 = Exp1.sample(&mut self.rng);
                e.min(10.0) * scale_s
            }
        }
    }
}

/// The rate limiter's slot of a time: a policer that lets the first message of each interval
/// [n / rate, (n + 1) / rate) of the run clock through, and needs no state.
fn slot(t_ns: u64, rate_hz: f64) -> u64 {
    (t_ns as f64 * 1e-9 * rate_hz).floor() as u64
}
