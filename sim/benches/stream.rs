//! The streaming budget of a virtual Tello that sends its rendered camera as a real one does:
//! render a frame (raster engine, default look) and encode it to H.264 with openh264 as
//! `nodes/src/tello/video_out.rs` configures it (constant QP 24–32, an IDR every 15
//! frames), at 640×480 and at the Tello's 960×720, on a 30-frame flight along Exp. 1's path so
//! that P frames see real motion; and the bus's JPEG option (quality 90, as the camera output
//! and the attacker write it) against raw RGB8, for time and size.
//!
//! `cargo bench -p advswarm-sim --bench stream`; figures in BENCHMARKS.md. The encoded sizes are
//! printed once, before the measurements.

use advswarm_agent::camera::{CameraConfig, PinholeCamera};
use advswarm_sim::render::{DronePose, RenderConfig, Renderer, View};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector3};
use openh264::OpenH264API;
use openh264::encoder::{Encoder, EncoderConfig, QpRange, RateControlMode};
use openh264::formats::{RgbSliceU8, YUVBuffer};
use std::hint::black_box;

/// The reference camera scaled to `width` (the Tello's 960×720 is the same lens).
fn camera(width: u32, height: u32) -> PinholeCamera {
    let r = CameraConfig::default();
    let s = f64::from(width) / f64::from(r.width);
    let cfg =
        CameraConfig { width, height, fx: r.fx * s, fy: r.fy * s, cx: r.cx * s, cy: r.cy * s, ..r };
    PinholeCamera::new(&cfg).expect("a scaled reference camera")
}

/// Robot 1's view at frame i of 30 (1 s at 30 fps): sliding sideways at the reference's peak
/// speed, 0.63 m/s.
fn view(r: &Renderer, i: usize) -> (View, [DronePose; 1]) {
    let att = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    let x = 0.45 + 0.63 * i as f64 / 30.0;
    let view = View { position: Vector3::new(x, -3.0, 0.7), r_wc: r.camera().r_wc(&att) };
    (view, [DronePose { position: Vector3::new(x - 0.9, -3.0, 0.7), attitude: att }])
}

fn encoder() -> Encoder {
    let config = EncoderConfig::new()
        .rate_control_mode(RateControlMode::Off)
        .qp(QpRange::new(24, 32))
        .skip_frames(false);
    Encoder::with_api_config(OpenH264API::from_source(), config).expect("openh264 encoder")
}

fn jpeg(rgb: &[u8], w: u32, h: u32) -> Vec<u8> {
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 90)
        .encode(rgb, w, h, image::ExtendedColorType::Rgb8)
        .expect("jpeg");
    out
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("stream");
    for (w, h) in [(640u32, 480u32), (960, 720)] {
        let r = Renderer::new(camera(w, h), RenderConfig::default(), [0.47, 0.28], [0.175, 0.041])
            .expect("renderer");
        let frames: Vec<Vec<u8>> = (0..30)
            .map(|i| {
                let (v, others) = view(&r, i);
                let mut img = Vec::new();
                r.render(&v, &others, None, i as u64, &mut img);
                img
            })
            .collect();
        // Sizes, once: an IDR every 15 frames as the virtual Tello sends them.
        let mut enc = encoder();
        let mut bytes = Vec::new();
        for (i, f) in frames.iter().enumerate() {
            if i % 15 == 0 {
                enc.force_intra_frame();
            }
            let yuv = YUVBuffer::from_rgb8_source(RgbSliceU8::new(f, (w as usize, h as usize)));
            bytes.push(enc.encode(&yuv).expect("encode").to_vec().len());
        }
        let jpegs: Vec<usize> = frames.iter().map(|f| jpeg(f, w, h).len()).collect();
        let p_mean =
            bytes.iter().enumerate().filter(|(i, _)| i % 15 != 0).map(|(_, b)| *b).sum::<usize>()
                / 28;
        eprintln!(
            "{w}x{h}: raw {} B; H.264 IDR {} B, P {p_mean} B on average, {:.2} Mbit/s at 30 fps; JPEG q90 {} B on average",
            w * h * 3,
            bytes[0],
            bytes.iter().sum::<usize>() as f64 * 8.0 / 1e6,
            jpegs.iter().sum::<usize>() / jpegs.len()
        );
        let mut i = 0;
        let mut img = Vec::new();
        g.bench_function(format!("render_{w}x{h}"), |b| {
            b.iter(|| {
                let (v, others) = view(&r, i % 30);
                i += 1;
                black_box(r.render(&v, &others, None, i as u64, &mut img))
            })
        });
        let mut enc = encoder();
        let mut k = 0;
        g.bench_function(format!("h264_encode_{w}x{h}"), |b| {
            b.iter(|| {
                if k % 15 == 0 {
                    enc.force_intra_frame();
                }
                let f = &frames[k % 30];
                k += 1;
                let yuv = YUVBuffer::from_rgb8_source(RgbSliceU8::new(f, (w as usize, h as usize)));
                black_box(enc.encode(&yuv).expect("encode").to_vec().len())
            })
        });
        let mut k = 0;
        g.bench_function(format!("jpeg90_encode_{w}x{h}"), |b| {
            b.iter(|| {
                k += 1;
                black_box(jpeg(&frames[k % 30], w, h).len())
            })
        });
        let encoded = jpeg(&frames[0], w, h);
        g.bench_function(format!("jpeg90_decode_{w}x{h}"), |b| {
            b.iter(|| {
                black_box(
                    image::load_from_memory_with_format(&encoded, image::ImageFormat::Jpeg)
                        .expect("decode")
                        .into_rgb8()
                        .len(),
                )
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
