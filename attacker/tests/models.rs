//! Spurious corner rule, misclassification, bias, model order, pass-through.

mod common;

use advswarm_attacker::{
    AttackConfig, BiasConfig, Detection, MisclassificationConfig, NoiseScale, Tamper,
};
use common::*;
use proptest::prelude::*;

fn corners(d: &Detection) -> [f64; 4] {
    let [xc, yc, w, h] = d.xywh;
    [xc - w / 2.0, yc - h / 2.0, xc + w / 2.0, yc + h / 2.0]
}

fn check_spurious(nominal: Detection, b: u32, q: f64, wid: u32, hei: u32, seed: u64) {
    let mut t = Tamper::new(&spurious(b, q, None), K, seed, 0).unwrap();
    let input = [drone(), nominal];
    for k in 0..20 {
        let o = t.apply(k, &input, wid, hei);
        assert_eq!(o.spurious_added, b);
        assert_eq!(o.boxes.len(), 2 + b as usize);
        assert_eq!(&o.boxes[..2], &input[..], "the original boxes come first, unchanged");
        let nc = corners(&nominal);
        let bounds = [wid as f64, hei as f64, wid as f64, hei as f64];
        let conf = (1.1 * nominal.conf).min(0.99);
        for s in &o.boxes[2..] {
            assert_eq!(s.class, nominal.class);
            assert_eq!(s.conf, conf);
            let sc = corners(s);
            for i in 0..4 {
                let (a, z) = (nc[i] * (1.0 - q), nc[i] * (1.0 + q));
                let (lo, hi) = (a.min(z).clamp(0.0, bounds[i]), a.max(z).clamp(0.0, bounds[i]));
                let tol = 1e-9 * (1.0 + nc[i].abs());
                assert!(
                    sc[i] >= lo - tol && sc[i] <= hi + tol,
                    "corner {i}: {} not in [{lo}, {hi}] (nominal {})",
                    sc[i],
                    nc[i]
                );
            }
        }
    }
}

#[test]
fn spurious_corner_rule() {
    check_spurious(target(), 10, 0.75, W, H, 1);
    check_spurious(target(), 10, 0.15, W, H, 2);
    // A box near the border: clamping matters.
    let edge = Detection { class: 81, conf: 0.95, xywh: [620.0, 10.0, 60.0, 30.0] };
    check_spurious(edge, 50, 0.75, W, H, 3);
    // q > 1 and conf above the cap.
    check_spurious(Detection { conf: 1.5, ..target() }, 20, 2.0, W, H, 4);
}

#[test]
fn spurious_spread_uses_the_whole_range() {
    let mut t = Tamper::new(&spurious(2000, 0.5, None), K, 1, 0).unwrap();
    let o = t.apply(0, &[target()], 10_000, 10_000);
    let x1: Vec<f64> = o.boxes[1..].iter().map(|d| corners(d)[0]).collect();
    let nominal = corners(&target())[0];
    let (lo, hi) = x1.iter().fold((f64::MAX, f64::MIN), |(l, h), &x| (l.min(x), h.max(x)));
    assert!(lo < nominal * 0.52 && hi > nominal * 1.48, "[{lo}, {hi}]");
    let mean = x1.iter().sum::<f64>() / x1.len() as f64;
    assert!((mean - nominal).abs() < 0.05 * nominal, "{mean}");
}

#[test]
fn box_size_noise_scales_with_the_box_not_its_place_in_the_image() {
    // The nominal box [320, 240, 50, 30] has corners (295, 225, 345, 255): relative to the
    // coordinates q = 0.5 moves x1 over ±147.5 px, relative to the box size over ±25 px (x) and
    // ±15 px (y), wherever the box is.
    let mut cfg = spurious(2000, 0.5, None);
    cfg.spurious.as_mut().unwrap().noise_scale = NoiseScale::BoxSize;
    let mut t = Tamper::new(&cfg, K, 1, 0).unwrap();
    let o = t.apply(0, &[target()], W, H);
    let nc = corners(&target());
    let half = [25.0, 15.0, 25.0, 15.0];
    for i in 0..4 {
        let v: Vec<f64> = o.boxes[1..].iter().map(|d| corners(d)[i]).collect();
        let (lo, hi) = v.iter().fold((f64::MAX, f64::MIN), |(l, h), &x| (l.min(x), h.max(x)));
        let tol = 1e-9 * nc[i];
        assert!(
            lo >= nc[i] - half[i] - tol && hi <= nc[i] + half[i] + tol,
            "corner {i}: [{lo}, {hi}]"
        );
        // 2000 draws fill the range: within 2 % of either end.
        assert!(
            lo < nc[i] - 0.96 * half[i] && hi > nc[i] + 0.96 * half[i],
            "corner {i}: [{lo}, {hi}]"
        );
    }
    // The same seed, the same uniforms: only the scale differs from the paper's rule.
    let mut paper = Tamper::new(&spurious(2000, 0.5, None), K, 1, 0).unwrap();
    let p = paper.apply(0, &[target()], W, H);
    // x1 − c = q·s·(2u − 1) with s = w = 50 here and s = c there: the same 2u − 1.
    let u_box = (corners(&o.boxes[1])[0] - nc[0]) / (0.5 * 50.0);
    let u_paper = (corners(&p.boxes[1])[0] - nc[0]) / (0.5 * nc[0]);
    assert!((u_box - u_paper).abs() < 1e-9, "{u_box} vs {u_paper}");
}

#[test]
fn spurious_q_zero_copies_nominal() {
    let mut t = Tamper::new(&spurious(7, 0.0, None), K, 1, 0).unwrap();
    let o = t.apply(3, &[target()], W, H);
    assert_eq!(o.boxes.len(), 8);
    for s in &o.boxes[1..] {
        assert_eq!(s.xywh, target().xywh);
        assert_eq!(s.class, 81);
        assert_eq!(s.conf, (1.1f64 * 0.8).min(0.99));
    }
}

#[test]
fn spurious_uses_first_target_box_and_needs_one() {
    let mut t = Tamper::new(&spurious(3, 0.0, None), K, 1, 0).unwrap();
    let second = Detection { xywh: [50.0, 50.0, 10.0, 10.0], ..target() };
    let o = t.apply(0, &[drone(), target(), second], W, H);
    assert!(o.boxes[3..].iter().all(|d| d.xywh == target().xywh));
    let o = t.apply(1, &[drone()], W, H);
    assert_eq!(o.boxes, vec![drone()]);
    assert_eq!(o.spurious_added, 0);
    assert!(!o.spurious_skipped_nonfinite);
}

#[test]
fn misclassification_relabel_and_remove() {
    let frame = [drone(), target(), Detection { xywh: [1.0, 2.0, 3.0, 4.0], ..target() }];
    let mut relabel = Tamper::new(&misclass(100, 1.0, Some(4)), K, 1, 0).unwrap();
    let o = relabel.apply(0, &frame, W, H);
    assert!(o.misclassification_active);
    assert_eq!(o.relabelled, 2);
    assert_eq!(o.removed, 0);
    assert_eq!(o.boxes[0], drone());
    assert_eq!(o.boxes[1], Detection { class: 4, ..frame[1] });
    assert_eq!(o.boxes[2], Detection { class: 4, ..frame[2] });

    let mut remove = Tamper::new(&misclass(100, 1.0, None), K, 1, 0).unwrap();
    let o = remove.apply(0, &frame, W, H);
    assert_eq!(o.removed, 2);
    assert_eq!(o.relabelled, 0);
    assert_eq!(o.boxes, vec![drone()]);

    // Another target class: class 81 untouched, class 80 relabelled.
    let cfg = AttackConfig { target_class: 80, ..misclass(100, 1.0, Some(4)) };
    let o = Tamper::new(&cfg, K, 1, 0).unwrap().apply(0, &frame, W, H);
    assert_eq!(o.boxes[1..], frame[1..]);
    assert_eq!(o.boxes[0].class, 4);
}

#[test]
fn order_bias_then_spurious_then_misclassification() {
    let cfg = AttackConfig {
        misclassification: Some(MisclassificationConfig {
            n: Some(100),
            p: 1.0,
            relabel_to: Some(4),
            window: None,
        }),
        bias: Some(BiasConfig { dxywh: [10.0, -4.0, 6.0, 2.0], schedule: None, window: None }),
        ..spurious(5, 0.0, None)
    };
    let mut t = Tamper::new(&cfg, K, 1, 0).unwrap();
    let o = t.apply(0, &[target(), drone()], W, H);
    let biased = [330.0, 236.0, 56.0, 32.0];
    assert_eq!(o.bias_xywh, Some([10.0, -4.0, 6.0, 2.0]));
    assert_eq!(o.boxes.len(), 7);
    assert_eq!(o.boxes[0].xywh, biased);
    assert_eq!(o.boxes[1], drone());
    // Spurious boxes come from the biased box (q = 0: copies) and are relabelled too.
    for s in &o.boxes[2..] {
        assert_eq!(s.xywh, biased);
    }
    assert!(o.boxes.iter().all(|d| d.class != 81));
    assert_eq!(o.relabelled, 6);
    assert_eq!(o.spurious_added, 5);
}

#[test]
fn bias_only_first_target_box() {
    let cfg = AttackConfig {
        bias: Some(BiasConfig { dxywh: [1.0, 2.0, 3.0, 4.0], schedule: None, window: None }),
        ..AttackConfig::default()
    };
    let mut t = Tamper::new(&cfg, K, 1, 0).unwrap();
    let o = t.apply(0, &[drone(), target(), target()], W, H);
    assert_eq!(o.boxes[0], drone());
    assert_eq!(o.boxes[1].xywh, [321.0, 242.0, 53.0, 34.0]);
    assert_eq!(o.boxes[2], target());
    let o = t.apply(1, &[drone()], W, H);
    assert_eq!(o.bias_xywh, None);
    assert_eq!(o.boxes, vec![drone()]);
}

#[test]
fn passthrough() {
    let mut t = Tamper::new(&AttackConfig::default(), K, 1, 0).unwrap();
    assert!(t.is_passthrough());
    let frame = [drone(), target(), Detection { class: 81, conf: f64::NAN, xywh: [-1.0; 4] }];
    for k in 0..K {
        let o = t.apply(k, &frame, W, H);
        assert_eq!(o.boxes.len(), 3);
        assert_eq!(o.boxes[..2], frame[..2]);
        assert!(o.boxes[2].conf.is_nan());
        assert_eq!(o.delay_s, 0.0);
        assert!(!o.lost && !o.misclassification_active);
        assert_eq!((o.relabelled, o.removed, o.spurious_added, o.bias_xywh), (0, 0, 0, None));
    }
    assert!(!Tamper::new(&spurious(0, 0.0, None), K, 1, 0).unwrap().is_passthrough());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn spurious_rule_holds_for_random_boxes(
        xc in 0.0f64..700.0, yc in 0.0f64..500.0, w in 0.0f64..300.0, h in 0.0f64..300.0,
        conf in 0.0f64..1.0, q in 0.0f64..3.0, seed in any::<u64>(),
    ) {
        check_spurious(Detection { class: 81, conf, xywh: [xc, yc, w, h] }, 8, q, W, H, seed);
    }
}

#[test]
fn spurious_draws_change_from_tick_to_tick() {
    let mut t = Tamper::new(&spurious(4, 0.5, None), K, 1, 0).unwrap();
    let a = t.apply(0, &[target()], W, H).boxes;
    let b = t.apply(1, &[target()], W, H).boxes;
    assert_eq!(a[0], b[0]);
    assert_ne!(a[1..], b[1..]);
    // Within a frame the b boxes differ from each other.
    assert_ne!(a[1], a[2]);
}
