//! Through ONNX Runtime with the fixture models of tests/fixtures/onnx (see make_fixtures.py there
//! for what each computes). Needs the project's .venv (scripts/python-env, which scripts/test
//! runs first); without it every test here fails with the runtime's "run scripts/python-env"
//! message.

use super::*;
use crate::perception::classes::{DRONE, JACKAL_UGV};
use crate::perception::{LayoutChoice, LetterboxError, NmsConfigError};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/onnx").join(name)
}

fn config(name: &str) -> DetectorConfig {
    DetectorConfig { model: fixture(name), ..DetectorConfig::default() }
}

/// The two-class fixtures' classes (red, green) as our drone and jackal-UGV.
fn drone_jackal(name: &str) -> DetectorConfig {
    let mut cfg = config(name);
    cfg.classes.model_to_ours = Some(vec![DRONE, JACKAL_UGV]);
    cfg
}

fn load(cfg: &DetectorConfig) -> Detector {
    Detector::load(cfg).unwrap_or_else(|e| panic!("{e}"))
}

fn load_err(cfg: &DetectorConfig) -> DetectorError {
    match Detector::load(cfg) {
        Ok(d) => panic!("{} loaded: {d:?}", cfg.model.display()),
        Err(e) => e,
    }
}

/// Our class id and the box (centre x, centre y, width, height) in frame pixels.
type Expected = (u16, [f64; 4]);

const RED: [u8; 3] = [255, 0, 0];
const GREEN: [u8; 3] = [0, 255, 0];

/// A black `w` × `h` RGB frame with filled rectangles `[x0, y0, x1, y1)`.
fn frame(w: u32, h: u32, rects: &[([u32; 4], [u8; 3])]) -> Vec<u8> {
    let mut rgb = vec![0u8; (w * h * 3) as usize];
    for &([x0, y0, x1, y1], colour) in rects {
        for y in y0..y1 {
            for x in x0..x1 {
                let i = ((y * w + x) * 3) as usize;
                rgb[i..i + 3].copy_from_slice(&colour);
            }
        }
    }
    rgb
}

/// A frame the 64 × 64 fixtures see as a red square on grid cell (row 2, col 2) and a green one
/// on cell (1, 3), and where those boxes are in the frame, as (class, xywh).
///
/// A 128 × 96 frame is letterboxed at scale 0.5 to 64 × 48 with 8 rows of padding on top, so
/// network cell (r, c) = x 16c..16c+16, y 16r..16r+16 is frame x 32c..32c+32, y 32r-16..32r+16.
/// A `k`-times larger frame scales all of it by `k`.
fn two_squares(k: u32) -> (u32, u32, Vec<u8>, [Expected; 2]) {
    let s = |v: u32| v * k;
    let rgb = frame(
        s(128),
        s(96),
        &[([s(64), s(48), s(96), s(80)], RED), ([s(96), s(16), s(128), s(48)], GREEN)],
    );
    let f = f64::from(k);
    // Equal scores keep the tensor's order: cell (1, 3) is candidate 7, cell (2, 2) is 10.
    let expected = [
        (JACKAL_UGV as u16, [112.0 * f, 32.0 * f, 32.0 * f, 32.0 * f]),
        (DRONE as u16, [80.0 * f, 64.0 * f, 32.0 * f, 32.0 * f]),
    ];
    (s(128), s(96), rgb, expected)
}

fn assert_boxes(out: &DetectOutput, expected: &[Expected], conf: f64) {
    assert_boxes_within(out, expected, conf, 1e-5);
}

fn assert_boxes_within(out: &DetectOutput, expected: &[Expected], conf: f64, tol: f64) {
    let got: Vec<(u16, [f64; 4])> = out.detections.iter().map(|d| (d.class, d.xywh)).collect();
    assert_eq!(got.len(), expected.len(), "{:?}", out.detections);
    for ((class, xywh), (want_class, want)) in got.iter().zip(expected) {
        assert_eq!(class, want_class, "{:?}", out.detections);
        let close = xywh.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-3);
        assert!(close, "{xywh:?} != {want:?} in {:?}", out.detections);
    }
    for d in &out.detections {
        assert!((d.conf - conf).abs() < tol, "{d:?}: conf not {conf}");
    }
}

#[test]
fn yolov5_fixture_finds_the_painted_squares_in_frame_pixels() {
    let mut det = load(&drone_jackal("yolov5-2class.onnx"));
    assert_eq!(det.layout(), OutputLayout::YoloV5);
    assert_eq!(det.model_classes(), Some(2));
    assert_eq!(det.input_size(), (64, 64));
    assert_eq!(det.io_names(), ("images", "output0"));

    let (w, h, rgb, expected) = two_squares(1);
    let out = det.detect(&rgb, w, h).unwrap();
    assert_boxes(&out, &expected, 1.0);
    assert_eq!(out.stats.decode.rows, 16);
    assert_eq!(out.stats.decode.kept, 2);
    assert_eq!(out.stats.decode.below_threshold, 14);
    assert!(out.inference > Duration::ZERO && out.total >= out.inference, "{out:?}");

    // The input buffer is reused, and one thread gives the same numbers every time.
    let buffer = det.input.as_ptr();
    let again = det.detect(&rgb, w, h).unwrap();
    assert_eq!(again.detections, out.detections);
    assert_eq!(det.input.as_ptr(), buffer);
}

#[test]
fn without_a_remap_the_models_index_is_our_id() {
    let mut det = load(&config("yolov5-2class.onnx"));
    let (w, h, rgb, _) = two_squares(1);
    let out = det.detect(&rgb, w, h).unwrap();
    let classes: Vec<u16> = out.detections.iter().map(|d| d.class).collect();
    assert_eq!(classes, [1, 0]);
    assert_eq!(det.classes().name(1), Some("bicycle"));
}

#[test]
fn frames_of_other_sizes_map_back_to_their_own_pixels() {
    let mut det = load(&drone_jackal("yolov5-2class.onnx"));
    for k in [5, 1, 5, 2] {
        let (w, h, rgb, expected) = two_squares(k);
        let out = det.detect(&rgb, w, h).unwrap();
        assert_boxes(&out, &expected, 1.0);
    }
    // A blank frame: nothing (the grey padding scores 0).
    let out = det.detect(&frame(128, 96, &[]), 128, 96).unwrap();
    assert!(out.detections.is_empty(), "{out:?}");
}

#[test]
fn a_wide_input_keeps_width_and_height_apart() {
    let mut det = load(&drone_jackal("yolov5-wide.onnx"));
    assert_eq!(det.input_size(), (128, 64));
    assert_eq!(det.model_classes(), Some(2));
    // 256 x 96 at scale 0.5 is 128 x 48 with 8 rows on top: network cell (2, 6), x 96..112,
    // y 32..48, is frame x 192..224, y 48..80.
    let rgb = frame(256, 96, &[([192, 48, 224, 80], RED)]);
    let out = det.detect(&rgb, 256, 96).unwrap();
    assert_boxes(&out, &[(DRONE as u16, [208.0, 64.0, 32.0, 32.0])], 1.0);
    // 64 x 128 at scale 0.5 is 32 x 64 with 48 columns on the left: cell (1, 3), x 48..64,
    // y 16..32, is frame x 0..32, y 32..64.
    let rgb = frame(64, 128, &[([0, 32, 32, 64], GREEN)]);
    let out = det.detect(&rgb, 64, 128).unwrap();
    assert_boxes(&out, &[(JACKAL_UGV as u16, [16.0, 48.0, 32.0, 32.0])], 1.0);
}

#[test]
fn yolov8_fixture_gives_the_same_boxes() {
    let mut det = load(&drone_jackal("yolov8-2class.onnx"));
    assert_eq!((det.layout(), det.model_classes()), (OutputLayout::YoloV8, Some(2)));
    let (w, h, rgb, expected) = two_squares(1);
    assert_boxes(&det.detect(&rgb, w, h).unwrap(), &expected, 1.0);
}

#[test]
fn end_to_end_fixture_with_a_dynamic_row_count() {
    let mut det = load(&drone_jackal("yolov7-e2e-2class.onnx"));
    assert_eq!((det.layout(), det.model_classes()), (OutputLayout::YoloV7EndToEnd, None));
    let (w, h, rgb, expected) = two_squares(1);
    let out = det.detect(&rgb, w, h).unwrap();
    assert_boxes(&out, &expected, 1.0);
    assert_eq!(out.stats.decode.rows, 2);
    // No rows at all ([0, 7]) is an empty result, not an error.
    let out = det.detect(&frame(128, 96, &[]), 128, 96).unwrap();
    assert!(out.detections.is_empty());
    assert_eq!(out.stats.decode.rows, 0);
}

#[test]
fn dynamic_model_needs_input_size_and_resolves_its_layout_at_load() {
    let mut cfg = drone_jackal("yolov5-dynamic.onnx");
    let err = load_err(&cfg);
    let msg = err.to_string();
    assert!(matches!(err, DetectorError::Input { .. }), "{err:?}");
    for part in ["yolov5-dynamic.onnx", "dynamic", "input_size", "[1, 3, -1, -1]"] {
        assert!(msg.contains(part), "{part:?} not in {msg}");
    }

    cfg.input_size = Some([64, 64]);
    let mut det = load(&cfg);
    // The declared output is [1, -1, 7]; the probe run at load found [1, 16, 7].
    assert_eq!((det.layout(), det.model_classes()), (OutputLayout::YoloV5, Some(2)));
    let (w, h, rgb, expected) = two_squares(1);
    assert_boxes(&det.detect(&rgb, w, h).unwrap(), &expected, 1.0);
}

#[test]
fn the_papers_shape_loads_by_config_alone() {
    // [1, 3, 640, 640] -> [1, 25200, 87]: 82 classes, the default class map, auto layout.
    let mut det = load(&config("paper-shape-82class.onnx"));
    assert_eq!(det.input_size(), (640, 640));
    assert_eq!((det.layout(), det.model_classes()), (OutputLayout::YoloV5, Some(82)));
    // A red 960 x 720 Tello frame: 640 x 480 red with 80 grey rows above and below, so the mean
    // red is (480 + 160 * 114/255) / 640 and objectness = class score = 2 (mean - 0.5).
    let out = det.detect(&frame(960, 720, &[([0, 0, 960, 720], RED)]), 960, 720).unwrap();
    let obj = 2.0 * ((480.0 + 160.0 * 114.0 / 255.0) / 640.0 - 0.5);
    // Network (320, 320) 64 x 32 is the frame's centre, 96 x 48. The mean is float32 over
    // 409 600 values in ONNX Runtime (0.5229 here against 0.5235 in exact arithmetic).
    let jackal = [(JACKAL_UGV as u16, [480.0, 360.0, 96.0, 48.0])];
    assert_boxes_within(&out, &jackal, obj * obj, 2e-3);
    assert_eq!(out.stats.decode.rows, 25200);
}

#[test]
fn wrong_buffer_length_is_an_error_and_the_detector_still_works() {
    let mut det = load(&drone_jackal("yolov5-2class.onnx"));
    let (w, h, rgb, expected) = two_squares(1);
    let err = det.detect(&rgb[1..], w, h).unwrap_err();
    assert_eq!(
        err,
        DetectorError::Perception(PerceptionError::Letterbox(LetterboxError::BufferLength {
            width: w,
            height: h,
            expected: rgb.len(),
            got: rgb.len() - 1,
        }))
    );
    let err = det.detect(&[], 0, 0).unwrap_err();
    assert!(matches!(err, DetectorError::Perception(PerceptionError::Letterbox(_))), "{err:?}");
    assert_boxes(&det.detect(&rgb, w, h).unwrap(), &expected, 1.0);
}

#[test]
fn missing_model_names_the_path() {
    let cfg = config("no-such-model.onnx");
    let err = load_err(&cfg);
    assert_eq!(err, DetectorError::ModelNotFound { model: cfg.model.clone() });
    assert!(err.to_string().contains(&cfg.model.display().to_string()), "{err}");
}

#[test]
fn garbage_file_names_the_file_and_ort_s_message() {
    let cfg = config("garbage.onnx");
    let err = load_err(&cfg);
    let DetectorError::ModelLoad { model, message } = &err else { panic!("{err:?}") };
    assert_eq!(model, &cfg.model);
    // ONNX Runtime's own words (e.g. "... Protobuf parsing failed").
    assert!(message.to_lowercase().contains("protobuf"), "{message}");
    assert!(err.to_string().contains("garbage.onnx"), "{err}");
}

#[test]
fn bad_output_shape_names_the_file_the_output_and_its_shape() {
    let cfg = config("bad-shape.onnx");
    let err = load_err(&cfg);
    let msg = err.to_string();
    let want = format!(
        "model {}: output \"output0\" has shape [1, 10], expected [1, N, 5+nc] (yolov5/v7), \
         [n, 7] (yolov7 end-to-end) or [1, 4+nc, N] (yolov8)",
        cfg.model.display()
    );
    assert!(msg.starts_with(&want), "{msg}\nshould start with\n{want}");
    assert!(matches!(err, DetectorError::OutputShape { ref shape, .. } if shape == &[1, 10]));
}

#[test]
fn channels_last_input_is_refused() {
    let err = load_err(&config("nhwc-input.onnx"));
    let msg = err.to_string();
    assert!(matches!(err, DetectorError::Input { .. }), "{err:?}");
    for part in ["nhwc-input.onnx", "\"images\"", "[1, 64, 64, 3]", "[1, 3, H, W]"] {
        assert!(msg.contains(part), "{part:?} not in {msg}");
    }
}

#[test]
fn input_size_must_match_a_static_input() {
    let mut cfg = config("yolov5-2class.onnx");
    cfg.input_size = Some([32, 32]);
    let err = load_err(&cfg);
    assert!(matches!(err, DetectorError::Input { .. }), "{err:?}");
    assert!(err.to_string().contains("[1, 3, 64, 64]"), "{err}");
    cfg.input_size = Some([64, 64]);
    load(&cfg);
}

#[test]
fn a_forced_layout_is_checked_against_the_output() {
    let mut cfg = config("yolov5-2class.onnx");
    cfg.layout = LayoutChoice::YoloV7EndToEnd;
    let err = load_err(&cfg);
    let msg = err.to_string();
    assert!(msg.contains("[1, 16, 7]") && msg.contains("yolov7_end_to_end"), "{msg}");
    // Forcing yolov8 on [1, 16, 7] reads it as 16 channels (12 classes) of 7 candidates, more
    // classes than the two-name map below covers.
    cfg.layout = LayoutChoice::YoloV8;
    cfg.classes.names = Some(vec!["red".into(), "green".into()]);
    let err = load_err(&cfg);
    assert!(matches!(err, DetectorError::ModelClasses { model_classes: 12, .. }), "{err:?}");
    cfg.layout = LayoutChoice::YoloV5;
    assert_eq!(load(&cfg).layout(), OutputLayout::YoloV5);
}

#[test]
fn more_model_classes_than_the_map_covers_is_refused() {
    let mut cfg = config("yolov5-2class.onnx");
    cfg.classes.names = Some(vec!["only".into()]);
    let err = load_err(&cfg);
    assert_eq!(
        err,
        DetectorError::ModelClasses {
            model: cfg.model.clone(),
            output: "output0".into(),
            shape: vec![1, 16, 7],
            model_classes: 2,
            mapped: 1,
        }
    );
    assert!(err.to_string().contains("classes.model_to_ours"), "{err}");
}

#[test]
fn bad_config_fails_before_the_model_is_opened() {
    let mut cfg = config("no-such-model.onnx");
    cfg.nms.iou_threshold = 2.0;
    assert_eq!(
        load_err(&cfg),
        DetectorError::Perception(PerceptionError::Nms(NmsConfigError::IouThreshold(2.0)))
    );
    let mut cfg = config("yolov5-2class.onnx");
    cfg.classes.model_to_ours = Some(vec![]);
    assert!(matches!(load_err(&cfg), DetectorError::Perception(PerceptionError::Classes(_))));
    let mut cfg = config("yolov5-dynamic.onnx");
    cfg.input_size = Some([0, 64]);
    assert!(matches!(load_err(&cfg), DetectorError::Perception(PerceptionError::Letterbox(_))));
}

#[test]
fn config_from_toml() {
    let cfg: DetectorConfig = toml::from_str("").unwrap();
    assert_eq!(cfg, DetectorConfig::default());
    assert_eq!(cfg.model, Path::new("models/landmark-detector.onnx"));
    assert_eq!((cfg.input_size, cfg.layout, cfg.threads), (None, LayoutChoice::Auto, 1));
    assert_eq!(cfg.nms, NmsConfig::default());

    let cfg: DetectorConfig = toml::from_str(
        r#"
        model = "models/yolov7-tiny-82.onnx"
        input_size = [640, 480]
        layout = "yolov7_end_to_end"
        threads = 2
        nms = { iou_threshold = 0.5 }
        classes = { model_to_ours = [80, 81] }
        "#,
    )
    .unwrap();
    assert_eq!(cfg.input_size, Some([640, 480]));
    assert_eq!(cfg.layout.forced(), Some(OutputLayout::YoloV7EndToEnd));
    assert_eq!((cfg.threads, cfg.nms.iou_threshold, cfg.nms.conf_threshold), (2, 0.5, 0.15));
    assert_eq!(cfg.classes.model_to_ours, Some(vec![80, 81]));
    for (text, layout) in [("auto", None), ("yolov5", Some(OutputLayout::YoloV5))] {
        let cfg: DetectorConfig = toml::from_str(&format!("layout = \"{text}\"")).unwrap();
        assert_eq!(cfg.layout.forced(), layout);
    }
    assert!(toml::from_str::<DetectorConfig>("layout = \"yolov9\"").is_err());
    assert!(toml::from_str::<DetectorConfig>("modle = \"x.onnx\"").is_err());
}
