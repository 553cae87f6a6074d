//! The learned detector on a 640 × 480 RGB frame, one ONNX Runtime thread:
//! `detect` (letterbox into the reused input, `Session::run`, decode, NMS, back to frame pixels)
//! and, apart, `letterbox` (the preprocessing alone, the same for any 640 × 640 model).
//!
//! The model is the shipped `models/landmark-detector.onnx` when it exists. Until then it is the
//! fixture `tests/fixtures/onnx/paper-shape-82class.onnx`: the paper's YOLOv7-tiny input and
//! output shapes (640 × 640 → [1, 25 200, 87]) with a trivial network, so `detect` then measures
//! everything but the convolutions. The setup prints which model it used and one call's
//! inference time.
//!
//! Needs ONNX Runtime (`scripts/python-env`). `cargo bench -p advswarm-agent --bench detector`;
//! in test mode (`cargo test --benches`) each benchmark runs once.

use advswarm_agent::perception::{Detector, DetectorConfig, Letterbox};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Duration;

const W: u32 = 640;
const H: u32 = 480;

/// The shipped model, else the fixture with its shapes; and whether it is the fixture.
fn model() -> (PathBuf, bool) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let shipped = root.join(advswarm_agent::perception::DEFAULT_MODEL);
    if shipped.is_file() {
        (shipped, false)
    } else {
        (root.join("tests/fixtures/onnx/paper-shape-82class.onnx"), true)
    }
}

/// A 640 × 480 frame: full red, green and blue gradients (the fixture's model scores the mean
/// red, so it finds its one box).
fn frame() -> Vec<u8> {
    let mut rgb = Vec::with_capacity((W * H * 3) as usize);
    for y in 0..H {
        for x in 0..W {
            rgb.extend_from_slice(&[255, (x * 255 / W) as u8, (y * 255 / H) as u8]);
        }
    }
    rgb
}

fn detector(c: &mut Criterion) {
    let (path, is_fixture) = model();
    let cfg = DetectorConfig { model: path.clone(), threads: 1, ..DetectorConfig::default() };
    let mut det = Detector::load(&cfg).unwrap_or_else(|e| panic!("{e}"));
    let rgb = frame();
    let first = det.detect(&rgb, W, H).unwrap_or_else(|e| panic!("{e}"));
    let (iw, ih) = det.input_size();
    println!(
        "detector bench: {} model {} ({iw}x{ih} input, layout {}); one call: {} detections, \
         inference {:?}, total {:?}",
        if is_fixture { "stand-in fixture" } else { "shipped" },
        path.display(),
        det.layout(),
        first.detections.len(),
        first.inference,
        first.total,
    );
    if is_fixture {
        // The fixture's one box: network (320, 320) 64 x 32 is the frame's centre, 64 x 32.
        let d = first.detections.first().unwrap_or_else(|| panic!("no detection: {first:?}"));
        assert_eq!(d.class, 81, "{d:?}");
        assert!(d.xywh.iter().zip([320.0, 240.0, 64.0, 32.0]).all(|(a, b)| (a - b).abs() < 1e-3));
    }

    let mut group = c.benchmark_group("detector");
    group.throughput(Throughput::Elements(1));
    group.sample_size(20).measurement_time(Duration::from_secs(5));
    group.bench_function("detect_640x480", |b| {
        b.iter(|| det.detect(black_box(&rgb), W, H).map(|o| o.detections.len()))
    });
    let lb = Letterbox::new(W, H, iw, ih).unwrap_or_else(|e| panic!("{e}"));
    let mut input = Vec::new();
    group.bench_function("letterbox_640x480", |b| {
        b.iter(|| lb.apply_into(black_box(&rgb), W, H, &mut input))
    });
    group.finish();
}

criterion_group!(benches, detector);
criterion_main!(benches);
