//! Renderer checks against the pinhole geometry the oracle and the agent share.

use super::*;
use nalgebra::UnitQuaternion;

fn clean() -> RenderConfig {
    RenderConfig {
        style: Style { noise_sigma: 0.0, blur_px: 0, grain: 0.0, ..Style::default() },
        ..RenderConfig::default()
    }
}

fn renderer(cfg: RenderConfig) -> Renderer {
    Renderer::new(PinholeCamera::reference(), cfg, [0.47, 0.28], [0.175, 0.041]).expect("valid")
}

/// The same configuration by each engine: every check below holds for both.
fn engines(cfg: RenderConfig) -> [Renderer; 2] {
    [Engine::Raycast, Engine::Raster].map(|engine| renderer(RenderConfig { engine, ..cfg.clone() }))
}

/// A drone at `p` with yaw `yaw` (level), the camera's R_WC.
fn view_at(r: &Renderer, p: [f64; 3], yaw: f64) -> View {
    let att = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
    View { position: Vector3::from(p), r_wc: r.camera().r_wc(&att) }
}

fn pixel(img: &[u8], w: usize, x: usize, y: usize) -> [u8; 3] {
    let i = (y * w + x) * 3;
    [img[i], img[i + 1], img[i + 2]]
}

#[test]
fn frame_is_deterministic_and_noise_is_seeded() {
    for r in engines(RenderConfig::default()) {
        let v = view_at(&r, [0.2, -3.0, 0.7], std::f64::consts::FRAC_PI_2);
        let (mut a, mut b, mut c) = (Vec::new(), Vec::new(), Vec::new());
        let la = r.render(&v, &[], None, 11, &mut a);
        let lb = r.render(&v, &[], None, 11, &mut b);
        r.render(&v, &[], None, 12, &mut c);
        assert_eq!(a.len(), 640 * 480 * 3);
        assert_eq!(a, b);
        assert_eq!(la, lb);
        assert_ne!(a, c, "another noise seed, another frame");
    }
}

#[test]
fn landmark_label_is_the_oracle_box_and_the_pixels_are_there() {
    for r in engines(clean()) {
        let v = view_at(&r, [0.0, -3.0, 0.7], std::f64::consts::FRAC_PI_2);
        let mut img = Vec::new();
        let labels = r.render(&v, &[], None, 0, &mut img);
        let lm = labels.iter().find(|l| l.class == LANDMARK_CLASS).expect("landmark seen");
        // Hand-derived: p_C = R_CW (0 - p); the 11° pitch makes z_C = 3 cos 11° + 0.7 sin 11°.
        let pitch = 11f64.to_radians();
        let z = 3.0 * pitch.cos() + 0.7 * pitch.sin();
        assert!((lm.depth - z).abs() < 1e-9, "depth {} vs {z}", lm.depth);
        assert!((lm.xywh[2] - 616.6350942 * 0.47 / z).abs() < 1e-9);
        assert!((lm.xywh[3] - 616.51675477 * 0.28 / z).abs() < 1e-9);
        assert!((lm.xywh[0] - 312.89515447).abs() < 1e-6, "on the axis horizontally");
        // Seen from the front, the body fills most of its nominal box (the near face is a little
        // larger than the box of the centre's depth, the wheels leave gaps).
        assert!(lm.visible_fraction > 0.75 && lm.visible_fraction < 1.2, "{}", lm.visible_fraction);
        // The upper half of the box is the jackal's yellow: red well above blue.
        let (x, y) = (lm.xywh[0] as usize, (lm.xywh[1] - lm.xywh[3] * 0.3) as usize);
        let [red, _, blue] = pixel(&img, 640, x + 30, y);
        assert!(red > blue + 60, "yellow body at ({x}, {y}): {red} vs {blue}");
        // Just outside the nominal box's left edge (2 px of margin) it is not yellow any more.
        let left = (lm.xywh[0] - lm.xywh[2] / 2.0 - 3.0) as usize;
        let [red, _, blue] = pixel(&img, 640, left, y);
        assert!(red < blue + 40, "background left of the box: {red} vs {blue}");
    }
}

#[test]
fn silhouette_width_tracks_the_nominal_width_across_distances() {
    for r in engines(clean()) {
        for d in [1.5, 2.5, 4.0] {
            let v = view_at(&r, [0.0, -d, 0.3], std::f64::consts::FRAC_PI_2);
            let mut img = Vec::new();
            let labels = r.render(&v, &[], None, 0, &mut img);
            let lm = labels.iter().find(|l| l.class == LANDMARK_CLASS).expect("seen");
            // Count yellow pixels along the row through the body's upper part.
            let y = (lm.xywh[1] - lm.xywh[3] * 0.42) as usize;
            let yellow = (0..640)
                .filter(|&x| {
                    let [red, _, blue] = pixel(&img, 640, x, y);
                    red > blue + 60
                })
                .count() as f64;
            // The near face is about L/2 nearer than the centre (a few cm more along the pitched
            // optical axis for its top edge): its width is at most f W / (z − L/2 − 0.05).
            let near = 616.6350942 * 0.47 / (lm.depth - LANDMARK_LENGTH_M / 2.0 - 0.05);
            assert!(
                yellow > lm.xywh[2] * 0.9 && yellow < near + 2.0,
                "d {d}: {yellow} px vs {:?}",
                lm.xywh
            );
        }
    }
}

#[test]
fn a_drone_in_front_is_labelled_and_hides_the_landmark() {
    for r in engines(clean()) {
        let v = view_at(&r, [0.0, -3.0, 0.0], std::f64::consts::FRAC_PI_2);
        let mut img = Vec::new();
        let alone = r.render(&v, &[], None, 0, &mut img);
        let lm_alone = alone.iter().find(|l| l.class == LANDMARK_CLASS).expect("seen").visible_px;
        let blocker = DronePose {
            position: Vector3::new(0.0, -2.6, 0.0),
            attitude: UnitQuaternion::identity(),
        };
        let labels = r.render(&v, &[blocker], None, 0, &mut img);
        let drone = labels.iter().find(|l| l.class == DRONE_CLASS).expect("the drone is labelled");
        assert_eq!(drone.drone, Some(0));
        assert!(drone.visible_fraction > 0.8);
        let lm = labels.iter().find(|l| l.class == LANDMARK_CLASS).map_or(0, |l| l.visible_px);
        assert!(lm < lm_alone, "occluded: {lm} < {lm_alone}");
    }
}

#[test]
fn looking_away_labels_nothing() {
    for r in engines(clean()) {
        let v = view_at(&r, [0.0, -3.0, 0.7], -std::f64::consts::FRAC_PI_2);
        let mut img = Vec::new();
        assert!(r.render(&v, &[], None, 0, &mut img).is_empty());
    }
}

#[test]
fn blur_and_exposure_change_the_frame_not_the_labels() {
    for r in engines(clean()) {
        let v = view_at(&r, [0.3, -2.0, 0.5], std::f64::consts::FRAC_PI_2);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let la = r.render(&v, &[], None, 0, &mut a);
        let style = Style { blur_px: 2, exposure: 1.2, ..r.config().style.clone() };
        let lb = r.render(&v, &[], Some(&style), 0, &mut b);
        assert_ne!(a, b);
        assert_eq!(la.len(), lb.len());
        assert_eq!(la[0].xywh, lb[0].xywh);
    }
}

#[test]
fn bad_config_names_the_field() {
    let cfg = RenderConfig { min_visible: 2.0, ..RenderConfig::default() };
    let err =
        Renderer::new(PinholeCamera::reference(), cfg, [0.47, 0.28], [0.175, 0.041]).unwrap_err();
    assert!(err.to_string().contains("min_visible"), "{err}");
}

/// Writes a few frames as PPM for a person to look at: `ADVSWARM_RENDER_DUMP=dir cargo test`.
#[test]
fn dump_frames_when_asked() {
    let Ok(dir) = std::env::var("ADVSWARM_RENDER_DUMP") else { return };
    let r = renderer(RenderConfig::default());
    let others = [DronePose {
        position: Vector3::new(-0.9, -2.0, 0.7),
        attitude: UnitQuaternion::identity(),
    }];
    for (i, p) in [[0.45, -3.0, 0.7], [0.0, -1.3, 0.7], [-1.5, -4.5, 1.2]].iter().enumerate() {
        let v = view_at(&r, *p, std::f64::consts::FRAC_PI_2);
        let mut img = Vec::new();
        r.render(&v, &others, None, i as u64, &mut img);
        let mut ppm = b"P6 640 480 255\n".to_vec();
        ppm.extend_from_slice(&img);
        std::fs::write(format!("{dir}/frame{i}.ppm"), ppm).expect("write");
    }
}

/// Views that exercise every path: Exp. 1's, close, far, off-axis, the landmark half out of the
/// frame, looking at a wall or the floor, other drones in view, beside and behind the camera.
fn views() -> Vec<([f64; 3], f64, Vec<DronePose>)> {
    let level = |yaw: f64| UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
    let drone = |p: [f64; 3]| DronePose { position: Vector3::from(p), attitude: level(0.3) };
    let ahead = std::f64::consts::FRAC_PI_2;
    vec![
        ([0.45, -3.0, 0.7], ahead, vec![drone([-0.75, -3.3, 0.7])]),
        ([-0.75, -3.3, 0.7], ahead, vec![drone([0.45, -3.0, 0.7])]),
        ([0.0, -1.2, 0.4], ahead, vec![]),
        ([0.3, -6.0, 1.5], ahead + 0.1, vec![drone([0.0, -4.0, 1.0])]),
        ([1.2, -2.5, 0.7], ahead + 0.45, vec![]),
        ([0.0, -3.0, 0.0], ahead, vec![drone([0.05, -2.6, 0.0])]),
        ([0.0, -3.0, 0.7], -ahead, vec![]),
        ([2.0, 1.0, 2.5], 0.7, vec![drone([2.5, 1.5, 2.4]), drone([2.1, 1.0, 2.5])]),
        // In formation: the other drone beside the camera, straddling its plane.
        ([0.0, -3.0, 0.7], ahead, vec![drone([-0.9, -3.0, 0.7])]),
        ([0.0, -3.0, 0.7], ahead + 0.6, vec![drone([-0.9, -3.02, 0.7])]),
        // A drone at the camera (the camera inside its box), one just beside the lens.
        ([0.0, -3.0, 0.7], ahead, vec![drone([0.0, -3.0, 0.7])]),
        ([0.0, -3.0, 0.7], ahead, vec![drone([0.1, -3.0, 0.72])]),
        // A drone past the +x wall (outside the room, hidden by it) and one inside in front:
        // the trace's room-first path.
        ([6.0, 0.0, 0.7], 0.0, vec![drone([7.4, 0.0, 0.7]), drone([6.6, 0.1, 0.7])]),
    ]
}

#[test]
fn the_engines_give_identical_labels() {
    use rand::SeedableRng;
    let [raycast, raster] = engines(RenderConfig::default());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let styles: Vec<Style> =
        std::iter::once(Style::default()).chain((0..3).map(|_| Style::random(&mut rng))).collect();
    let mut seen = 0;
    for (i, (p, yaw, drones)) in views().into_iter().enumerate() {
        let v = view_at(&raycast, p, yaw);
        for style in &styles {
            let (mut a, mut b) = (Vec::new(), Vec::new());
            let la = raycast.render(&v, &drones, Some(style), 3, &mut a);
            let lb = raster.render(&v, &drones, Some(style), 3, &mut b);
            assert_eq!(la, lb, "view {i}");
            seen += la.len();
        }
    }
    assert!(seen >= 20, "the views show objects: {seen} labels");
}

/// How far apart two frames are: mean and largest difference per channel, in 8-bit levels,
/// and the share of values more than 8 levels apart.
fn difference(a: &[u8], b: &[u8]) -> (f64, u8, f64) {
    let d: Vec<u8> = a.iter().zip(b).map(|(x, y)| x.abs_diff(*y)).collect();
    let mean = d.iter().map(|v| f64::from(*v)).sum::<f64>() / d.len() as f64;
    let far = d.iter().filter(|v| **v > 8).count() as f64 / d.len() as f64;
    (mean, d.iter().copied().max().unwrap_or(0), far)
}

#[test]
fn the_raster_frame_looks_like_the_ray_casters() {
    let [raycast, raster] = engines(RenderConfig::default());
    for (i, (p, yaw, drones)) in views().into_iter().enumerate() {
        let v = view_at(&raycast, p, yaw);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        raycast.render(&v, &drones, None, 9, &mut a);
        raster.render(&v, &drones, None, 9, &mut b);
        // Same noise per pixel, same objects: what differs is the texture's smooth part,
        // interpolated over 8-pixel cells, and f32 storage.
        let (mean, max, far) = difference(&a, &b);
        // Measured: mean 0.16–0.53 levels, a few pixels in 10⁴ beyond 8 (grout and panel
        // edges where the interpolated grain crosses a threshold).
        assert!(mean < 0.75 && far < 0.0005, "view {i}: mean {mean:.3}, max {max}, {far:.4} > 8");
    }
}

#[test]
fn the_raster_frame_is_a_function_of_the_seed() {
    let [_, r] = engines(RenderConfig::default());
    let (p, yaw, drones) = views().swap_remove(0);
    let v = view_at(&r, p, yaw);
    let (mut a, mut b, mut c) = (Vec::new(), Vec::new(), Vec::new());
    let blur = Style { blur_px: 1, ..Style::default() };
    r.render(&v, &drones, Some(&blur), 4, &mut a);
    r.render(&v, &drones, Some(&blur), 4, &mut b);
    r.render(&v, &drones, Some(&blur), 5, &mut c);
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn portable_lanes_paint_the_bits_the_widest_lanes_paint() {
    // The room's lanes run 8 wide where the CPU has AVX2 and on the baseline elsewhere; a
    // frame must not depend on which (lockstep across hosts), with or without blur.
    let [_, r] = engines(RenderConfig::default());
    for (i, (p, yaw, drones)) in views().into_iter().enumerate().take(6) {
        let v = view_at(&r, p, yaw);
        for style in [Style::default(), Style { blur_px: 2, ..Style::default() }] {
            let (mut widest, mut portable) = (Vec::new(), Vec::new());
            let labels = r.render(&v, &drones, Some(&style), 11, &mut widest);
            room_lanes::PORTABLE_ONLY.set(true);
            let portable_labels = r.render(&v, &drones, Some(&style), 11, &mut portable);
            room_lanes::PORTABLE_ONLY.set(false);
            assert_eq!(labels, portable_labels, "view {i}");
            assert!(widest == portable, "view {i}: frames differ (blur {})", style.blur_px);
        }
    }
}
