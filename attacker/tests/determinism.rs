//! Same (cfg, ticks, seed, stream) → identical outcomes; seed or stream changes them; models
//! draw from independent streams.

mod common;

use advswarm_attacker::{
    AttackConfig, BiasConfig, DelayModel, LatencyConfig, MisclassificationConfig, Outcome,
    ScheduleConfig, SpuriousConfig, Tamper,
};
use common::*;

fn full() -> AttackConfig {
    AttackConfig {
        targets: vec!["r2".into()],
        misclassification: Some(MisclassificationConfig {
            n: Some(200),
            p: 0.2,
            relabel_to: Some(4),
            window: None,
        }),
        spurious: Some(SpuriousConfig {
            b: 5,
            q: 0.75,
            noise_scale: Default::default(),
            schedule: Some(ScheduleConfig { n: 400, p: 0.3 }),
            window: None,
        }),
        bias: Some(BiasConfig { dxywh: [10.0, 0.0, -5.0, 0.0], schedule: None, window: None }),
        latency: Some(LatencyConfig {
            delay: Some(DelayModel::Exponential { mean_s: 0.02 }),
            drop_p: 0.1,
            window: None,
        }),
        ..AttackConfig::default()
    }
}

fn run(cfg: &AttackConfig, seed: u64, stream: u64) -> Vec<Outcome> {
    let mut t = Tamper::new(cfg, K, seed, stream).unwrap();
    (0..K).map(|k| t.apply(k, &[drone(), target()], W, H)).collect()
}

/// Bit-for-bit comparison (PartialEq on f64 would also accept -0.0 == 0.0).
fn bits(o: &[Outcome]) -> Vec<u64> {
    let mut v = Vec::new();
    for o in o {
        v.push(o.delay_s.to_bits());
        v.push(u64::from(o.lost) | u64::from(o.misclassification_active) << 1);
        v.push(u64::from(o.relabelled) << 32 | u64::from(o.spurious_added));
        for d in &o.boxes {
            v.push(u64::from(d.class));
            v.push(d.conf.to_bits());
            v.extend(d.xywh.iter().map(|x| x.to_bits()));
        }
    }
    v
}

#[test]
fn same_seed_same_outcomes() {
    let a = run(&full(), 1, 2);
    let b = run(&full(), 1, 2);
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(a, b);
}

#[test]
fn different_seed_or_stream_differs() {
    let a = bits(&run(&full(), 1, 2));
    assert_ne!(a, bits(&run(&full(), 2, 2)));
    assert_ne!(a, bits(&run(&full(), 1, 3)));
}

#[test]
fn outcome_depends_only_on_tick_not_history() {
    let cfg = full();
    let mut seq = Tamper::new(&cfg, K, 4, 0).unwrap();
    let all: Vec<Outcome> = (0..K).map(|k| seq.apply(k, &[target()], W, H)).collect();
    let mut skip = Tamper::new(&cfg, K, 4, 0).unwrap();
    for k in (0..K).rev().step_by(7) {
        // Different earlier inputs (an empty frame, another frame) must not matter.
        let _ = skip.apply(k + 1, &[], W, H);
        assert_eq!(skip.apply(k, &[target()], W, H), all[k as usize]);
    }
}

#[test]
fn enabling_a_model_does_not_shift_another() {
    let only_latency = AttackConfig { latency: full().latency, ..AttackConfig::default() };
    let lat = run(&only_latency, 8, 1);
    let all = run(&full(), 8, 1);
    for (a, b) in lat.iter().zip(&all) {
        assert_eq!(a.delay_s.to_bits(), b.delay_s.to_bits());
        assert_eq!(a.lost, b.lost);
    }
    let only_spurious = AttackConfig {
        spurious: Some(SpuriousConfig {
            b: 5,
            q: 0.75,
            noise_scale: Default::default(),
            schedule: None,
            window: None,
        }),
        ..AttackConfig::default()
    };
    let with_latency = AttackConfig { latency: full().latency, ..only_spurious.clone() };
    assert_eq!(
        run(&only_spurious, 8, 1).into_iter().map(|o| o.boxes).collect::<Vec<_>>(),
        run(&with_latency, 8, 1).into_iter().map(|o| o.boxes).collect::<Vec<_>>()
    );
}

#[test]
fn latency_models() {
    let mk = |delay, drop_p| AttackConfig {
        latency: Some(LatencyConfig { delay: Some(delay), drop_p, window: None }),
        ..AttackConfig::default()
    };
    let fixed = run(&mk(DelayModel::Fixed { s: 0.05 }, 0.0), 1, 0);
    assert!(fixed.iter().all(|o| o.delay_s == 0.05 && !o.lost));

    let uni = run(&mk(DelayModel::Uniform { min_s: 0.01, max_s: 0.03 }, 1.0), 1, 0);
    assert!(uni.iter().all(|o| (0.01..=0.03).contains(&o.delay_s) && o.lost));
    let mean = uni.iter().map(|o| o.delay_s).sum::<f64>() / K as f64;
    assert!((mean - 0.02).abs() < 0.002, "{mean}");

    let exp = run(&mk(DelayModel::Exponential { mean_s: 0.1 }, 0.25), 1, 0);
    assert!(exp.iter().all(|o| o.delay_s.is_finite() && o.delay_s >= 0.0));
    let mean = exp.iter().map(|o| o.delay_s).sum::<f64>() / K as f64;
    assert!((mean - 0.1).abs() < 0.015, "{mean}");
    let lost = exp.iter().filter(|o| o.lost).count() as f64 / K as f64;
    assert!((lost - 0.25).abs() < 0.05, "{lost}");
    // Lost messages still carry the boxes (the node publishes nothing).
    assert!(exp.iter().all(|o| o.boxes.len() == 2));
}

#[test]
fn windows_gate_models() {
    let mut cfg = full();
    cfg.window = Some(advswarm_attacker::Window { start_tick: 100, end_tick: Some(200) });
    let mut t = Tamper::new(&cfg, K, 3, 0).unwrap();
    for k in (0..100).chain(200..K) {
        let o = t.apply(k, &[drone(), target()], W, H);
        assert_eq!(o.boxes, vec![drone(), target()]);
        assert!(!o.lost && o.delay_s == 0.0 && !o.misclassification_active);
        assert_eq!(o.bias_xywh, None);
    }
    let mut cfg = AttackConfig { bias: full().bias, ..AttackConfig::default() };
    cfg.bias.as_mut().unwrap().window =
        Some(advswarm_attacker::Window { start_tick: 10, end_tick: None });
    let mut t = Tamper::new(&cfg, K, 3, 0).unwrap();
    assert_eq!(t.apply(9, &[target()], W, H).bias_xywh, None);
    assert_eq!(t.apply(10, &[target()], W, H).bias_xywh, Some([10.0, 0.0, -5.0, 0.0]));
    assert_eq!(t.apply(5000, &[target()], W, H).boxes[0].xywh, [330.0, 240.0, 45.0, 30.0]);
}

#[test]
fn attack_log_mapping() {
    use advswarm_protocol::{Header, RobotId, SwarmName};
    let mut t = Tamper::new(&full(), K, 1, 0).unwrap();
    let o = (0..K).map(|k| t.apply(k, &[target()], W, H)).find(|o| o.lost).unwrap();
    let header =
        Header::new(SwarmName::new("lab").unwrap(), RobotId::new("attacker").unwrap(), 3, 0);
    let log = o.to_log(header, RobotId::new("r2").unwrap());
    assert_eq!(log.dropped, o.removed + o.boxes.len() as u32);
    assert_eq!(log.relabelled, o.relabelled);
    assert_eq!(log.spurious_added, o.spurious_added);
    assert_eq!(log.bias_xywh, o.bias_xywh);
    assert_eq!(log.delay_s, o.delay_s);
}
