//! Bin(n, p) schedules and the seeded random streams of the models.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Model ids: each model draws from its own ChaCha stream, keyed by (seed, stream, model id),
/// so enabling one model never shifts another model's random numbers.
pub(crate) mod model_id {
    pub const MISCLASSIFICATION_SCHEDULE: u64 = 1;
    pub const SPURIOUS_SCHEDULE: u64 = 2;
    pub const SPURIOUS_CORNERS: u64 = 3;
    pub const BIAS_SCHEDULE: u64 = 4;
    pub const LATENCY: u64 = 5;
}

/// The ChaCha8 generator of one model of one target of one run: the 256-bit key is
/// `seed ‖ stream ‖ model id ‖ "advswarm"` (little-endian), so every (seed, stream, model)
/// gets an independent, platform-independent sequence.
pub(crate) fn model_rng(seed: u64, stream: u64, model: u64) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    key[0..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&stream.to_le_bytes());
    key[16..24].copy_from_slice(&model.to_le_bytes());
    key[24..32].copy_from_slice(b"advswarm");
    ChaCha8Rng::from_seed(key)
}

/// Positions a per-tick generator at the start of tick `tick`'s draws: ChaCha stream (nonce)
/// = tick, word 0. The draws of a tick therefore depend only on (seed, stream, model, tick),
/// never on earlier messages or on how many draws earlier ticks made.
pub(crate) fn seek_tick(rng: &mut ChaCha8Rng, tick: u64) {
    rng.set_stream(tick);
    rng.set_word_pos(0);
}

/// n Bernoulli(p) trials spread over a run of K ticks: trial j covers the ticks k with
/// ⌊k·n/K⌋ = j; ticks ≥ K use the last trial. All trials are drawn when the schedule is made.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AttackSchedule {
    trials: Vec<bool>,
    ticks: u64,
}

impl AttackSchedule {
    /// Draws `n` trials (1 ≤ n ≤ `ticks`, checked by the caller) with one uniform each from
    /// `rng`: trial active iff u < p.
    pub(crate) fn draw(n: u64, p: f64, ticks: u64, rng: &mut ChaCha8Rng) -> AttackSchedule {
        let trials = (0..n).map(|_| rng.random::<f64>() < p).collect();
        AttackSchedule { trials, ticks }
    }

    /// Index of the trial that covers `tick`.
    pub fn trial_of(&self, tick: u64) -> usize {
        let n = self.trials.len() as u64;
        if tick >= self.ticks {
            return self.trials.len() - 1;
        }
        let j = (u128::from(tick) * u128::from(n) / u128::from(self.ticks)) as u64;
        j.min(n - 1) as usize
    }

    /// Whether the schedule is active at `tick`.
    pub fn is_active(&self, tick: u64) -> bool {
        self.trials[self.trial_of(tick)]
    }

    /// The trials, in order.
    pub fn trials(&self) -> &[bool] {
        &self.trials
    }
}
