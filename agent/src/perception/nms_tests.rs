use super::*;
use proptest::prelude::*;

fn b(class: u32, score: f32, x0: f32, y0: f32, x1: f32, y1: f32) -> RawDetection {
    RawDetection { class, score, x0, y0, x1, y1 }
}

fn run(dets: &[RawDetection]) -> (Vec<RawDetection>, NmsStats) {
    nms(dets, &NmsConfig::default())
}

/// The textbook O(n²) greedy NMS, to check [`nms`] against.
fn reference(dets: &[RawDetection], cfg: &NmsConfig) -> Vec<RawDetection> {
    let mut c: Vec<_> =
        dets.iter().copied().filter(|d| is_valid(d) && d.score > cfg.conf_threshold).collect();
    c.sort_by(|a, b| b.score.partial_cmp(&a.score).unwrap());
    let mut keep: Vec<RawDetection> = Vec::new();
    for d in c {
        if keep.len() == cfg.max_detections {
            break;
        }
        if !keep.iter().any(|k| k.class == d.class && iou(k, &d) > cfg.iou_threshold) {
            keep.push(d);
        }
    }
    keep
}

#[test]
fn defaults_are_yolo_and_the_reference() {
    let cfg = NmsConfig::default();
    assert_eq!((cfg.iou_threshold, cfg.conf_threshold, cfg.max_detections), (0.45, 0.15, 300));
    assert_eq!(cfg.validate(), Ok(()));
}

#[test]
fn empty_input() {
    let (kept, stats) = run(&[]);
    assert!(kept.is_empty());
    assert_eq!(stats, NmsStats::default());
}

#[test]
fn one_box_is_kept() {
    let d = b(81, 0.9, 0.0, 0.0, 10.0, 10.0);
    let (kept, stats) = run(&[d]);
    assert_eq!(kept, [d]);
    assert_eq!(stats, NmsStats { input: 1, kept: 1, ..NmsStats::default() });
}

#[test]
fn identical_boxes_keep_one() {
    let d = b(0, 0.5, 1.0, 1.0, 5.0, 5.0);
    let (kept, stats) = run(&[d, d, d]);
    assert_eq!(kept, [d]);
    assert_eq!((stats.suppressed, stats.kept), (2, 1));
    assert_eq!(iou(&d, &d), 1.0);
}

#[test]
fn touching_boxes_have_zero_iou_and_both_stay() {
    let a = b(0, 0.9, 0.0, 0.0, 10.0, 10.0);
    let right = b(0, 0.8, 10.0, 0.0, 20.0, 10.0);
    let corner = b(0, 0.7, 10.0, 10.0, 20.0, 20.0);
    assert_eq!((iou(&a, &right), iou(&a, &corner)), (0.0, 0.0));
    assert_eq!(run(&[a, right, corner]).0, [a, right, corner]);
}

#[test]
fn different_classes_overlapping_fully_are_both_kept() {
    let drone = b(80, 0.6, 0.0, 0.0, 10.0, 10.0);
    let jackal = b(81, 0.9, 0.0, 0.0, 10.0, 10.0);
    let (kept, stats) = run(&[drone, jackal]);
    assert_eq!(kept, [jackal, drone]);
    assert_eq!(stats.suppressed, 0);
}

#[test]
fn zero_area_inverted_and_non_finite_boxes_are_dropped_and_counted() {
    let ok = b(0, 0.9, 0.0, 0.0, 10.0, 10.0);
    let bad = [
        b(0, 0.9, 5.0, 5.0, 5.0, 9.0),               // zero width
        b(0, 0.9, 5.0, 5.0, 9.0, 5.0),               // zero height
        b(0, 0.9, 9.0, 5.0, 5.0, 9.0),               // inverted x
        b(0, 0.9, 5.0, 9.0, 9.0, 5.0),               // inverted y
        b(0, 0.9, f32::NAN, 0.0, 1.0, 1.0),          // NaN coordinate
        b(0, 0.9, f32::NEG_INFINITY, 0.0, 1.0, 1.0), // infinite coordinate
        b(0, f32::NAN, 0.0, 0.0, 1.0, 1.0),          // NaN score
        b(0, f32::INFINITY, 0.0, 0.0, 1.0, 1.0),     // infinite score
    ];
    let mut all = bad.to_vec();
    all.insert(3, ok);
    let (kept, stats) = run(&all);
    assert_eq!(kept, [ok]);
    assert_eq!(stats, NmsStats { input: 9, invalid: 8, kept: 1, ..NmsStats::default() });
}

#[test]
fn equal_scores_keep_input_order() {
    // Disjoint boxes, equal scores: the order is the input's, whatever it is.
    let boxes: Vec<_> =
        (0..20).map(|i| b(i % 3, 0.5, i as f32 * 10.0, 0.0, i as f32 * 10.0 + 5.0, 5.0)).collect();
    assert_eq!(run(&boxes).0, boxes);
    let rev: Vec<_> = boxes.iter().rev().copied().collect();
    assert_eq!(run(&rev).0, rev);
    // Overlapping with equal scores: the earlier one suppresses the later one.
    let first = b(0, 0.5, 0.0, 0.0, 10.0, 10.0);
    let second = b(0, 0.5, 1.0, 0.0, 11.0, 10.0);
    assert_eq!(run(&[first, second]).0, [first]);
    assert_eq!(run(&[second, first]).0, [second]);
}

#[test]
fn iou_exactly_at_the_threshold_is_not_suppressed() {
    // IoU = 1/2 exactly against a threshold of 0.5.
    let a = b(0, 0.9, 0.0, 0.0, 2.0, 1.0);
    let half = b(0, 0.8, 0.0, 0.0, 1.0, 1.0);
    assert_eq!(iou(&a, &half), 0.5);
    let cfg = NmsConfig { iou_threshold: 0.5, ..NmsConfig::default() };
    assert_eq!(nms(&[a, half], &cfg).0.len(), 2);
    // The default 0.45: IoU = 9/20, which rounds to the same f32 as 0.45.
    let long = b(0, 0.9, 0.0, 0.0, 10.0, 1.0);
    let shifted = b(0, 0.8, 1.0, 0.0, 20.0, 1.0);
    assert_eq!(iou(&long, &shifted), 0.45);
    assert_eq!(run(&[long, shifted]).0.len(), 2);
    // A little more overlap is suppressed.
    let more = b(0, 0.8, 1.0, 0.0, 19.99, 1.0);
    assert!(iou(&long, &more) > 0.45);
    assert_eq!(run(&[long, more]).0, [long]);
}

#[test]
fn confidence_threshold_applies_first_and_is_strict() {
    let at = b(0, 0.15, 0.0, 0.0, 1.0, 1.0);
    let above = b(0, 0.150_001, 5.0, 5.0, 6.0, 6.0);
    let (kept, stats) = run(&[at, above]);
    assert_eq!(kept, [above]);
    assert_eq!(stats.below_threshold, 1);
    // A low box does not suppress a higher-IoU neighbour it would have beaten.
    let low = b(0, 0.1, 0.0, 0.0, 10.0, 10.0);
    let ok = b(0, 0.5, 0.0, 0.0, 10.0, 10.0);
    assert_eq!(run(&[low, ok]).0, [ok]);
}

#[test]
fn max_detections_caps_and_counts_the_rest() {
    let boxes: Vec<_> = (0..10)
        .map(|i| b(0, 0.2 + i as f32 * 0.05, i as f32 * 10.0, 0.0, i as f32 * 10.0 + 5.0, 5.0))
        .collect();
    let cfg = NmsConfig { max_detections: 3, ..NmsConfig::default() };
    let (kept, stats) = nms(&boxes, &cfg);
    assert_eq!(kept, [boxes[9], boxes[8], boxes[7]]);
    assert_eq!((stats.kept, stats.over_cap), (3, 7));
    let (kept, stats) = nms(&boxes, &NmsConfig { max_detections: 0, ..cfg });
    assert!(kept.is_empty());
    assert_eq!(stats.over_cap, 10);
}

#[test]
fn invalid_configs_are_rejected() {
    for iou_threshold in [-0.1, 1.5, f32::NAN] {
        let cfg = NmsConfig { iou_threshold, ..NmsConfig::default() };
        assert!(matches!(cfg.validate(), Err(NmsConfigError::IouThreshold(_))));
    }
    let cfg = NmsConfig { conf_threshold: f32::INFINITY, ..NmsConfig::default() };
    assert_eq!(
        cfg.validate().unwrap_err().to_string(),
        "conf_threshold must be in [0, 1], got inf"
    );
}

/// A deterministic pseudo-random sequence in [0, 1) (no rand dependency).
fn lcg(seed: &mut u64) -> f32 {
    *seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
    (*seed >> 40) as f32 / (1u64 << 24) as f32
}

#[test]
fn ten_thousand_boxes_finish_quickly_and_match_the_reference() {
    let mut seed = 7;
    let boxes: Vec<_> = (0..10_000)
        .map(|_| {
            let (x, y) = (lcg(&mut seed) * 600.0, lcg(&mut seed) * 600.0);
            let (w, h) = (5.0 + lcg(&mut seed) * 60.0, 5.0 + lcg(&mut seed) * 60.0);
            b((lcg(&mut seed) * 4.0) as u32, lcg(&mut seed), x, y, x + w, y + h)
        })
        .collect();
    let cfg = NmsConfig { max_detections: 10_000, ..NmsConfig::default() };
    let t = std::time::Instant::now();
    let (kept, stats) = nms(&boxes, &cfg);
    // Generous for debug builds on a loaded machine; a quadratic-in-input blow-up would not be.
    assert!(t.elapsed().as_secs_f64() < 20.0, "took {:?}", t.elapsed());
    assert_eq!(kept, reference(&boxes, &cfg));
    assert_eq!(
        stats.input,
        stats.invalid + stats.below_threshold + stats.suppressed + stats.over_cap + stats.kept
    );
    assert!(stats.below_threshold > 1000 && stats.suppressed > 1000, "{stats:?}");
    // Default cap.
    let (kept, stats) = run(&boxes);
    assert_eq!((kept.len(), stats.kept), (300, 300));
    assert!(stats.over_cap > 0);
}

fn arb_box() -> impl Strategy<Value = RawDetection> {
    (0u32..3, 0.0f32..1.0, 0.0f32..50.0, 0.0f32..50.0, -2.0f32..30.0, -2.0f32..30.0).prop_map(
        |(class, score, x, y, w, h)| {
            // Scores on a coarse grid so that ties happen.
            b(class, (score * 10.0).round() / 10.0, x, y, x + w, y + h)
        },
    )
}

proptest! {
    #[test]
    fn matches_the_reference_and_keeps_its_invariants(
        boxes in prop::collection::vec(arb_box(), 0..60),
        iou_threshold in 0.0f32..=1.0,
        max_detections in 0usize..70,
    ) {
        let cfg = NmsConfig { iou_threshold, max_detections, ..NmsConfig::default() };
        let (kept, stats) = nms(&boxes, &cfg);
        prop_assert_eq!(&kept, &reference(&boxes, &cfg));
        prop_assert!(kept.len() <= max_detections);
        prop_assert!(kept.windows(2).all(|w| w[0].score >= w[1].score));
        for (i, a) in kept.iter().enumerate() {
            for c in &kept[i + 1..] {
                prop_assert!(a.class != c.class || iou(a, c) <= iou_threshold);
            }
        }
        prop_assert_eq!(
            stats.input,
            stats.invalid + stats.below_threshold + stats.suppressed + stats.over_cap + stats.kept
        );
    }
}
