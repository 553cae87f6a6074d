//! Random views for a detector's training set: where a camera may be when it sees the landmark
//! in our experiments (and where it should not see it), with other drones around and a random
//! [`Style`] per image.
//!
//! The distribution, wider than the experiments' so the detector generalises:
//! - the camera 0.7–6.5 m from the landmark, at 0.1–2.2 m above the floor, mostly in front of
//!   it (azimuth within ±70° of −y in 80 % of the images, anywhere otherwise);
//! - the heading points at the landmark up to ±35° off (so it lands anywhere in the frame and
//!   sometimes half out of it), and in 8 % of the images away from it (negatives);
//! - roll and pitch as a flying Tello tilts, up to ±8°;
//! - 0–4 other drones, 0.4–5 m in front of the camera.

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;

use super::{DronePose, Renderer, Style, View};

/// One training image's scene.
#[derive(Debug, Clone)]
pub struct Sample {
    /// The camera.
    pub view: View,
    /// The other drones.
    pub drones: Vec<DronePose>,
    /// The look.
    pub style: Style,
}

/// A heading `yaw` with roll and pitch as a flying Tello tilts, up to ±8° (drawn in that order).
fn in_flight(rng: &mut impl Rng, yaw: f64) -> UnitQuaternion<f64> {
    let tilt = 8f64.to_radians();
    UnitQuaternion::from_euler_angles(
        rng.random_range(-tilt..tilt),
        rng.random_range(-tilt..tilt),
        yaw,
    )
}

/// Draws one scene for `renderer`'s camera.
pub fn sample(renderer: &Renderer, rng: &mut impl Rng) -> Sample {
    use std::f64::consts::{FRAC_PI_2, PI};
    let distance = 0.7 + (6.5f64 - 0.7) * rng.random::<f64>().powf(1.3);
    let azimuth = if rng.random_bool(0.8) {
        -FRAC_PI_2 + rng.random_range(-70f64..70.0).to_radians()
    } else {
        rng.random_range(-PI..PI)
    };
    let height = rng.random_range(0.1..2.2) - 0.14;
    let position = Vector3::new(distance * azimuth.cos(), distance * azimuth.sin(), height);
    let at_landmark = (-position.y).atan2(-position.x);
    let yaw = if rng.random_bool(0.08) {
        at_landmark + rng.random_range(60f64..300.0).to_radians()
    } else {
        at_landmark + rng.random_range(-35f64..35.0).to_radians()
    };
    let tilt = 8f64.to_radians();
    let attitude = in_flight(rng, yaw);
    let view = View { position, r_wc: renderer.camera().r_wc(&attitude) };
    let n = rng.random_range(0..=4);
    let drones = (0..n)
        .map(|_| {
            let ahead = rng.random_range(0.4..5.0);
            let side = rng.random_range(-0.6..0.6) * ahead;
            let up = rng.random_range(-0.35..0.35) * ahead;
            let forward = attitude * Vector3::x();
            let left = attitude * Vector3::y();
            let p = position + forward * ahead + left * side + Vector3::z() * up;
            let p = Vector3::new(p.x, p.y, p.z.max(0.0));
            let att = UnitQuaternion::from_euler_angles(
                rng.random_range(-tilt..tilt),
                rng.random_range(-tilt..tilt),
                rng.random_range(-PI..PI),
            );
            DronePose { position: p, attitude: att }
        })
        .collect();
    Sample { view, drones, style: Style::random(rng) }
}

/// Draws one scene of the formation experiments' kind (Exp. 1 and the scenarios): the camera
/// 1–6 m in front of the landmark, up to 1.2 m to either side, 0.45–0.95 m above its centre,
/// heading along +y within ±6°, tilted as in flight (±8°), with 0–2 other drones beside it at the
/// same range, and a random [`Style`]. A training set drawn from [`sample`] and this together
/// teaches the box widths of the views the experiments fly, where depth is read from them.
pub fn sample_formation(renderer: &Renderer, rng: &mut impl Rng) -> Sample {
    use std::f64::consts::FRAC_PI_2;
    let position = Vector3::new(
        rng.random_range(-1.2..1.2),
        -rng.random_range(1.0..6.0),
        rng.random_range(0.45..0.95),
    );
    let yaw = FRAC_PI_2 + rng.random_range(-6f64..6.0).to_radians();
    let attitude = in_flight(rng, yaw);
    let view = View { position, r_wc: renderer.camera().r_wc(&attitude) };
    let n = rng.random_range(0..=2);
    let drones = (0..n)
        .map(|_| {
            let side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let p = position
                + Vector3::new(
                    side * rng.random_range(0.5..1.5),
                    rng.random_range(-0.4..0.4),
                    rng.random_range(-0.1..0.1),
                );
            let att =
                UnitQuaternion::from_euler_angles(0.0, 0.0, yaw + rng.random_range(-0.2..0.2));
            DronePose { position: p, attitude: att }
        })
        .collect();
    Sample { view, drones, style: Style::random(rng) }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::render::{LANDMARK_CLASS, RenderConfig};
    use advswarm_agent::camera::PinholeCamera;
    use rand::SeedableRng;

    /// The reference camera, the default room and the oracle's object sizes.
    fn reference_renderer() -> Renderer {
        Renderer::new(
            PinholeCamera::reference(),
            RenderConfig::default(),
            [0.47, 0.28],
            [0.175, 0.041],
        )
        .expect("valid")
    }

    #[test]
    fn most_samples_see_the_landmark_and_some_do_not() {
        let r = reference_renderer();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let (mut seen, mut drones, n) = (0, 0, 40);
        let mut img = Vec::new();
        for i in 0..n {
            let s = sample(&r, &mut rng);
            let labels = r.render(&s.view, &s.drones, Some(&s.style), i, &mut img);
            seen += usize::from(labels.iter().any(|l| l.class == LANDMARK_CLASS));
            drones += labels.iter().filter(|l| l.class != LANDMARK_CLASS).count();
        }
        assert!(seen > n as usize / 2 && seen < n as usize, "landmark in {seen} of {n}");
        assert!(drones > 0, "some drones are labelled");
    }

    #[test]
    fn formation_views_face_the_landmark_from_in_front() {
        let r = reference_renderer();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let mut img = Vec::new();
        let mut seen = 0;
        for i in 0..20 {
            let s = sample_formation(&r, &mut rng);
            assert!(s.view.position.y <= -1.0 && s.view.position.y >= -6.0);
            assert!(s.view.position.x.abs() <= 1.2);
            let labels = r.render(&s.view, &s.drones, Some(&s.style), i, &mut img);
            seen += usize::from(labels.iter().any(|l| l.class == LANDMARK_CLASS));
        }
        assert!(seen >= 18, "the landmark in {seen} of 20 formation views");
    }
}
