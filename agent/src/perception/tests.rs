use super::*;

/// A YOLOv5 `[1, N, 5+nc]` tensor from (cx, cy, w, h, objectness, class, class score) rows.
fn v5(nc: usize, rows: &[(f32, f32, f32, f32, f32, usize, f32)]) -> (Vec<f32>, Vec<usize>) {
    let mut data = Vec::new();
    for &(cx, cy, w, h, obj, class, score) in rows {
        let mut row = vec![cx, cy, w, h, obj];
        row.extend((0..nc).map(|c| if c == class { score } else { 0.0 }));
        data.extend(row);
    }
    (data, vec![1, rows.len(), 5 + nc])
}

fn close(a: [f64; 4], b: [f64; 4]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-3)
}

fn accounted(s: &PostprocessStats, out: usize) {
    let d = s.decode;
    assert_eq!(d.rows, d.non_finite + d.below_threshold + d.other_batch + d.bad_class + d.kept);
    assert_eq!(d.kept, s.unmapped_class + s.nms.input);
    let n = s.nms;
    assert_eq!(n.input, n.invalid + n.below_threshold + n.suppressed + n.over_cap + n.kept);
    assert_eq!(n.kept, s.outside_image + out);
}

#[test]
fn reference_yolov7_tiny_on_a_tello_frame() {
    // 960x720 → 640x480 at (0, 80). A jackal at image centre (480, 360), 96x48 px, is at
    // network (320, 320), 64x32.
    let (data, shape) = v5(
        82,
        &[
            (320.0, 320.0, 64.0, 32.0, 0.9, 81, 0.9), // the jackal, 0.81
            (322.0, 321.0, 64.0, 32.0, 0.8, 81, 0.9), // a duplicate, suppressed
            (322.0, 321.0, 64.0, 32.0, 0.8, 80, 0.9), // a drone on it: another class, kept
            (100.0, 40.0, 20.0, 20.0, 0.9, 0, 0.9),   // wholly in the top band
            (500.0, 400.0, 10.0, 10.0, 0.3, 2, 0.3),  // 0.09, below 0.15
            (f32::NAN, 0.0, 1.0, 1.0, 0.9, 2, 0.9),   // non-finite
            (10.0, 600.0, -5.0, 5.0, 0.9, 2, 0.9),    // negative width
        ],
    );
    let lb = Letterbox::with_default_input(960, 720).unwrap();
    let layout = OutputLayout::detect(&shape, Some(82)).unwrap();
    let (dets, stats) =
        postprocess(layout, &data, &shape, &lb, &ClassMap::default(), &NmsConfig::default())
            .unwrap();
    assert_eq!(dets.len(), 2, "{dets:?}");
    assert_eq!(dets[0].class, 81);
    assert!((dets[0].conf - 0.81).abs() < 1e-6);
    assert!(close(dets[0].xywh, [480.0, 360.0, 96.0, 48.0]), "{:?}", dets[0]);
    assert_eq!(dets[1].class, 80);
    assert!(close(dets[1].xywh, [483.0, 361.5, 96.0, 48.0]), "{:?}", dets[1]);
    assert_eq!(stats.decode.non_finite, 1);
    assert_eq!(stats.decode.below_threshold, 1);
    assert_eq!((stats.nms.invalid, stats.nms.suppressed), (1, 1));
    assert_eq!(stats.outside_image, 1);
    accounted(&stats, dets.len());
}

#[test]
fn two_class_yolov8_is_remapped_by_config() {
    // [1, 4+2, 2]: candidate 0 is model class 1 (jackal), candidate 1 model class 0 (drone).
    #[rustfmt::skip]
    let data = [
        320.0, 100.0, // cx
        320.0, 300.0, // cy
        64.0, 20.0,   // w
        32.0, 20.0,   // h
        0.1, 0.7,     // model class 0
        0.95, 0.2,    // model class 1
    ];
    let classes = ClassMap::from_config(&ClassConfig {
        names: None,
        model_to_ours: Some(vec![classes::DRONE, classes::JACKAL_UGV]),
    })
    .unwrap();
    let lb = Letterbox::with_default_input(640, 480).unwrap();
    let shape = [1, 6, 2];
    let layout = OutputLayout::detect(&shape, Some(classes.model_classes())).unwrap();
    assert_eq!(layout, OutputLayout::YoloV8);
    let (dets, stats) =
        postprocess(layout, &data, &shape, &lb, &classes, &NmsConfig::default()).unwrap();
    let got: Vec<_> = dets.iter().map(|d| (d.class, d.xywh)).collect();
    assert!(got[0].0 == 81 && close(got[0].1, [320.0, 240.0, 64.0, 32.0]), "{got:?}");
    assert!(got[1].0 == 80 && close(got[1].1, [100.0, 220.0, 20.0, 20.0]), "{got:?}");
    assert_eq!(classes.name(u32::from(dets[0].class)), Some("jackal-UGV"));
    accounted(&stats, dets.len());
}

#[test]
fn end_to_end_classes_outside_the_map_are_counted() {
    #[rustfmt::skip]
    let data = [
        0.0, 10.0, 90.0, 50.0, 130.0, 81.0, 0.9,
        0.0, 10.0, 90.0, 50.0, 130.0, 90.0, 0.9, // beyond the 82 classes
    ];
    let lb = Letterbox::with_default_input(640, 480).unwrap();
    let layout = OutputLayout::YoloV7EndToEnd;
    let (dets, stats) =
        postprocess(layout, &data, &[2, 7], &lb, &ClassMap::default(), &NmsConfig::default())
            .unwrap();
    assert_eq!(
        dets,
        [Detection { class: 81, conf: f64::from(0.9f32), xywh: [30.0, 30.0, 40.0, 40.0] }]
    );
    assert_eq!(stats.unmapped_class, 1);
    accounted(&stats, dets.len());
}

#[test]
fn bad_tensors_and_configs_are_errors_not_panics() {
    let lb = Letterbox::with_default_input(640, 480).unwrap();
    let (m, nms) = (ClassMap::default(), NmsConfig::default());
    let e = postprocess(OutputLayout::YoloV5, &[0.0; 3], &[1, 1, 87], &lb, &m, &nms).unwrap_err();
    assert!(matches!(e, PerceptionError::Decode(DecodeError::SizeMismatch { .. })));
    assert_eq!(e.to_string(), "output shape [1, 1, 87] holds 87 values, but the tensor has 3");
    let e = postprocess(OutputLayout::YoloV8, &[0.0; 15], &[1, 3, 5], &lb, &m, &nms).unwrap_err();
    assert!(e.to_string().starts_with("output shape [1, 3, 5] does not fit layout yolov8"), "{e}");
    let bad = NmsConfig { iou_threshold: 2.0, ..nms };
    let e = postprocess(OutputLayout::YoloV5, &[], &[1, 0, 87], &lb, &m, &bad).unwrap_err();
    assert_eq!(e, PerceptionError::Nms(NmsConfigError::IouThreshold(2.0)));
    // All-NaN output of the right shape: nothing, counted.
    let (dets, stats) =
        postprocess(OutputLayout::YoloV5, &[f32::NAN; 87 * 4], &[1, 4, 87], &lb, &m, &nms).unwrap();
    assert!(dets.is_empty());
    assert_eq!(stats.decode.non_finite, 4);
}
