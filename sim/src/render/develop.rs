//! Development, shared by both engines: a linear colour becomes a pixel's bytes through the
//! exposure, the sRGB curve and the sensor's noise.
//!
//! The noise is a camera's read noise, added after the curve in 0–255 units: triangular (the sum
//! of two 5-bit uniforms, centred) with the style's standard deviation, independent per pixel
//! and channel, a pure function of (noise seed, pixel, channel). Every step is a 32-bit lane
//! operation (one multiply-xorshift hash a pixel, a table read for the curve, float
//! rounding by the 2²³ trick), so a row of pixels develops as SIMD lanes with exactly the bits
//! one pixel develops alone: [`Developer::lanes`] and [`Developer::pixel`] are the same code.

use super::material::Style;

/// Pixels developed together: one raster cell row.
pub(super) const LANES: usize = 8;

/// Entries of the sRGB table: linear [0, 1] quantised to 4096 steps.
pub(super) const CURVE_STEPS: usize = 4096;

/// The sRGB curve as bytes, one per quantised linear level.
pub(super) fn srgb_table() -> Box<[u8; CURVE_STEPS]> {
    let mut table = Box::new([0u8; CURVE_STEPS]);
    for (i, out) in table.iter_mut().enumerate() {
        let l = i as f64 / (CURVE_STEPS - 1) as f64;
        let s = if l <= 0.003_130_8 { 12.92 * l } else { 1.055 * l.powf(1.0 / 2.4) - 0.055 };
        *out = (s * 255.0).round().clamp(0.0, 255.0) as u8;
    }
    table
}

/// One frame's development: the curve, the exposure folded into its index, and the noise.
pub(super) struct Developer<'a> {
    srgb: &'a [u8; CURVE_STEPS],
    /// exposure · 4095: a linear value times this is its curve index.
    scale: f32,
    /// The noise per unit of (a + b − 31), a and b the two 5-bit uniforms: σ·√6 / 32 (a
    /// triangular variable on [−1, 1) has variance 1/6). Zero without noise.
    step: f32,
    seed: u32,
}

impl<'a> Developer<'a> {
    /// The development of one frame of `style`, its noise seeded by `seed`.
    pub(super) fn new(srgb: &'a [u8; CURVE_STEPS], style: &Style, seed: u64) -> Self {
        Self {
            srgb,
            scale: (style.exposure * (CURVE_STEPS - 1) as f64) as f32,
            step: (style.noise_sigma * 6f64.sqrt() / 32.0) as f32,
            seed: (seed ^ (seed >> 32)) as u32,
        }
    }

    /// Pixel `i`'s hash: ten bits of noise a channel.
    #[inline(always)]
    fn hash(&self, i: u32) -> u32 {
        lowbias32(self.seed ^ i.wrapping_mul(0x9E37_79B9))
    }

    /// Channel `ch` of a pixel of hash `h` from its linear value `l`.
    #[allow(clippy::manual_clamp, reason = "max and min send NaN to a bound and vectorize")]
    #[inline(always)]
    fn channel(&self, l: f32, h: u32, ch: u32) -> u32 {
        // Below 2^23, x + 2^23 holds round(x) (half to even) in its low mantissa bits; max and
        // min (not clamp) send a NaN to 0 and keep every step a lane operation.
        let x = (l * self.scale).max(0.0).min((CURVE_STEPS - 1) as f32) + TWO_23;
        let level = f32::from(self.srgb[(x.to_bits() & 0xfff) as usize]);
        // Ten bits of the pixel's hash a channel: two 5-bit uniforms (a + b − 31 is centred).
        let h = h >> (10 * ch);
        let ab = (h & 0x1f) + ((h >> 5) & 0x1f);
        // round(level + n) = level + round(n), the level being whole: round half up.
        let offset = floor_f32((ab as i32 - 31) as f32 * self.step + 0.5);
        ((level + offset).max(0.0).min(255.0) + TWO_23).to_bits() & 0xff
    }

    /// Pixel `i`'s bytes from its linear colour.
    #[inline(always)]
    pub(super) fn pixel(&self, rgb: [f32; 3], i: usize) -> [u8; 3] {
        let h = self.hash(i as u32);
        [0, 1, 2].map(|ch| self.channel(rgb[ch as usize], h, ch) as u8)
    }

    /// Pixels `i0`, …, `i0 + n − 1` (n ≤ [`LANES`]) from their linear colours, channel by
    /// channel, into `out` (3n bytes, interleaved): the same bytes as [`Self::pixel`] on each.
    #[inline(always)]
    pub(super) fn lanes(&self, rgb: &[[f32; LANES]; 3], i0: usize, out: &mut [u8]) {
        let Some(out) = out.get_mut(..3 * LANES) else { return };
        // Each pixel as one word r | g << 8 | b << 16, lane-wise; then the words' first three
        // bytes in order (bytes gathered per channel on the stack stall on store forwarding).
        let mut hashes = [0u32; LANES];
        for (j, h) in hashes.iter_mut().enumerate() {
            *h = self.hash((i0 + j) as u32);
        }
        let mut words = [0u32; LANES];
        for (ch, lane_colour) in rgb.iter().enumerate() {
            for j in 0..LANES {
                words[j] |= self.channel(lane_colour[j], hashes[j], ch as u32) << (8 * ch);
            }
        }
        for (px, word) in out.chunks_exact_mut(3).zip(words) {
            px.copy_from_slice(&word.to_le_bytes()[..3]);
        }
    }

    /// A whole linear frame into `out` (3 bytes a pixel).
    pub(super) fn frame(&self, linear: &[[f32; 3]], out: &mut [u8]) {
        for (i, (px, dst)) in linear.iter().zip(out.chunks_exact_mut(3)).enumerate() {
            dst.copy_from_slice(&self.pixel(*px, i));
        }
    }
}

/// A 32-bit integer hash with low bias (two multiply-xorshift rounds; Wellons' "lowbias32").
#[inline(always)]
fn lowbias32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

/// 2²³: a float in [2²³, 2²⁴) has unit spacing, so adding it rounds to a whole number.
const TWO_23: f32 = 8_388_608.0;

/// 1.5 · 2²³: adding and subtracting it rounds any |x| < 2²² to the nearest whole number.
const ROUNDER: f32 = 12_582_912.0;

/// ⌊x⌋ for |x| < 2²², in float operations only (the saturating `as i32` of Rust does not
/// vectorize; these do, on SSE2 too).
#[inline(always)]
pub(super) fn floor_f32(x: f32) -> f32 {
    let r = (x + ROUNDER) - ROUNDER;
    if r > x { r - 1.0 } else { r }
}

/// The lowest bit of the whole number `n` (|n| < 2²²), from its bits after [`ROUNDER`]: 1 odd,
/// 0 even (a lane-wise integer, where a bool would cost a mask conversion).
#[inline(always)]
pub(super) fn parity(n: f32) -> u32 {
    (n + ROUNDER).to_bits() & 1
}

#[cfg(test)]
mod tests {
    use super::*;

    fn developer(table: &[u8; CURVE_STEPS], noise_sigma: f64, seed: u64) -> Developer<'_> {
        Developer::new(table, &Style { noise_sigma, ..Style::default() }, seed)
    }

    #[test]
    fn lanes_develop_the_bytes_each_pixel_develops_alone() {
        let table = srgb_table();
        let d = developer(&table, 2.0, 0xdead_beef_1234);
        let mut rgb = [[0f32; LANES]; 3];
        for (ch, lane) in rgb.iter_mut().enumerate() {
            for (j, l) in lane.iter_mut().enumerate() {
                *l = (j as f32 * 0.13 + ch as f32 * 0.07) % 1.1;
            }
        }
        let mut out = [0u8; 3 * LANES];
        d.lanes(&rgb, 1000, &mut out);
        for j in 0..LANES {
            let alone = d.pixel([rgb[0][j], rgb[1][j], rgb[2][j]], 1000 + j);
            assert_eq!(out[3 * j..3 * j + 3], alone, "pixel {j}");
        }
    }

    #[test]
    fn without_noise_a_level_is_the_curve_and_noise_has_the_asked_sigma() {
        let table = srgb_table();
        let quiet = developer(&table, 0.0, 1);
        // exposure 1: linear 0 → 0, 1 → 255, 0.5 → the curve's 188.
        assert_eq!(quiet.pixel([0.0, 1.0, 0.5], 7), [0, 255, 188]);
        assert_eq!(quiet.pixel([-3.0, 9.0, f32::NAN], 7)[..2], [0, 255]);
        let noisy = developer(&table, 3.0, 42);
        let n = 30_000;
        let (mut sum, mut sq) = (0.0, 0.0);
        for i in 0..n {
            let e = f64::from(noisy.pixel([0.5; 3], i)[1]) - 188.0;
            sum += e;
            sq += e * e;
        }
        let mean = sum / n as f64;
        let sigma = (sq / n as f64 - mean * mean).sqrt();
        // Rounding to whole levels adds 1/12 to the variance: √(9 + 1/12) = 3.01.
        assert!(mean.abs() < 0.05, "mean {mean}");
        assert!((sigma - 3.01).abs() < 0.06, "sigma {sigma}");
    }

    #[test]
    fn noise_differs_between_seeds_and_is_a_function_of_them() {
        let table = srgb_table();
        let (a, b) = (developer(&table, 2.0, 1), developer(&table, 2.0, 2));
        let frame = |d: &Developer| (0..500).map(|i| d.pixel([0.4; 3], i)).collect::<Vec<_>>();
        assert_eq!(frame(&a), frame(&developer(&table, 2.0, 1)));
        let same = frame(&a).iter().zip(frame(&b)).filter(|(x, y)| **x == *y).count();
        assert!(same < 250, "{same} of 500 pixels equal across seeds");
    }

    #[test]
    fn floor_and_parity_match_std() {
        for x in [-2.5f32, -1.0, -0.3, -0.0, 0.0, 0.3, 0.5, 1.0, 1.999, 2.5, 123.5, -1e6, 4e6] {
            let f = floor_f32(x);
            assert_eq!(f, x.floor(), "floor({x})");
            assert_eq!(i64::from(parity(f)), (x.floor() as i64).rem_euclid(2), "parity of {f}");
        }
    }
}
