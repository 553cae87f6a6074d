//! Bad inputs never panic; untouched values pass through bit for bit.

mod common;

use advswarm_attacker::{
    AttackConfig, BiasConfig, DelayModel, Detection, LatencyConfig, MisclassificationConfig,
    SpuriousConfig, Tamper,
};
use common::*;
use proptest::prelude::*;

fn everything(b: u32, relabel_to: Option<u16>) -> AttackConfig {
    AttackConfig {
        misclassification: Some(MisclassificationConfig {
            n: Some(10),
            p: 0.5,
            relabel_to,
            window: None,
        }),
        spurious: Some(SpuriousConfig {
            b,
            q: 0.75,
            noise_scale: Default::default(),
            schedule: None,
            window: None,
        }),
        bias: Some(BiasConfig { dxywh: [3.0, 0.0, 0.0, 0.0], schedule: None, window: None }),
        latency: Some(LatencyConfig {
            delay: Some(DelayModel::Exponential { mean_s: 0.01 }),
            drop_p: 0.1,
            window: None,
        }),
        ..AttackConfig::default()
    }
}

#[test]
fn nonfinite_nominal_adds_nothing_and_passes_through() {
    let mut t = Tamper::new(
        &AttackConfig { bias: everything(5, None).bias, ..spurious(5, 0.5, None) },
        K,
        1,
        0,
    )
    .unwrap();
    for bad in [
        Detection { class: 81, conf: 0.9, xywh: [f64::NAN, 1.0, 2.0, 3.0] },
        Detection { class: 81, conf: 0.9, xywh: [1.0, f64::INFINITY, 2.0, 3.0] },
        Detection { class: 81, conf: f64::NAN, xywh: [10.0, 10.0, 2.0, 3.0] },
        Detection { class: 81, conf: 0.9, xywh: [f64::MAX, 10.0, -f64::MAX, 3.0] },
    ] {
        let o = t.apply(0, &[bad, drone()], W, H);
        assert_eq!(o.spurious_added, 0);
        assert!(o.spurious_skipped_nonfinite);
        assert_eq!(o.boxes.len(), 2);
        assert_eq!(o.boxes[1], drone());
        let finite_xywh = bad.xywh.iter().all(|v| v.is_finite());
        if !finite_xywh {
            // Not biased: bit for bit.
            assert_eq!(o.bias_xywh, None);
            let got: Vec<u64> = o.boxes[0].xywh.iter().map(|v| v.to_bits()).collect();
            let want: Vec<u64> = bad.xywh.iter().map(|v| v.to_bits()).collect();
            assert_eq!(got, want);
        }
    }
}

#[test]
fn negative_boxes_and_zero_image() {
    let mut t = Tamper::new(&spurious(20, 0.75, None), K, 1, 0).unwrap();
    let neg = Detection { class: 81, conf: -0.5, xywh: [-10.0, 20.0, -30.0, 5.0] };
    let o = t.apply(0, &[neg], 0, 0);
    assert_eq!(o.boxes[0], neg);
    assert_eq!(o.spurious_added, 20);
    // Image 0 x 0: every corner clamps to 0.
    assert!(o.boxes[1..].iter().all(|d| d.xywh == [0.0; 4]));
    assert!(o.boxes[1..].iter().all(|d| d.conf == -0.55));
    let o = t.apply(1, &[target()], 0, H);
    assert!(o.boxes[1..].iter().all(|d| d.xywh[0] == 0.0 && d.xywh[2] == 0.0));
}

#[test]
fn empty_frames() {
    let mut t = Tamper::new(&everything(5, Some(4)), K, 1, 0).unwrap();
    for k in 0..K {
        let o = t.apply(k, &[], W, H);
        assert!(o.boxes.is_empty());
        assert_eq!((o.relabelled, o.removed, o.spurious_added), (0, 0, 0));
        assert!(o.delay_s.is_finite() && o.delay_s >= 0.0);
    }
}

#[test]
fn overload_ten_thousand_boxes() {
    let mut t = Tamper::new(&spurious(10_000, 0.75, None), K, 1, 0).unwrap();
    for k in 0..5 {
        let o = t.apply(k, &[drone(), target()], W, H);
        assert_eq!(o.boxes.len(), 10_002);
        assert_eq!(o.spurious_added, 10_000);
        assert!(o.boxes.capacity() <= 10_002 + 16, "one allocation of the right size");
    }
    let mut t = Tamper::new(&everything(10_000, None), K, 1, 0).unwrap();
    let o =
        (0..K).map(|k| t.apply(k, &[target()], W, H)).find(|o| o.misclassification_active).unwrap();
    assert_eq!(o.removed, 10_001);
    assert!(o.boxes.is_empty());
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]
    #[test]
    fn never_panics(
        raw in proptest::collection::vec(
            (prop_oneof![Just(81u16), Just(80u16), any::<u16>()], any::<f64>(), any::<[f64; 4]>()),
            0..6,
        ),
        wid in prop_oneof![Just(0u32), Just(640u32), any::<u32>()],
        hei in prop_oneof![Just(0u32), Just(480u32), any::<u32>()],
        tick in prop_oneof![0u64..2000, any::<u64>()],
        remove in any::<bool>(),
        q in prop_oneof![Just(0.0f64), 0.0f64..10.0, Just(1e300)],
    ) {
        let boxes: Vec<Detection> =
            raw.iter().map(|&(class, conf, xywh)| Detection { class, conf, xywh }).collect();
        let mut cfg = everything(7, if remove { None } else { Some(4) });
        cfg.spurious.as_mut().unwrap().q = q;
        let mut t = Tamper::new(&cfg, K, 3, 1).unwrap();
        let o = t.apply(tick, &boxes, wid, hei);
        prop_assert!(o.delay_s.is_finite() && o.delay_s >= 0.0);
        // Boxes of other classes come through bit for bit, in order.
        let others = |v: &[Detection]| -> Vec<(u16, u64, [u64; 4])> {
            v.iter()
                .filter(|d| d.class != 81 && d.class != 4)
                .map(|d| (d.class, d.conf.to_bits(), d.xywh.map(f64::to_bits)))
                .collect()
        };
        prop_assert_eq!(others(&o.boxes), others(&boxes));
    }
}
