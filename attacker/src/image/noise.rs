//! `noise`: bounded pixel noise under an L∞ budget.

use rand::{Rng, RngCore};

use super::frame::{Change, Meter, RgbFrame};
use crate::config::NoiseKind;

/// Pixels per batch of random numbers: large enough that the generator fills whole blocks,
/// small enough to stay in cache.
const BATCH_PIXELS: usize = 1024;

/// The integer budget ⌊eps⌋, in 0..=255; a non-finite or negative eps is 0 (no change).
pub(crate) fn budget(eps: f64) -> i16 {
    if eps.is_finite() { eps.clamp(0.0, 255.0).floor() as i16 } else { 0 }
}

/// Adds noise to every channel of every pixel: with e = ⌊eps⌋ (eps in 0–255 units), an integer
/// offset uniform on [−e, e] ([`NoiseKind::Uniform`]) or ±e with equal odds
/// ([`NoiseKind::Sign`]), then clamps to [0, 255]; so no channel moves by more than e.
///
/// The offsets come from `rng` in pixel order, one u32 per channel (uniform, mapped by
/// Lemire's multiply-shift: bias below 2⁻²³) or one bit per channel (sign), so the result is a
/// function of the generator's state and the frame alone.
pub fn apply_noise(
    frame: &mut RgbFrame<'_>,
    eps: f64,
    kind: NoiseKind,
    rng: &mut impl RngCore,
) -> Change {
    let e = budget(eps);
    let mut meter = Meter::default();
    if e == 0 {
        return meter.change;
    }
    let span = 2 * u64::from(e.unsigned_abs()) + 1;
    let mut words = [0u32; BATCH_PIXELS * 3];
    let mut bits = [0u8; BATCH_PIXELS * 3 / 8];
    for chunk in frame.data_mut().chunks_mut(BATCH_PIXELS * 3) {
        let n = chunk.len();
        // Offsets of this batch, one per channel.
        let offset = |i: usize, words: &[u32], bits: &[u8]| -> i16 {
            match kind {
                NoiseKind::Uniform => ((u64::from(words[i]) * span) >> 32) as i16 - e,
                NoiseKind::Sign => {
                    if bits[i / 8] >> (i % 8) & 1 == 1 {
                        e
                    } else {
                        -e
                    }
                }
            }
        };
        match kind {
            NoiseKind::Uniform => rng.fill(&mut words[..n]),
            NoiseKind::Sign => rng.fill_bytes(&mut bits[..n.div_ceil(8)]),
        }
        for (p, px) in chunk.chunks_exact_mut(3).enumerate() {
            let mut new = [0u8; 3];
            for (c, v) in new.iter_mut().enumerate() {
                let i = p * 3 + c;
                *v = (i16::from(px[c]) + offset(i, &words, &bits)).clamp(0, 255) as u8;
            }
            meter.set(px, new);
        }
    }
    meter.change
}
