//! `ImageTamper`: per-tick determinism keyed by (seed, robot, tick), schedules and windows,
//! independent streams per model, and the outcome it reports.

use advswarm_attacker::image::{Change, PixelRect, RgbFrame};
use advswarm_attacker::{AttackConfig, Detection, ImageOutcome, ImageTamper};

const K: u64 = 200;
const W: u32 = 48;
const H: u32 = 32;

fn cfg(text: &str) -> AttackConfig {
    toml::from_str(text).unwrap_or_else(|e| panic!("{text}: {e}"))
}

fn frame() -> Vec<u8> {
    (0..W * H * 3).map(|i| (i * 13 % 251) as u8).collect()
}

fn boxes() -> Vec<Detection> {
    vec![
        Detection { class: 80, conf: 0.5, xywh: [5.0, 5.0, 4.0, 4.0] },
        Detection { class: 81, conf: 0.9, xywh: [24.0, 16.0, 12.0, 10.0] },
    ]
}

fn run(t: &mut ImageTamper, tick: u64) -> (Vec<u8>, ImageOutcome) {
    let mut data = frame();
    let out = t.apply(tick, &mut RgbFrame::new(&mut data, W, H).unwrap(), &boxes()).unwrap();
    (data, out)
}

const ALL: &str = r#"
[image.noise]
eps = 6.0
[image.occlusion]
fraction = 0.5
fill = "noise"
[image.paste]
b = 3
q = 0.5
"#;

#[test]
fn a_tick_replayed_gives_the_same_bytes() {
    let c = cfg(ALL);
    let mut a = ImageTamper::new(&c, K, 7, 1).unwrap();
    let mut b = ImageTamper::new(&c, K, 7, 1).unwrap();
    let forward: Vec<_> = (0..20).map(|k| run(&mut a, k)).collect();
    // Another order, with repeats: each tick's output depends on the tick alone.
    for k in (0..20).rev().chain([3, 3, 11]) {
        assert_eq!(run(&mut b, k), forward[k as usize], "tick {k}");
    }
    assert_ne!(forward[0].0, forward[1].0, "ticks differ");
    assert_ne!(forward[0].0, frame());
}

#[test]
fn seed_and_robot_change_the_draws() {
    let c = cfg(ALL);
    let at = |seed, stream| run(&mut ImageTamper::new(&c, K, seed, stream).unwrap(), 5).0;
    assert_ne!(at(7, 1), at(8, 1));
    assert_ne!(at(7, 1), at(7, 2));
    assert_eq!(at(7, 1), at(7, 1));
}

#[test]
fn outcome_reports_what_was_done() {
    let mut t = ImageTamper::new(&cfg(ALL), K, 7, 1).unwrap();
    let (data, out) = run(&mut t, 9);
    assert_eq!(out.active.names(), "paste+occlusion+noise");
    assert_eq!(out.total, Change::between(&frame(), &data));
    assert!(out.total.linf > 0 && out.noise.is_some() && out.perturbation.is_none());
    let occ = out.occlusion.as_ref().unwrap();
    assert_eq!(occ.target, Some(PixelRect { x0: 18, y0: 11, x1: 30, y1: 21 }));
    assert!((occ.covered_fraction - 0.5).abs() < 0.05);
    assert_eq!(out.pasted() + out.paste.as_ref().unwrap().skipped, 3);
    assert!(!out.no_target());

    // No target among the oracle boxes: occlusion and paste do nothing and say so.
    let mut data = frame();
    let out = t.apply(9, &mut RgbFrame::new(&mut data, W, H).unwrap(), &boxes()[..1]).unwrap();
    assert!(out.no_target());
    assert_eq!(out.pasted(), 0);
}

#[test]
fn models_draw_from_their_own_streams() {
    // Noise alone and noise after an occlusion: outside the target box (which the occlusion
    // alone writes), the noise is the same.
    let only = cfg("[image.noise]\neps = 6.0\n");
    let with = cfg("[image.noise]\neps = 6.0\n[image.occlusion]\nfraction = 1.0\n");
    let (a, _) = run(&mut ImageTamper::new(&only, K, 3, 0).unwrap(), 4);
    let (b, out) = run(&mut ImageTamper::new(&with, K, 3, 0).unwrap(), 4);
    let rect = out.occlusion.unwrap().target.unwrap();
    let mut inside_differs = false;
    for y in 0..H {
        for x in 0..W {
            let i = ((y * W + x) * 3) as usize;
            if rect.contains(x, y) {
                inside_differs |= a[i..i + 3] != b[i..i + 3];
            } else {
                assert_eq!(a[i..i + 3], b[i..i + 3], "({x}, {y})");
            }
        }
    }
    assert!(inside_differs);
}

#[test]
fn schedules_and_windows_gate_each_model() {
    let c = cfg("[image.noise]\neps = 4.0\nschedule = { n = 200, p = 0.5 }\n");
    let mut t = ImageTamper::new(&c, K, 11, 0).unwrap();
    let mut on = 0;
    for k in 0..K {
        let (data, out) = run(&mut t, k);
        assert_eq!(out.active.noise, t.active_at(k).noise);
        assert_eq!(out.active.noise, data != frame(), "tick {k}");
        on += u32::from(out.active.noise);
    }
    assert!((70..130).contains(&on), "Bin(200, 0.5): {on}");

    let never = cfg("[image.noise]\neps = 4.0\nschedule = { n = 10, p = 0.0 }\n");
    let mut t = ImageTamper::new(&never, K, 11, 0).unwrap();
    for k in 0..K {
        let (data, out) = run(&mut t, k);
        assert!(data == frame() && !out.active.any() && !t.active_at(k).any(), "tick {k}");
    }

    let windowed = cfg("window = { start_tick = 5, end_tick = 50 }\n[image.noise]\neps = 4.0\n\
         window = { start_tick = 10 }\n");
    let t = ImageTamper::new(&windowed, K, 11, 0).unwrap();
    let active: Vec<u64> = (0..K).filter(|&k| t.active_at(k).noise).collect();
    assert_eq!(active, (10..50).collect::<Vec<_>>());
}

#[test]
fn inactive_ticks_leave_the_frame_alone() {
    let c = cfg("[image.paste]\nb = 4\nq = 0.5\nwindow = { start_tick = 100 }\n");
    let mut t = ImageTamper::new(&c, K, 1, 0).unwrap();
    let (data, out) = run(&mut t, 3);
    assert_eq!(data, frame());
    assert!(!out.active.any() && out.paste.is_none() && out.total == Change::default());
    assert_eq!(out.active.names(), "");
}
