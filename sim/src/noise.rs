//! Seeded random streams and the fixed bundles of draws each model consumes.
//!
//! Determinism: every number comes from a `ChaCha8Rng` (value-stable across platforms and
//! versions of `rand_chacha`). Drone i owns two streams of the world seed: 2i for its dynamics
//! noise and 2i + 1 for its sensors. The order in which the runtime senses or steps drones can
//! therefore not change any drone's numbers.
//!
//! Every model draws a fixed number of samples per call, whether or not they end up used (a
//! missed box, a zero σ): changing one noise setting or the visibility of one object leaves every
//! other realisation unchanged (common random numbers across experiments with the same seed).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Stream of drone `i`'s dynamics noise (process noise, gusts).
pub(crate) fn dynamics_rng(seed: u64, i: usize) -> ChaCha8Rng {
    stream(seed, 2 * i as u64)
}

/// Stream of drone `i`'s sensor noise (oracle camera, VIO, height).
pub(crate) fn sensing_rng(seed: u64, i: usize) -> ChaCha8Rng {
    stream(seed, 2 * i as u64 + 1)
}

fn stream(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// One standard normal draw.
pub(crate) fn normal(rng: &mut ChaCha8Rng) -> f64 {
    rng.sample(StandardNormal)
}

/// Three independent standard normal draws, x then y then z.
pub(crate) fn normal3(rng: &mut ChaCha8Rng) -> [f64; 3] {
    [normal(rng), normal(rng), normal(rng)]
}

/// The random numbers behind one potential oracle box: 2 uniforms in [0, 1) and 5 standard
/// normals, always drawn in this order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct BoxDraws {
    /// Compared with p_detect.
    pub detect: f64,
    /// Uniform confidence draw.
    pub conf_u: f64,
    /// Normal confidence draw.
    pub conf_n: f64,
    /// Centre x noise.
    pub x: f64,
    /// Centre y noise.
    pub y: f64,
    /// Relative width noise.
    pub w: f64,
    /// Relative height noise.
    pub h: f64,
}

impl BoxDraws {
    pub(crate) fn sample(rng: &mut ChaCha8Rng) -> Self {
        Self {
            detect: rng.random::<f64>(),
            conf_u: rng.random::<f64>(),
            conf_n: normal(rng),
            x: normal(rng),
            y: normal(rng),
            w: normal(rng),
            h: normal(rng),
        }
    }
}

/// The random numbers of one dynamics sub-step: white acceleration noise and gust innovations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct StepDraws {
    /// Standard normals of the acceleration noise (x, y, z).
    pub accel: [f64; 3],
    /// Standard normals of the gust's Ornstein–Uhlenbeck innovation (x, y, z).
    pub gust: [f64; 3],
}

impl StepDraws {
    pub(crate) fn sample(rng: &mut ChaCha8Rng) -> Self {
        Self { accel: normal3(rng), gust: normal3(rng) }
    }
}

/// Exact discretisation of the Ornstein–Uhlenbeck gust over `h` seconds:
/// g ← ρ g + σ √(1 − ρ²) ξ with ρ = e^{−h/τ}, so the stationary std stays σ for any sub-step.
pub(crate) fn gust_update(gust: &mut [f64; 3], sigma: f64, tau: f64, h: f64, xi: &[f64; 3]) {
    let rho = (-h / tau).exp();
    let k = sigma * (1.0 - rho * rho).max(0.0).sqrt();
    for (g, x) in gust.iter_mut().zip(xi) {
        *g = rho * *g + k * x;
    }
}
