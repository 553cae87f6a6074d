//! Same configuration, seed and commands → bit-identical truth and sensor outputs, whatever the
//! order in which the drones are sensed; another seed → other numbers.

mod common;

use advswarm_sim::{Sensed, TruthSample, World, WorldConfig};
use common::spec;

const STEPS: usize = 500;

/// Every noise source on, gusts included.
fn noisy() -> WorldConfig {
    let mut cfg = WorldConfig::default();
    cfg.wind.gust_sigma = 0.1;
    cfg.wind.constant = [0.01, 0.0, 0.0];
    cfg.oracle.p_detect = 0.8;
    cfg
}

fn world(seed: u64) -> World {
    let drones = [
        spec("a", [-2.0, 0.0, 0.7], 0.0),
        spec("b", [-2.9, 0.3, 0.7], 0.0),
        spec("c", [-2.5, -0.8, 0.7], 0.2),
    ];
    World::new(&noisy(), &drones, seed).unwrap()
}

/// A deterministic, varied command sequence (a small LCG, no dependence on the world).
fn commands(k: usize) -> Vec<[i8; 4]> {
    (0..3)
        .map(|i| {
            let mut x = (k as u64 * 3 + i as u64).wrapping_mul(6364136223846793005).wrapping_add(1);
            let mut ch = || {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((x >> 33) % 61) as i8 - 30
            };
            [ch(), ch(), ch() / 3, ch() / 4]
        })
        .collect()
}

/// All the numbers of a truth sample and a sensor reading, as bits.
fn bits(t: &TruthSample, s: &Sensed) -> Vec<u64> {
    let mut v: Vec<u64> =
        t.position.iter().chain(&t.velocity).chain(&t.attitude).map(|x| x.to_bits()).collect();
    v.extend(s.velocity.iter().chain(&s.attitude).chain(&s.velocity_var).map(|x| x.to_bits()));
    v.push(s.height.to_bits());
    for d in &s.detections {
        v.push(u64::from(d.class));
        v.push(d.conf.to_bits());
        v.extend(d.xywh.iter().map(|x| x.to_bits()));
    }
    v
}

/// Runs `STEPS` ticks, sensing the drones in `order` each tick (skipping drones not in it),
/// and returns per drone the bit log.
fn run(seed: u64, order: &[usize]) -> Vec<Vec<u64>> {
    let mut w = world(seed);
    let mut log = vec![vec![]; w.len()];
    for k in 0..STEPS {
        for &i in order {
            let s = w.sense(i).unwrap();
            log[i].extend(bits(&w.truth(i).unwrap(), &s));
        }
        w.step(0.02, &commands(k)).unwrap();
    }
    for (i, l) in log.iter_mut().enumerate() {
        let t = w.truth(i).unwrap();
        l.extend(t.position.iter().chain(&t.velocity).map(|x| x.to_bits()));
    }
    log
}

#[test]
fn same_seed_same_commands_bit_identical() {
    let a = run(42, &[0, 1, 2]);
    let b = run(42, &[0, 1, 2]);
    assert_eq!(a, b);
    // The run is not trivially constant: boxes were seen and the drones moved.
    // 21 numbers per tick without boxes: longer logs mean boxes were seen.
    assert!(a.iter().all(|l| l.len() > STEPS * 21 + 6));
}

#[test]
fn sensing_order_does_not_change_any_drones_numbers() {
    let a = run(42, &[0, 1, 2]);
    let b = run(42, &[2, 0, 1]);
    assert_eq!(a, b);
    // Not sensing drone 1 at all leaves drones 0 and 2 (and everyone's truth) unchanged.
    let c = run(42, &[2, 0]);
    assert_eq!((&a[0], &a[2]), (&c[0], &c[2]));
}

#[test]
fn a_different_seed_gives_different_numbers() {
    let a = run(42, &[0, 1, 2]);
    let b = run(43, &[0, 1, 2]);
    for i in 0..3 {
        assert_ne!(a[i], b[i], "drone {i}");
    }
}

#[test]
fn sensing_does_not_disturb_the_dynamics() {
    let mut w1 = world(5);
    let mut w2 = world(5);
    for k in 0..100 {
        for i in 0..3 {
            let _ = w1.sense(i);
            let _ = w1.sense(i);
        }
        w1.step(0.02, &commands(k)).unwrap();
        w2.step(0.02, &commands(k)).unwrap();
    }
    for i in 0..3 {
        assert_eq!(w1.truth(i), w2.truth(i));
    }
}

#[test]
fn each_drone_and_each_purpose_has_its_own_stream() {
    // Two drones in the same state must still get different noise, and a drone's sensing noise
    // must not replay its process noise.
    let mut cfg = WorldConfig::default();
    cfg.dynamics.accel_noise_xy = 1.0;
    cfg.vio.velocity_sigma = 1.0;
    let drones = [spec("a", [-2.0, 0.0, 1.0], 0.0), spec("b", [-2.0, 0.0, 1.0], 0.0)];
    let mut w = World::new(&cfg, &drones, 9).unwrap();
    let (sa, sb) = (w.sense(0).unwrap(), w.sense(1).unwrap());
    assert_ne!(sa.velocity, sb.velocity);
    assert_ne!(sa.detections, sb.detections);
    w.step(0.02, &[[0; 4], [0; 4]]).unwrap();
    assert_ne!(w.truth(0).unwrap().velocity, w.truth(1).unwrap().velocity);
}
