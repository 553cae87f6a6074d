use super::*;

fn raw(class: u32, score: f32, xyxy: [f32; 4]) -> RawDetection {
    RawDetection { class, score, x0: xyxy[0], y0: xyxy[1], x1: xyxy[2], y1: xyxy[3] }
}

fn assert_close(a: &RawDetection, b: &RawDetection) {
    let (fa, fb) = ([a.score, a.x0, a.y0, a.x1, a.y1], [b.score, b.x0, b.y0, b.x1, b.y1]);
    assert_eq!(a.class, b.class, "{a:?} vs {b:?}");
    assert!(fa.iter().zip(fb).all(|(x, y)| (x - y).abs() < 1e-5), "{a:?} vs {b:?}");
}

#[test]
fn detects_the_standard_shapes() {
    assert_eq!(OutputLayout::detect(&[1, 25200, 85], None), Ok(OutputLayout::YoloV5));
    assert_eq!(OutputLayout::detect(&[1, 25200, 87], None), Ok(OutputLayout::YoloV5));
    assert_eq!(OutputLayout::detect(&[1, 84, 8400], None), Ok(OutputLayout::YoloV8));
    assert_eq!(OutputLayout::detect(&[1, 6, 8400], None), Ok(OutputLayout::YoloV8));
    assert_eq!(OutputLayout::detect(&[100, 7], None), Ok(OutputLayout::YoloV7EndToEnd));
    assert_eq!(OutputLayout::detect(&[0, 7], None), Ok(OutputLayout::YoloV7EndToEnd));
    // A two-class YOLOv7-tiny without NMS has 7 columns too, but is 3-D.
    assert_eq!(OutputLayout::detect(&[1, 25200, 7], None), Ok(OutputLayout::YoloV5));
    // N = 0 does not occur in static YOLOv5/v8 exports (N is fixed by the input size), so
    // without a hint the size rule refuses it; the class count settles it.
    assert!(OutputLayout::detect(&[1, 0, 85], None).is_err());
    assert_eq!(OutputLayout::detect(&[1, 0, 85], Some(80)), Ok(OutputLayout::YoloV5));
}

#[test]
fn class_hint_settles_the_layout_and_rejects_a_mismatch() {
    assert_eq!(OutputLayout::detect(&[1, 25200, 7], Some(2)), Ok(OutputLayout::YoloV5));
    assert_eq!(OutputLayout::detect(&[1, 6, 8400], Some(2)), Ok(OutputLayout::YoloV8));
    // Equal sides: ambiguous by size, settled by the hint.
    assert_eq!(OutputLayout::detect(&[1, 85, 85], Some(80)), Ok(OutputLayout::YoloV5));
    assert_eq!(OutputLayout::detect(&[1, 84, 84], Some(80)), Ok(OutputLayout::YoloV8));
    let e = OutputLayout::detect(&[1, 25200, 85], Some(2)).unwrap_err();
    assert!(e.to_string().contains("with 2 classes expected [1, N, 7] or [1, 6, N]"), "{e}");
    assert!(OutputLayout::detect(&[1, 25200, 85], Some(usize::MAX)).is_err());
    assert!(OutputLayout::detect(&[1, 25200, 5], Some(0)).is_err());
}

#[test]
fn unknown_shapes_are_clear_errors() {
    let e = OutputLayout::detect(&[1, 3, 5], None).unwrap_err();
    let msg = e.to_string();
    assert!(msg.starts_with("output shape [1, 3, 5] is none of the YOLO layouts: "), "{msg}");
    assert!(msg.contains("[1, N, 5+nc]") && msg.contains("[num_det, 7]"), "{msg}");
    for (shape, why) in [
        (&[1, 85, 85][..], "both sides are equal"),
        (&[100, 6][..], "must be [num_det, 7], not 6 columns"),
        (&[2, 25200, 85][..], "batch of 2"),
        (&[1, 1, 25200, 85][..], "rank 4"),
        (&[][..], "rank 0"),
        (&[25200][..], "rank 1"),
    ] {
        let msg = OutputLayout::detect(shape, None).unwrap_err().to_string();
        assert!(msg.contains(&format!("{shape:?}")) && msg.contains(why), "{msg}");
    }
}

#[test]
fn forced_layout_is_checked_against_the_shape() {
    // Forcing overrides the size rule (here N < channels).
    assert_eq!(
        OutputLayout::resolve(Some(OutputLayout::YoloV8), &[1, 85, 85], None),
        Ok(OutputLayout::YoloV8)
    );
    assert_eq!(OutputLayout::resolve(None, &[1, 84, 8400], None), Ok(OutputLayout::YoloV8));
    let e = OutputLayout::resolve(Some(OutputLayout::YoloV7EndToEnd), &[1, 25200, 85], None)
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "output shape [1, 25200, 85] does not fit layout yolov7_end_to_end [num_det, 7]: \
         expected [num_det, 7]"
    );
    assert!(OutputLayout::YoloV5.check(&[1, 25200, 5]).is_err());
    assert!(OutputLayout::YoloV8.check(&[3, 84, 8400]).is_err());
    assert_eq!(OutputLayout::YoloV8.check(&[1, 84, 8400]), Ok((8400, 80)));
}

#[test]
fn layout_names_in_config() {
    #[derive(Deserialize)]
    struct W {
        layout: OutputLayout,
    }
    use serde::de::IntoDeserializer;
    use serde::de::value::{Error, MapDeserializer};
    for (name, layout) in [
        ("yolov5", OutputLayout::YoloV5),
        ("yolov7_end_to_end", OutputLayout::YoloV7EndToEnd),
        ("yolov8", OutputLayout::YoloV8),
    ] {
        let map = MapDeserializer::<_, Error>::new([("layout", name)].into_iter());
        assert_eq!(W::deserialize(map).unwrap().layout, layout);
        let de = IntoDeserializer::<Error>::into_deserializer(name);
        assert_eq!(OutputLayout::deserialize(de), Ok(layout));
    }
    assert!(OutputLayout::deserialize(IntoDeserializer::<Error>::into_deserializer("v8")).is_err());
}

#[test]
fn yolov5_rows_score_objectness_times_best_class() {
    // Two classes, three candidates: [cx, cy, w, h, obj, c0, c1].
    let data = [
        100.0, 50.0, 20.0, 10.0, 0.9, 0.2, 0.8, // class 1, 0.72
        10.0, 10.0, 4.0, 4.0, 0.5, 0.25, 0.1, // 0.125: below 0.15
        300.0, 200.0, 60.0, 40.0, 0.4, 0.5, 0.5, // tie → class 0, 0.2
    ];
    let (dets, stats) = decode(OutputLayout::YoloV5, &data, &[1, 3, 7], 0.15).unwrap();
    assert_eq!(dets.len(), 2);
    assert_close(&dets[0], &raw(1, 0.72, [90.0, 45.0, 110.0, 55.0]));
    assert_close(&dets[1], &raw(0, 0.2, [270.0, 180.0, 330.0, 220.0]));
    assert_eq!(
        stats,
        DecodeStats { rows: 3, below_threshold: 1, kept: 2, ..DecodeStats::default() }
    );
}

#[test]
fn yolov8_columns_are_transposed_and_have_no_objectness() {
    // [1, 4+2, 3]: row k holds channel k of the three candidates.
    #[rustfmt::skip]
    let data = [
        100.0, 10.0, 300.0, // cx
        50.0, 10.0, 200.0,  // cy
        20.0, 4.0, 60.0,    // w
        10.0, 4.0, 40.0,    // h
        0.2, 0.1, 0.6,      // class 0
        0.8, 0.15, 0.3,     // class 1
    ];
    let (dets, stats) = decode(OutputLayout::YoloV8, &data, &[1, 6, 3], 0.15).unwrap();
    assert_eq!(dets.len(), 2, "0.15 is not above the threshold 0.15");
    assert_close(&dets[0], &raw(1, 0.8, [90.0, 45.0, 110.0, 55.0]));
    assert_close(&dets[1], &raw(0, 0.6, [270.0, 180.0, 330.0, 220.0]));
    assert_eq!((stats.rows, stats.below_threshold, stats.kept), (3, 1, 2));
}

#[test]
fn yolov7_end_to_end_keeps_batch_zero_and_whole_classes() {
    #[rustfmt::skip]
    let data = [
        0.0, 10.0, 20.0, 110.0, 220.0, 81.0, 0.9,
        1.0, 10.0, 20.0, 110.0, 220.0, 81.0, 0.9,  // other image
        0.0, 10.0, 20.0, 110.0, 220.0, 2.5, 0.9,   // not a class
        0.0, 10.0, 20.0, 110.0, 220.0, -1.0, 0.9,  // not a class
        0.0, 1.0, 2.0, 3.0, 4.0, 80.0, 0.1,        // low score
        0.0, 1.0, 2.0, 3.0, 4.0, 0.0, f32::NAN,
    ];
    let (dets, stats) = decode(OutputLayout::YoloV7EndToEnd, &data, &[6, 7], 0.15).unwrap();
    assert_eq!(dets, [raw(81, 0.9, [10.0, 20.0, 110.0, 220.0])]);
    assert_eq!(
        stats,
        DecodeStats {
            rows: 6,
            non_finite: 1,
            below_threshold: 1,
            other_batch: 1,
            bad_class: 2,
            kept: 1
        }
    );
    let (dets, stats) = decode(OutputLayout::YoloV7EndToEnd, &[], &[0, 7], 0.15).unwrap();
    assert!(dets.is_empty());
    assert_eq!(stats, DecodeStats::default());
}

#[test]
fn non_finite_rows_are_counted_not_fatal() {
    let mut data = vec![0.0f32; 4 * 7];
    for (i, bad) in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY].into_iter().enumerate() {
        data[i * 7..(i + 1) * 7].copy_from_slice(&[1.0, 1.0, 2.0, 2.0, 1.0, 1.0, 0.0]);
        // The bad value goes in a different column each time, one a class score.
        data[i * 7 + [0, 4, 6][i]] = bad;
    }
    data[21..28].copy_from_slice(&[5.0, 5.0, 2.0, 2.0, 1.0, 0.0, 0.9]);
    let (dets, stats) = decode(OutputLayout::YoloV5, &data, &[1, 4, 7], 0.15).unwrap();
    assert_eq!(dets.len(), 1);
    assert_eq!((dets[0].class, stats.non_finite, stats.kept), (1, 3, 1));

    // Transposed: a NaN in candidate 1's height only.
    let mut v8 = vec![1.0f32; 6 * 2];
    v8[3 * 2 + 1] = f32::NAN;
    let (dets, stats) = decode(OutputLayout::YoloV8, &v8, &[1, 6, 2], 0.15).unwrap();
    assert_eq!((dets.len(), stats.non_finite), (1, 1));
}

#[test]
fn wrong_data_length_names_the_shape() {
    let e = decode(OutputLayout::YoloV5, &[0.0; 10], &[1, 2, 7], 0.15).unwrap_err();
    assert_eq!(e, DecodeError::SizeMismatch { shape: vec![1, 2, 7], expected: 14, got: 10 });
    assert_eq!(e.to_string(), "output shape [1, 2, 7] holds 14 values, but the tensor has 10");
    // A shape whose product overflows is a mismatch, not a panic.
    let e = decode(OutputLayout::YoloV8, &[], &[1, usize::MAX, 3], 0.15).unwrap_err();
    assert!(matches!(e, DecodeError::SizeMismatch { expected: usize::MAX, .. }));
    let e = decode(OutputLayout::YoloV8, &[0.0; 7], &[7, 1], 0.15).unwrap_err();
    assert!(matches!(e, DecodeError::LayoutMismatch { .. }), "{e}");
}

#[test]
fn non_finite_threshold_is_an_error() {
    let e = decode(OutputLayout::YoloV5, &[], &[1, 0, 7], f32::NAN).unwrap_err();
    assert!(matches!(e, DecodeError::BadThreshold(t) if t.is_nan()));
}

#[test]
fn a_full_size_yolov7_tiny_output_decodes() {
    // The paper's 82-class YOLOv7-tiny at 640: [1, 25200, 87], one jackal in it.
    let (n, c) = (25_200, 87);
    let mut data = vec![0.01f32; n * c];
    let row = 12_345 * c;
    data[row..row + 5].copy_from_slice(&[320.0, 240.0, 64.0, 32.0, 0.95]);
    data[row + 5 + 81] = 0.9;
    let layout = OutputLayout::detect(&[1, n, c], None).unwrap();
    let (dets, stats) = decode(layout, &data, &[1, n, c], 0.15).unwrap();
    assert_eq!((dets.len(), stats.rows, stats.below_threshold), (1, n, n - 1));
    assert_close(&dets[0], &raw(81, 0.855, [288.0, 224.0, 352.0, 256.0]));
}
