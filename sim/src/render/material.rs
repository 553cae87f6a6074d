//! Surface appearance: procedural textures (value noise, tiles, stripes) and the look of each
//! kind of surface, all pure functions of the hit point and the [`Style`] so that a frame is a
//! function of the scene alone.

use nalgebra::Vector3;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Linear RGB in [0, 1].
pub(crate) type Rgb = Vector3<f64>;

/// How a frame looks: lighting, textures, colours, optics. One `Style` is drawn per run (or per
/// dataset image) from a seed; every field is a plain number so a style can be written down.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Style {
    /// Direction the sunlight travels, W (normalised on use).
    pub sun_dir: [f64; 3],
    /// Direct light intensity.
    pub sun: f64,
    /// Ambient light intensity.
    pub ambient: f64,
    /// Floor tile colours (two, alternating), linear RGB.
    pub floor: [[f64; 3]; 2],
    /// Floor tile edge, m.
    pub tile_m: f64,
    /// Wall base colour, linear RGB.
    pub wall: [f64; 3],
    /// The landmark's body colour (the jackal's yellow, varied), linear RGB.
    pub body: [f64; 3],
    /// Strength of the texture noise on every surface, 0 = flat colours.
    pub grain: f64,
    /// Seed of the texture noise (moves the pattern, not its statistics).
    pub texture_seed: u32,
    /// Box blur radius in pixels (0 = sharp): defocus and motion.
    pub blur_px: u32,
    /// Standard deviation of the per-pixel sensor noise, in 0–255 units.
    pub noise_sigma: f64,
    /// Exposure gain applied before the 8-bit conversion.
    pub exposure: f64,
}

impl Default for Style {
    /// The look of the experiments: an evenly lit lab with grey tiles and a yellow landmark.
    fn default() -> Self {
        Self {
            sun_dir: [0.3, 0.5, -1.0],
            sun: 0.65,
            ambient: 0.45,
            floor: [[0.42, 0.42, 0.40], [0.30, 0.31, 0.33]],
            tile_m: 0.5,
            wall: [0.62, 0.64, 0.66],
            body: [0.85, 0.62, 0.05],
            grain: 0.08,
            texture_seed: 7,
            blur_px: 0,
            noise_sigma: 2.0,
            exposure: 1.0,
        }
    }
}

impl Style {
    /// A random look for training images: light from anywhere above, floors and walls of any
    /// dull colour, the body's yellow shifted, blur up to 2 px, noise up to 6 units.
    pub fn random(rng: &mut impl Rng) -> Self {
        let mut dull = |lo: f64, hi: f64| -> [f64; 3] {
            let base = rng.random_range(lo..hi);
            [0, 1, 2].map(|_| (base + rng.random_range(-0.08..0.08)).clamp(0.02, 0.95))
        };
        let floor = [dull(0.1, 0.7), dull(0.1, 0.7)];
        let wall = dull(0.2, 0.9);
        let sun_dir = [
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.0..1.0),
            rng.random_range(-1.5..-0.3),
        ];
        Self {
            sun_dir,
            sun: rng.random_range(0.2..1.0),
            ambient: rng.random_range(0.2..0.6),
            floor,
            tile_m: rng.random_range(0.2..1.2),
            wall,
            body: [
                rng.random_range(0.7..0.95),
                rng.random_range(0.45..0.75),
                rng.random_range(0.0..0.15),
            ],
            grain: rng.random_range(0.0..0.2),
            texture_seed: rng.random(),
            blur_px: rng.random_range(0..=2),
            noise_sigma: rng.random_range(0.0..6.0),
            exposure: rng.random_range(0.75..1.3),
        }
    }

    /// Checks the values (finite, in range), naming the first bad field.
    pub fn validate(&self) -> Result<(), String> {
        let finite = |name: &str, v: &[f64]| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(format!("{name}: must be finite"))
            }
        };
        finite("sun_dir", &self.sun_dir)?;
        if self.sun_dir.iter().map(|v| v * v).sum::<f64>() < 1e-12 {
            return Err("sun_dir: must not be zero".into());
        }
        for (name, v) in [("sun", self.sun), ("ambient", self.ambient), ("grain", self.grain)] {
            if !(v.is_finite() && (0.0..=4.0).contains(&v)) {
                return Err(format!("{name}: must be in [0, 4], got {v}"));
            }
        }
        let colours = [self.floor[0], self.floor[1], self.wall, self.body];
        if !colours.iter().flatten().all(|c| c.is_finite() && (0.0..=1.0).contains(c)) {
            return Err("floor, wall, body: colours must be in [0, 1]".into());
        }
        if !(self.tile_m.is_finite() && self.tile_m > 0.0) {
            return Err(format!("tile_m: must be > 0, got {}", self.tile_m));
        }
        if self.blur_px > 8 {
            return Err(format!("blur_px: at most 8, got {}", self.blur_px));
        }
        if !(self.noise_sigma.is_finite() && (0.0..=64.0).contains(&self.noise_sigma)) {
            return Err(format!("noise_sigma: must be in [0, 64], got {}", self.noise_sigma));
        }
        if !(self.exposure.is_finite() && self.exposure > 0.0 && self.exposure <= 4.0) {
            return Err(format!("exposure: must be in (0, 4], got {}", self.exposure));
        }
        Ok(())
    }

    /// The unit vector towards the sun.
    pub(crate) fn to_sun(&self) -> Vector3<f64> {
        let d = Vector3::from(self.sun_dir);
        -d / d.norm()
    }
}

/// `x.floor()` without the libm call (the baseline x86-64 target has no SSE4.1 `roundsd`, and
/// the floor texture takes six floors a pixel); exact for |x| < 2^63.
#[inline]
pub(crate) fn floor(x: f64) -> f64 {
    let t = x as i64 as f64;
    if t > x { t - 1.0 } else { t }
}

/// Integer hash to [0, 1): a few multiply-xorshift rounds (no table, no state).
fn hash(x: i64, y: i64, seed: u32) -> f64 {
    let mut h = (x as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (y as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
        ^ u64::from(seed).wrapping_mul(0x1656_67B1_9E37_79F9);
    h ^= h >> 31;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 29;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Smooth value noise in [0, 1) at (u, v), one lattice cell per unit.
pub(crate) fn value_noise(u: f64, v: f64, seed: u32) -> f64 {
    let (x0, y0) = (floor(u), floor(v));
    let (fx, fy) = (u - x0, v - y0);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let (xi, yi) = (x0 as i64, y0 as i64);
    let a = hash(xi, yi, seed);
    let b = hash(xi + 1, yi, seed);
    let c = hash(xi, yi + 1, seed);
    let d = hash(xi + 1, yi + 1, seed);
    let top = a + (b - a) * sx;
    let bottom = c + (d - c) * sx;
    top + (bottom - top) * sy
}

/// Two octaves of value noise, centred on 0 (about ±0.5).
pub(crate) fn grain(u: f64, v: f64, seed: u32) -> f64 {
    0.65 * value_noise(u, v, seed) + 0.35 * value_noise(2.7 * u, 2.7 * v, seed ^ 0x5bd1) - 0.5
}

/// The floor at W point (x, y) is alternating tiles with dark grout and noise; its smooth part
/// there is the grain factor that multiplies a tile's colour.
pub(crate) fn floor_grain(style: &Style, x: f64, y: f64) -> f64 {
    1.0 + style.grain * 2.0 * grain(x * 6.0, y * 6.0, style.texture_seed)
}

/// The floor's albedo at (x, y) given its grain factor there (exact, or interpolated by an
/// engine that samples the smooth part sparsely): the tiles and grout are sharp, so per point.
pub(crate) fn floor_albedo_with(style: &Style, x: f64, y: f64, g: f64) -> Rgb {
    floor_albedo_in_tiles(style, x / style.tile_m, y / style.tile_m, g)
}

/// [`floor_albedo_with`] at (u, v) in tile units (x / tile_m, y / tile_m).
#[inline(always)]
pub(crate) fn floor_albedo_in_tiles(style: &Style, u: f64, v: f64, g: f64) -> Rgb {
    let (iu, iv) = (floor(u), floor(v));
    let parity = ((iu as i64 + iv as i64) & 1) as usize;
    let base = Vector3::from(style.floor[parity]);
    let (fu, fv) = (u - iu, v - iv);
    let grout = fu.min(1.0 - fu).min(fv.min(1.0 - fv)) < 0.02;
    if grout { base * 0.55 } else { base * g }
}

/// The ceiling: plain light grey.
#[inline(always)]
pub(crate) fn ceiling() -> Rgb {
    Vector3::new(0.8, 0.8, 0.8) * 0.9
}

/// A wall's smooth parts at W point p on face `face`: a skirting band, a mid stripe and a
/// mottled plaster pattern make a wall, different per wall so that walls do not repeat; these
/// are the plaster's mottling factor and the panels' noise (a panel
/// where it exceeds 0.72).
pub(crate) fn wall_fields(style: &Style, p: &Vector3<f64>, face: u8) -> [f64; 2] {
    let along = if face < 2 { p.y } else { p.x };
    let seed = style.texture_seed ^ (u32::from(face) * 0x9e37);
    let mottled = 1.0 + style.grain * 2.5 * grain(along * 1.5, p.z * 1.5, seed);
    [mottled, value_noise(along * 0.4, 0.0, seed ^ 0x77)]
}

/// A wall's albedo at p given its smooth parts ([`wall_fields`], exact or interpolated).
#[inline(always)]
pub(crate) fn wall_with(style: &Style, p: &Vector3<f64>, mottled: f64, panel: f64) -> Rgb {
    let base = Vector3::from(style.wall);
    let shade = if p.z < 0.0 {
        0.35
    } else if (1.1..1.25).contains(&p.z) {
        0.7
    } else {
        1.0
    };
    // Doors and posters: a few darker panels along each wall.
    let panel = panel > 0.72 && p.z < 2.0;
    base * mottled * shade * if panel { 0.6 } else { 1.0 }
}

/// The landmark body's albedo at box-local point `local` (half extents `half`): the jackal's
/// yellow top half, a black lower band, and a dark front panel, with grain.
pub(crate) fn body(style: &Style, local: &Vector3<f64>, half: &Vector3<f64>, face: u8) -> Rgb {
    let yellow = Vector3::from(style.body);
    let black = Vector3::new(0.04, 0.04, 0.045);
    let rel_z = local.z / half.z;
    let g = 1.0
        + style.grain * grain(local.x * 20.0, local.z * 20.0 + local.y * 20.0, style.texture_seed);
    let base = if rel_z < -0.25 {
        black
    } else if face == 5 {
        // The top: yellow with a dark sensor plate in the middle.
        if local.x.abs() < 0.35 * half.x && local.y.abs() < 0.4 * half.y {
            black * 2.0
        } else {
            yellow
        }
    } else if (face == 2 || face == 3) && local.x.abs() < 0.3 * half.x && rel_z > 0.1 && rel_z < 0.7
    {
        // Front and back: a dark panel (the jackal's bumper plate).
        black * 1.5
    } else {
        yellow
    };
    base * g
}

/// A wheel: black rubber with faint grain.
pub(crate) fn wheel(style: &Style, local: &Vector3<f64>) -> Rgb {
    Vector3::new(0.03, 0.03, 0.03) * (1.0 + style.grain * grain(local.y * 40.0, local.z * 40.0, 3))
}

/// A drone: white-grey shell with four dark propeller guards at the corners.
pub(crate) fn drone(local: &Vector3<f64>, half: &Vector3<f64>) -> Rgb {
    let (rx, ry) = (local.x.abs() / half.x, local.y.abs() / half.y);
    if rx > 0.55 && ry > 0.55 {
        Vector3::new(0.12, 0.12, 0.13)
    } else if local.z < 0.0 {
        Vector3::new(0.35, 0.36, 0.38)
    } else {
        Vector3::new(0.82, 0.83, 0.85)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn fast_floor_matches_std() {
        let mut x = -1000.0_f64;
        let mut values =
            vec![0.0, -0.0, 0.5, 1.5, 2.5, -0.5, -1.0, 1.0, 0.49999999999999994, 4094.5];
        while x < 1000.0 {
            values.push(x);
            x += 0.123_456_7;
        }
        for v in values {
            assert_eq!(floor(v), v.floor(), "floor({v})");
        }
    }

    #[test]
    fn value_noise_is_bounded_continuous_and_seeded() {
        for i in 0..200 {
            let u = i as f64 * 0.137;
            let n = value_noise(u, 0.3 * u, 5);
            assert!((0.0..1.0).contains(&n));
            let m = value_noise(u + 1e-6, 0.3 * u, 5);
            assert!((n - m).abs() < 1e-4, "continuous at {u}");
        }
        assert_ne!(value_noise(0.5, 0.5, 1), value_noise(0.5, 0.5, 2));
    }

    #[test]
    fn random_styles_are_valid_and_vary() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let a = Style::random(&mut rng);
        let b = Style::random(&mut rng);
        assert_ne!(a, b);
        for _ in 0..500 {
            Style::random(&mut rng).validate().expect("a drawn style is valid");
        }
        Style::default().validate().expect("default is valid");
        let bad = Style { exposure: f64::NAN, ..Style::default() };
        assert!(bad.validate().unwrap_err().contains("exposure"));
    }
}
