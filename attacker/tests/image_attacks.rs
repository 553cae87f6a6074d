//! The image attacks as pure functions: noise under its L∞ budget, occlusion of the asked
//! fraction inside the box only, pasted copies only inside their boxes and like the source,
//! and the measure of a change.

use advswarm_attacker::image::{
    Change, PixelRect, RgbFrame, apply_noise, occlude, paste, target_box,
};
use advswarm_attacker::{Detection, NoiseKind, OcclusionConfig, OcclusionFill};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const W: u32 = 64;
const H: u32 = 48;

fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A frame of random bytes, with some channels forced to 0 and 255 so clamping is exercised.
fn random_frame(seed: u64) -> Vec<u8> {
    let mut r = rng(seed);
    let mut v: Vec<u8> = (0..W * H * 3).map(|_| r.random()).collect();
    v[0] = 0;
    v[1] = 255;
    v[5] = 3;
    v
}

fn filled(level: u8) -> Vec<u8> {
    vec![level; (W * H * 3) as usize]
}

fn target(xywh: [f64; 4]) -> Detection {
    Detection { class: 81, conf: 0.9, xywh }
}

fn px(data: &[u8], x: u32, y: u32) -> [u8; 3] {
    let i = ((y * W + x) * 3) as usize;
    [data[i], data[i + 1], data[i + 2]]
}

fn linf(a: &[u8], b: &[u8]) -> u8 {
    a.iter().zip(b).map(|(x, y)| x.abs_diff(*y)).max().unwrap_or(0)
}

#[test]
fn frame_checks_its_length() {
    let mut v = vec![0u8; 10];
    assert!(RgbFrame::new(&mut v, 2, 2).is_err());
    let mut v = vec![0u8; 12];
    assert!(RgbFrame::new(&mut v, 2, 2).is_ok());
    assert!(RgbFrame::new(&mut v, u32::MAX, u32::MAX).is_err());
}

#[test]
fn change_measures_pixels_linf_and_l2() {
    let before = [10u8, 10, 10, 20, 20, 20, 30, 30, 30];
    let after = [10u8, 13, 6, 20, 20, 20, 30, 30, 31];
    let c = Change::between(&before, &after);
    assert_eq!(c, Change { pixels_changed: 2, linf: 4, sum_sq: 9 + 16 + 1 });
    assert!((c.l2() - 26f64.sqrt()).abs() < 1e-12);
}

#[test]
fn noise_respects_the_linf_budget() {
    for kind in [NoiseKind::Uniform, NoiseKind::Sign] {
        for (eps, e) in [(8.0, 8u8), (8.9, 8), (1.0, 1), (255.0, 255)] {
            let before = random_frame(3);
            let mut data = before.clone();
            let mut f = RgbFrame::new(&mut data, W, H).unwrap();
            let c = apply_noise(&mut f, eps, kind, &mut rng(1));
            assert!(linf(&before, &data) <= e, "{kind:?} eps {eps}");
            assert_eq!(c, Change::between(&before, &data), "{kind:?} eps {eps}");
            assert!(c.pixels_changed > (W * H / 2) as u64, "{kind:?} eps {eps}: {c:?}");
        }
    }
}

#[test]
fn noise_uses_the_whole_budget() {
    // Mid-grey: no clamping, so the offsets show as they were drawn.
    let before = filled(128);
    let mut data = before.clone();
    let c = apply_noise(
        &mut RgbFrame::new(&mut data, W, H).unwrap(),
        8.0,
        NoiseKind::Uniform,
        &mut rng(2),
    );
    assert_eq!(c.linf, 8);
    let mut seen = [false; 17];
    for &v in &data {
        seen[(i16::from(v) - 120) as usize] = true;
    }
    assert!(seen.iter().all(|s| *s), "every offset in [-8, 8] appears: {seen:?}");
    let mean = data.iter().map(|&v| f64::from(v) - 128.0).sum::<f64>() / data.len() as f64;
    assert!(mean.abs() < 0.2, "uniform noise is centred: {mean}");

    let mut data = before.clone();
    let c = apply_noise(
        &mut RgbFrame::new(&mut data, W, H).unwrap(),
        8.0,
        NoiseKind::Sign,
        &mut rng(2),
    );
    assert!(data.iter().all(|&v| v == 120 || v == 136), "sign noise is ±eps exactly");
    assert_eq!(c.sum_sq, 64 * u64::from(W * H * 3));
    let up = data.iter().filter(|&&v| v == 136).count() as f64 / data.len() as f64;
    assert!((up - 0.5).abs() < 0.05, "{up}");
}

#[test]
fn noise_below_one_changes_nothing() {
    let before = random_frame(4);
    let mut data = before.clone();
    let c = apply_noise(
        &mut RgbFrame::new(&mut data, W, H).unwrap(),
        0.9,
        NoiseKind::Sign,
        &mut rng(1),
    );
    assert_eq!((c, data), (Change::default(), before));
}

#[test]
fn noise_is_a_function_of_the_generator() {
    let run = |seed| {
        let mut data = random_frame(5);
        apply_noise(
            &mut RgbFrame::new(&mut data, W, H).unwrap(),
            6.0,
            NoiseKind::Uniform,
            &mut rng(seed),
        );
        data
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
}

fn occ(fraction: f64, fill: OcclusionFill) -> OcclusionConfig {
    OcclusionConfig { fraction, fill, grey: 128, margin: 0.0, schedule: None, window: None }
}

/// A box 30 x 20 px: pixels 10..40 x 12..32.
const BOX: [f64; 4] = [25.0, 22.0, 30.0, 20.0];

#[test]
fn occlusion_covers_the_fraction_inside_the_box_only() {
    let rect = PixelRect { x0: 10, y0: 12, x1: 40, y1: 32 };
    assert_eq!(PixelRect::from_xywh(BOX, W, H), Some(rect));
    for fraction in [0.05, 0.25, 0.6, 0.9, 1.0] {
        for seed in 0..5 {
            // Background 0 and grey 128: a grey pixel is a covered one.
            let before = filled(0);
            let mut data = before.clone();
            let boxes =
                [Detection { class: 80, conf: 0.5, xywh: [5.0, 5.0, 4.0, 4.0] }, target(BOX)];
            let cfg = occ(fraction, OcclusionFill::Grey);
            let r = occlude(
                &mut RgbFrame::new(&mut data, W, H).unwrap(),
                &boxes,
                81,
                &cfg,
                &mut rng(seed),
            );
            assert!(!r.no_target);
            assert_eq!(r.target, Some(rect));
            let mut covered = 0u64;
            for y in 0..H {
                for x in 0..W {
                    let p = px(&data, x, y);
                    if p != [0, 0, 0] {
                        assert_eq!(p, [128; 3]);
                        assert!(rect.contains(x, y), "({x}, {y}) outside the box");
                        covered += 1;
                    }
                }
            }
            let got = covered as f64 / rect.area() as f64;
            assert!((got - fraction).abs() <= 0.02, "fraction {fraction}: covered {got}");
            assert!((r.covered_fraction - got).abs() < 1e-12);
            assert_eq!(r.change, Change::between(&before, &data));
            assert_eq!(r.patch.map(|p| p.area()), Some(covered));
        }
    }
}

#[test]
fn occlusion_margin_grows_the_box_on_every_side() {
    // 30 x 20 grown by 0.25 on each side: 45 x 30 around the same centre, 2.5..47.5 x 7..37.
    let mut data = filled(0);
    let cfg = OcclusionConfig { margin: 0.25, ..occ(1.0, OcclusionFill::Grey) };
    let r = occlude(
        &mut RgbFrame::new(&mut data, W, H).unwrap(),
        &[target(BOX)],
        81,
        &cfg,
        &mut rng(3),
    );
    let grown = PixelRect::from_xywh([25.0, 22.0, 45.0, 30.0], W, H).unwrap();
    assert_eq!(r.target, Some(grown));
    assert_eq!(r.patch, Some(grown));
    assert!(px(&data, 11, 8) == [128; 3] && px(&data, 45, 35) == [128; 3]);
    assert_eq!(px(&data, 60, 22), [0, 0, 0]);
    // A bad margin is a config error naming the field.
    for bad in [-0.1, 2.5, f64::NAN] {
        let c = advswarm_attacker::AttackConfig {
            targets: vec!["r2".into()],
            image: Some(advswarm_attacker::ImageConfig {
                occlusion: Some(OcclusionConfig { margin: bad, ..occ(1.0, OcclusionFill::Grey) }),
                ..Default::default()
            }),
            ..Default::default()
        };
        let err = c.validate(1000).expect_err("margin out of range");
        assert!(err.to_string().contains("attack.image.occlusion.margin"), "{err}");
    }
}

#[test]
fn occlusion_with_noise_fill_and_seeded_placement() {
    let place = |seed| {
        let mut data = filled(0);
        let cfg = occ(0.3, OcclusionFill::Noise);
        let r = occlude(
            &mut RgbFrame::new(&mut data, W, H).unwrap(),
            &[target(BOX)],
            81,
            &cfg,
            &mut rng(seed),
        );
        let rect = r.target.unwrap();
        for y in 0..H {
            for x in 0..W {
                if !rect.contains(x, y) {
                    assert_eq!(px(&data, x, y), [0; 3]);
                }
            }
        }
        assert!(r.change.pixels_changed > 0);
        (r.patch, data)
    };
    assert_eq!(place(1), place(1));
    let patches: std::collections::HashSet<_> = (0..10).map(|s| place(s).0).collect();
    assert!(patches.len() > 3, "the patch moves with the draws: {patches:?}");
}

#[test]
fn occlusion_without_a_target_does_nothing() {
    let cfg = occ(0.6, OcclusionFill::Grey);
    let nan = Detection { class: 81, conf: 0.9, xywh: [f64::NAN, 20.0, 10.0, 10.0] };
    let outside = target([-50.0, 20.0, 10.0, 10.0]);
    let other = Detection { class: 80, ..target(BOX) };
    for boxes in [vec![], vec![other], vec![nan], vec![outside]] {
        let before = random_frame(1);
        let mut data = before.clone();
        let r =
            occlude(&mut RgbFrame::new(&mut data, W, H).unwrap(), &boxes, 81, &cfg, &mut rng(1));
        assert!(r.no_target && r.patch.is_none(), "{boxes:?}");
        assert_eq!((r.change, &data), (Change::default(), &before));
    }
    // A box partly outside the frame is clipped to it.
    let mut data = filled(0);
    let r = occlude(
        &mut RgbFrame::new(&mut data, W, H).unwrap(),
        &[target([60.0, 44.0, 20.0, 20.0])],
        81,
        &occ(1.0, OcclusionFill::Grey),
        &mut rng(1),
    );
    assert_eq!(r.target, Some(PixelRect { x0: 50, y0: 34, x1: W, y1: H }));
    assert_eq!(r.change.pixels_changed, 14 * 14);
}

/// A frame of background 40 with a 16 x 16 target of four coloured quadrants at 8..24 x 8..24.
fn quadrant_frame() -> (Vec<u8>, Detection) {
    let mut v = filled(40);
    for y in 8..24 {
        for x in 8..24 {
            let c = quadrant_colour(x >= 16, y >= 16);
            let i = ((y * W + x) * 3) as usize;
            v[i..i + 3].copy_from_slice(&c);
        }
    }
    (v, target([16.0, 16.0, 16.0, 16.0]))
}

fn quadrant_colour(right: bool, bottom: bool) -> [u8; 3] {
    match (right, bottom) {
        (false, false) => [250, 0, 0],
        (true, false) => [0, 250, 0],
        (false, true) => [0, 0, 250],
        (true, true) => [250, 250, 250],
    }
}

#[test]
fn paste_writes_only_inside_the_derived_boxes() {
    for seed in 0..8 {
        let (before, t) = quadrant_frame();
        let mut data = before.clone();
        let r =
            paste(&mut RgbFrame::new(&mut data, W, H).unwrap(), &[t], 81, 5, 0.75, &mut rng(seed));
        assert!(!r.no_target);
        assert_eq!(r.pasted.len() as u32 + r.skipped, 5);
        assert_eq!(r.change, Change::between(&before, &data));
        for y in 0..H {
            for x in 0..W {
                if px(&before, x, y) != px(&data, x, y) {
                    assert!(r.pasted.iter().any(|p| p.contains(x, y)), "seed {seed}: ({x}, {y})");
                }
            }
        }
        // Each box is the spurious rule's: corner c within c ± q·c, then clipped to the frame.
        for p in &r.pasted {
            assert!(f64::from(p.x0) + 0.5 >= 8.0 * 0.25 && f64::from(p.x1) - 0.5 <= 24.0 * 1.75);
            assert!(f64::from(p.y0) + 0.5 >= 8.0 * 0.25 && f64::from(p.y1) - 0.5 <= 24.0 * 1.75);
            assert!(p.x0 <= (8.0f64 * 1.75) as u32 && p.x1 >= (24.0f64 * 0.25) as u32);
        }
    }
}

#[test]
fn pasted_copies_resemble_the_source() {
    let mut checked = 0;
    for seed in 0..20 {
        let (_, t) = quadrant_frame();
        let (mut data, _) = quadrant_frame();
        let r =
            paste(&mut RgbFrame::new(&mut data, W, H).unwrap(), &[t], 81, 1, 0.75, &mut rng(seed));
        let Some(p) = r.pasted.first() else { continue };
        if p.width() < 8 || p.height() < 8 {
            continue;
        }
        // The centre of each quadrant of the copy has that quadrant's colour.
        for (right, bottom) in [(false, false), (true, false), (false, true), (true, true)] {
            let x = p.x0 + p.width() * if right { 3 } else { 1 } / 4;
            let y = p.y0 + p.height() * if bottom { 3 } else { 1 } / 4;
            let got = px(&data, x, y);
            let want = quadrant_colour(right, bottom);
            assert!(linf(&got, &want) <= 10, "seed {seed} {p:?} ({x}, {y}): {got:?} vs {want:?}");
        }
        checked += 1;
    }
    assert!(checked >= 5, "too few copies big enough to check: {checked}");
}

#[test]
fn paste_with_q_zero_is_the_identity_resize() {
    let (before, t) = quadrant_frame();
    let mut data = before.clone();
    let r = paste(&mut RgbFrame::new(&mut data, W, H).unwrap(), &[t], 81, 3, 0.0, &mut rng(1));
    let src = PixelRect { x0: 8, y0: 8, x1: 24, y1: 24 };
    assert_eq!(r.source, Some(src));
    assert_eq!(r.pasted, vec![src; 3]);
    assert_eq!((r.change, data), (Change::default(), before));
}

#[test]
fn paste_skips_and_counts_degenerate_boxes() {
    let mut skipped = 0;
    for seed in 0..10 {
        let (before, t) = quadrant_frame();
        let mut data = before.clone();
        let r =
            paste(&mut RgbFrame::new(&mut data, W, H).unwrap(), &[t], 81, 20, 3.0, &mut rng(seed));
        assert_eq!(r.pasted.len() as u32 + r.skipped, 20);
        skipped += r.skipped;
    }
    assert!(skipped > 0);
    // A target at the origin: every corner stays 0, every box is degenerate.
    let mut data = filled(1);
    let r = paste(
        &mut RgbFrame::new(&mut data, W, H).unwrap(),
        &[target([0.0, 0.0, 0.0, 0.0])],
        81,
        4,
        0.5,
        &mut rng(1),
    );
    assert!(r.no_target, "a zero-size box has no pixel to copy");
    assert_eq!(r.change, Change::default());
}

#[test]
fn paste_without_a_target_does_nothing() {
    let before = random_frame(2);
    let mut data = before.clone();
    let boxes = [Detection { class: 80, ..target(BOX) }];
    let r = paste(&mut RgbFrame::new(&mut data, W, H).unwrap(), &boxes, 81, 5, 0.75, &mut rng(1));
    assert!(r.no_target && r.pasted.is_empty() && r.skipped == 0);
    assert_eq!(data, before);
}

#[test]
fn target_is_the_first_box_of_the_class() {
    let a = target([1.0, 1.0, 1.0, 1.0]);
    let b = target([2.0, 2.0, 2.0, 2.0]);
    let other = Detection { class: 4, ..a };
    assert_eq!(target_box(&[other, a, b], 81), Some(&a));
    assert_eq!(target_box(&[other], 81), None);
}
