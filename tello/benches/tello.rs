//! The Tello SDK boundary: the state string a Tello sends at ~10 Hz, the text of a
//! command both ways, and the H.264 video path (datagrams → [`AnnexBAssembler`] → NAL units →
//! [`VideoDecoder`] → RGB frame) at the Tello's 960x720 and at 640x480.
//!
//! The video is made in the setup: a synthetic textured sequence ([`Scene`]: multi-scale noise
//! panned by a few pixels a frame, a drifting gradient, fresh grain every frame, moving chroma),
//! encoded with openh264 at constant quality (no rate control, QP 22..28) as 30-frame GOPs (one
//! IDR, 29 P), cut into the Tello's 1460-byte datagrams. `gop30` decodes a whole GOP per
//! iteration (report time / 30 per frame); `idr` one IDR access unit (SPS, PPS, IDR slice); a P
//! frame costs (gop30 − idr) / 29. `openh264_yuv_gop30` is openh264 alone on the same NAL units
//! (no assembly, no RGB conversion), `assemble_gop30` the assembler alone. The setup prints the
//! bitstream's size per frame.
//!
//! `cargo bench -p advswarm-agent --bench tello`; figures in BENCHMARKS.md. In test mode
//! (`cargo test --benches`) each benchmark runs once, with its sanity checks.

use advswarm_tello::video::{AnnexBAssembler, TELLO_MAX_DATAGRAM, VideoDecoder};
use advswarm_tello::{Command, TelloState};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use openh264::OpenH264API;
use openh264::decoder::Decoder;
use openh264::encoder::{Encoder, EncoderConfig, FrameType, QpRange, RateControlMode};
use openh264::formats::{YUVBuffer, YUVSource};
use std::hint::black_box;
use std::time::Duration;

/// A Tello EDU's state datagram (SDK 3.0 form, mission pads off), as in the SDK's documentation.
const STATE: &[u8] =
    b"mid:-1;x:-100;y:-100;z:-100;mpry:0,0,0;pitch:0;roll:1;yaw:28;vgx:5;vgy:0;vgz:0;\
templ:69;temph:72;tof:6553;h:80;bat:83;baro:-64.11;time:41;agx:-5.00;agy:-26.00;agz:-1010.00\r\n";
const RC: &str = "rc 10 -20 30 -40";
/// Frames per GOP, one IDR and GOP − 1 P frames: one second of Tello video.
const GOP: usize = 30;

fn sdk_text(c: &mut Criterion) {
    let mut group = c.benchmark_group("tello_state");
    let parsed = TelloState::parse(STATE).map(|(s, unknown)| (s.bat, s.tof, s.ag, unknown.len()));
    assert_eq!(parsed, Ok((83.0, 6553.0, [-5.0, -26.0, -1010.0], 0)), "reference state");
    group.bench_function("parse", |b| b.iter(|| TelloState::parse(black_box(STATE))));
    group.bench_function("parse_to_si", |b| {
        b.iter(|| TelloState::parse(black_box(STATE)).map(|(s, _)| s.to_si(black_box(0.0))))
    });
    group.finish();

    let mut group = c.benchmark_group("tello_command");
    let rc: Command = RC.parse().unwrap_or_else(|e| panic!("{RC:?}: {e}"));
    assert_eq!(rc, Command::Rc([10, -20, 30, -40]));
    assert_eq!(rc.to_string(), RC);
    group.bench_function("parse_rc", |b| b.iter(|| black_box(RC).parse::<Command>()));
    // As the driver does: `to_string` before each send.
    group.bench_function("display_rc", |b| b.iter(|| black_box(&rc).to_string()));
    group.finish();
}

/// A 64-bit mix (splitmix64's finaliser): reproducible noise without a dependency.
fn hash(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Noise in 0..256 on an integer lattice, seeded.
fn lattice(seed: u64, x: i64, y: i64) -> i32 {
    (hash(seed ^ (x as u64).wrapping_mul(0x1_0000_0001) ^ (y as u64) << 20) & 0xff) as i32
}

/// Value noise: `lattice` on a `cell`-pixel grid, bilinearly interpolated, in 0..256.
fn value_noise(seed: u64, x: i64, y: i64, cell: i64) -> i32 {
    let (gx, gy) = (x.div_euclid(cell), y.div_euclid(cell));
    let (fx, fy) = (x.rem_euclid(cell) as i32, y.rem_euclid(cell) as i32);
    let c = cell as i32;
    let top = lattice(seed, gx, gy) * (c - fx) + lattice(seed, gx + 1, gy) * fx;
    let bottom = lattice(seed, gx, gy + 1) * (c - fx) + lattice(seed, gx + 1, gy + 1) * fx;
    (top * (c - fy) + bottom * fy) / (c * c)
}

/// Pan of the scene, pixels a frame (x, y).
const PAN: (usize, usize) = (3, 1);
/// Entries of the grain table (a power of two).
const GRAIN: usize = 1 << 20;

/// The synthetic scene: a textured world (multi-scale value noise, 0..=253) panned by `PAN` a
/// frame (the motion search finds it), a gradient drifting across, fresh grain in each frame and
/// two chroma textures panning at different speeds. Everything is computed once here and each
/// frame is a window into it: in test mode this is unoptimised code and must stay quick.
struct Scene {
    w: usize,
    h: usize,
    /// Width of the world arrays (luma resolution).
    ww: usize,
    luma: Vec<u8>,
    u: Vec<u8>,
    v: Vec<u8>,
    grain: Vec<i16>,
}

impl Scene {
    fn new(w: usize, h: usize) -> Scene {
        let (ww, wh) = (w + PAN.0 * GOP, h + PAN.1 * GOP);
        let world = |f: &dyn Fn(i64, i64) -> i32| -> Vec<u8> {
            (0..ww * wh).map(|k| f((k % ww) as i64, (k / ww) as i64) as u8).collect()
        };
        let luma = world(&|x, y| {
            value_noise(1, x, y, 64) / 2
                + value_noise(2, x, y, 16) / 4
                + value_noise(3, x, y, 4) / 6
                + lattice(4, x, y) / 12
        });
        let u = world(&|x, y| 96 + value_noise(5, x, y, 48) / 4);
        let v = world(&|x, y| 96 + value_noise(6, x, y, 48) / 4);
        let grain = (0..GRAIN as u64).map(|k| (hash(k) % 7) as i16 - 3).collect();
        Scene { w, h, ww, luma, u, v, grain }
    }

    /// Frame `i`, I420.
    fn frame(&self, i: usize) -> YUVBuffer {
        let (w, h, ww) = (self.w, self.h, self.ww);
        let (px, py) = (PAN.0 * i, PAN.1 * i);
        let gradient: Vec<i16> = (0..w).map(|x| ((x + 4 * i) % w * 48 / w) as i16).collect();
        let mut yuv = vec![0u8; w * h * 3 / 2];
        let (luma, chroma) = yuv.split_at_mut(w * h);
        for (y, row) in luma.chunks_exact_mut(w).enumerate() {
            let texture = &self.luma[(y + py) * ww + px..][..w];
            let g0 = i * 104_729 + y * w;
            for (x, out) in row.iter_mut().enumerate() {
                let grain = self.grain[(g0 + x) & (GRAIN - 1)];
                *out = (i16::from(texture[x]) + gradient[x] + grain).clamp(16, 235) as u8;
            }
        }
        let cw = w / 2;
        let (u, v) = chroma.split_at_mut(cw * (h / 2));
        for (y, (urow, vrow)) in u.chunks_exact_mut(cw).zip(v.chunks_exact_mut(cw)).enumerate() {
            let (ut, vt) = (&self.u[(2 * y + py) * ww..], &self.v[(2 * y + py) * ww..]);
            for x in 0..cw {
                urow[x] = ut[2 * x + px];
                vrow[x] = vt[2 * x + i];
            }
        }
        YUVBuffer::from_vec(yuv, w, h)
    }
}

/// One GOP of `w`x`h` video, one Annex-B access unit per frame (the first an IDR).
fn encode_gop(w: usize, h: usize) -> Vec<Vec<u8>> {
    // Constant quality, no rate control: every frame coded, none skipped (as in video.rs's tests);
    // no IDR but the first (openh264's scene-change detection would put one mid-GOP).
    let config = EncoderConfig::new()
        .rate_control_mode(RateControlMode::Off)
        .qp(QpRange::new(22, 28))
        .skip_frames(false)
        .scene_change_detect(false);
    let mut enc = Encoder::with_api_config(OpenH264API::from_source(), config)
        .unwrap_or_else(|e| panic!("openh264 encoder: {e}"));
    let scene = Scene::new(w, h);
    (0..GOP)
        .map(|i| {
            if i == 0 {
                enc.force_intra_frame();
            }
            let bits = enc.encode(&scene.frame(i)).unwrap_or_else(|e| panic!("encode {i}: {e}"));
            assert_eq!(bits.frame_type() == FrameType::IDR, i == 0, "frame {i}");
            bits.to_vec()
        })
        .collect()
}

/// The access units as a Tello sends them: each cut into datagrams of at most 1460 bytes.
fn datagrams(aus: &[Vec<u8>]) -> Vec<Vec<u8>> {
    aus.iter().flat_map(|au| au.chunks(TELLO_MAX_DATAGRAM).map(<[u8]>::to_vec)).collect()
}

/// Assembles and decodes `grams`, ending the stream with a flush; returns the frames decoded and
/// checks their size and that no NAL unit was refused. What the receiver's decoder task does for
/// every datagram.
fn decode(
    asm: &mut AnnexBAssembler,
    dec: &mut VideoDecoder,
    grams: &[Vec<u8>],
    size: (u32, u32),
) -> usize {
    let mut frames = 0;
    let mut on_nal = |nal: &[u8]| match dec.decode_nal(nal) {
        Ok(Some(f)) => {
            assert_eq!(
                (f.width, f.height, f.rgb.len()),
                (size.0, size.1, (size.0 * size.1 * 3) as usize)
            );
            frames += 1;
            black_box(&f.rgb);
        }
        Ok(None) => {}
        Err(e) => panic!("decode: {e}"),
    };
    for g in grams {
        asm.push_with(g, &mut on_nal);
    }
    if let Some(last) = asm.flush() {
        on_nal(&last);
    }
    frames
}

fn video(c: &mut Criterion) {
    let mut group = c.benchmark_group("tello_video");
    group.sample_size(20).measurement_time(Duration::from_secs(8));
    for (w, h) in [(960usize, 720usize), (640, 480)] {
        let size = (w as u32, h as u32);
        let aus = encode_gop(w, h);
        let (idr_bytes, all_bytes) = (aus[0].len(), aus.iter().map(Vec::len).sum::<usize>());
        let p_mean = (all_bytes - idr_bytes) as f64 / (GOP - 1) as f64;
        eprintln!(
            "tello_video {w}x{h}: IDR access unit {idr_bytes} B, P frames {p_mean:.0} B mean, \
             GOP {all_bytes} B = {:.2} Mbit/s at 30 fps",
            all_bytes as f64 * 8.0 / 1e6 * 30.0 / GOP as f64
        );
        let gop = datagrams(&aus);
        let idr = datagrams(&aus[..1]);
        let (mut asm, mut dec) = (AnnexBAssembler::new(), VideoDecoder::new().expect("decoder"));
        let id = format!("{w}x{h}");

        group.throughput(Throughput::Elements(GOP as u64));
        group.bench_function(BenchmarkId::new("gop30", &id), |b| {
            b.iter(|| assert_eq!(decode(&mut asm, &mut dec, black_box(&gop), size), GOP))
        });
        group.throughput(Throughput::Elements(1));
        group.bench_function(BenchmarkId::new("idr", &id), |b| {
            b.iter(|| assert_eq!(decode(&mut asm, &mut dec, black_box(&idr), size), 1))
        });
        // openh264 alone on the same NAL units: no assembly, no RGB conversion, no frame copy.
        let nals: Vec<Vec<u8>> =
            aus.iter().flat_map(|au| openh264::nal_units(au)).map(<[u8]>::to_vec).collect();
        let mut raw = Decoder::new().expect("decoder");
        group.throughput(Throughput::Elements(GOP as u64));
        group.bench_function(BenchmarkId::new("openh264_yuv_gop30", &id), |b| {
            b.iter(|| {
                let mut n = 0;
                for nal in &nals {
                    if let Some(yuv) = raw.decode(black_box(nal)).unwrap_or_else(|e| panic!("{e}"))
                    {
                        assert_eq!(yuv.dimensions(), (w, h));
                        n += 1;
                    }
                }
                assert_eq!(n, GOP);
            })
        });
        // The assembler alone over the GOP's datagrams (no decoding).
        group.throughput(Throughput::Bytes(all_bytes as u64));
        group.bench_function(BenchmarkId::new("assemble_gop30", &id), |b| {
            b.iter(|| {
                let mut n = 0;
                for g in &gop {
                    asm.push_with(black_box(g), |nal| n += nal.len());
                }
                n += asm.flush().map_or(0, |last| last.len());
                assert_eq!(n, all_bytes);
            })
        });
    }
    group.finish();
}

criterion_group!(benches, sdk_text, video);
criterion_main!(benches);
