//! A virtual Tello's video: after `streamon`, each camera frame is rendered from the world's
//! truth by the simulator's renderer (the landmark, the fleet's other drones, the room) at the
//! drone's `setresolution`, encoded to H.264 by openh264 and sent as Annex-B in datagrams of at
//! most 1460 bytes to the controller's video port, as a Tello does — so the flight software
//! decodes and detects on the same path as on a real drone.
//!
//! Rendering and encoding run on a thread of their own per drone, fed through a one-frame queue:
//! the world's tick never waits for them, and a frame there is no time for is dropped
//! (counted), like a late frame on a real link.

use advswarm_agent::camera::PinholeCamera;
use advswarm_sim::render::{DronePose, RenderConfig, Renderer, View};
use openh264::OpenH264API;
use openh264::encoder::{BitRate, Encoder, EncoderConfig, QpRange, RateControlMode};
use openh264::formats::{RgbSliceU8, YUVBuffer};
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};

/// A Tello's video datagrams are at most this long.
const CHUNK: usize = 1460;
/// An IDR every this many frames, so a receiver that joins or loses data recovers.
const GOP: u64 = 15;

/// How every drone's camera renders: the world's camera as calibrated (its intrinsics are
/// scaled to each stream's resolution), the renderer's configuration and the objects' sizes.
#[derive(Debug, Clone)]
pub struct Look {
    /// The calibrated camera (640×480 in the paper).
    pub camera: PinholeCamera,
    /// `[perception.render]`.
    pub render: RenderConfig,
    /// The landmark's [width, height], m.
    pub landmark_size: [f64; 2],
    /// A drone's [width, height], m.
    pub drone_size: [f64; 2],
}

impl Look {
    /// The world's own camera and objects, rendered as `render` says.
    pub fn of(world: &advswarm_sim::World, render: RenderConfig) -> Self {
        let o = &world.config().oracle;
        Self {
            camera: world.camera().clone(),
            render,
            landmark_size: o.landmark_size,
            drone_size: o.drone_size,
        }
    }
}

/// One frame to render and send: where the camera is, what else is in view, and where to.
pub struct Picture {
    /// The controller's video address.
    pub to: SocketAddr,
    /// Image size, pixels (even: H.264 takes whole 2×2 chroma blocks).
    pub size: (u32, u32),
    /// Bitrate, Mbit/s (0 = automatic).
    pub bitrate_mbit_s: u8,
    /// The camera's pose.
    pub view: View,
    /// The other drones of the fleet.
    pub others: Vec<DronePose>,
    /// Seeds the frame's sensor noise.
    pub noise_seed: u64,
}

/// Counters of one drone's stream.
#[derive(Debug, Default)]
pub struct VideoOutStats {
    /// Frames encoded and sent.
    pub frames: AtomicU64,
    /// Frames dropped because the encoder was still busy.
    pub dropped: AtomicU64,
    /// Datagrams sent.
    pub datagrams: AtomicU64,
    /// Encoder or socket errors.
    pub errors: AtomicU64,
}

/// One drone's encoder thread; it ends when this is dropped.
pub struct VideoOut {
    tx: SyncSender<Picture>,
    /// The counters.
    pub stats: Arc<VideoOutStats>,
}

impl VideoOut {
    /// Starts the thread; it sends from `socket` (bound to the drone's address, as a Tello's
    /// video comes from its own).
    ///
    /// # Errors
    /// The thread cannot start.
    pub fn start(socket: UdpSocket, look: Arc<Look>) -> std::io::Result<VideoOut> {
        let (tx, rx) = sync_channel::<Picture>(1);
        let stats = Arc::new(VideoOutStats::default());
        let counters = stats.clone();
        std::thread::Builder::new().name("virtual-tello-video".into()).spawn(move || {
            let mut stream: Option<Stream> = None;
            let mut rgb = Vec::new();
            while let Ok(p) = rx.recv() {
                if stream.as_ref().is_none_or(|s| (s.size, s.bitrate) != (p.size, p.bitrate_mbit_s))
                {
                    match Stream::new(&look, p.size, p.bitrate_mbit_s) {
                        Ok(s) => stream = Some(s),
                        Err(e) => {
                            tracing::warn!("virtual Tello video: {e}");
                            counters.errors.fetch_add(1, Relaxed);
                            stream = None;
                            continue;
                        }
                    }
                }
                let Some(s) = stream.as_mut() else { continue };
                s.renderer.render(&p.view, &p.others, None, p.noise_seed, &mut rgb);
                match s.encode(&rgb) {
                    Ok(bits) => {
                        for chunk in bits.chunks(CHUNK) {
                            if socket.send_to(chunk, p.to).is_ok() {
                                counters.datagrams.fetch_add(1, Relaxed);
                            } else {
                                counters.errors.fetch_add(1, Relaxed);
                            }
                        }
                        counters.frames.fetch_add(1, Relaxed);
                    }
                    Err(e) => {
                        tracing::debug!("virtual Tello video: encode: {e}");
                        counters.errors.fetch_add(1, Relaxed);
                    }
                }
            }
        })?;
        Ok(VideoOut { tx, stats })
    }

    /// Queues a frame; drops it (counted) when the encoder is still on the previous one.
    pub fn send(&self, picture: Picture) {
        match self.tx.try_send(picture) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => {
                self.stats.dropped.fetch_add(1, Relaxed);
            }
            Err(TrySendError::Disconnected(_)) => {
                self.stats.errors.fetch_add(1, Relaxed);
            }
        }
    }
}

/// One stream's renderer and encoder, for one resolution and bitrate.
struct Stream {
    size: (u32, u32),
    bitrate: u8,
    renderer: Renderer,
    encoder: Encoder,
    index: u64,
}

impl Stream {
    fn new(look: &Look, size: (u32, u32), bitrate: u8) -> anyhow::Result<Self> {
        let camera = look.camera.scaled(size.0, size.1)?;
        let renderer =
            Renderer::new(camera, look.render.clone(), look.landmark_size, look.drone_size)?;
        Ok(Self { size, bitrate, renderer, encoder: encoder(bitrate)?, index: 0 })
    }

    /// The frame as H.264 Annex-B, an IDR every [`GOP`] frames.
    fn encode(&mut self, rgb: &[u8]) -> anyhow::Result<Vec<u8>> {
        if self.index.is_multiple_of(GOP) {
            self.encoder.force_intra_frame();
        }
        self.index += 1;
        let (w, h) = (self.size.0 as usize, self.size.1 as usize);
        let yuv = YUVBuffer::from_rgb8_source(RgbSliceU8::new(rgb, (w, h)));
        Ok(self.encoder.encode(&yuv)?.to_vec())
    }
}

/// A Tello-like encoder: constant quality, or the bitrate `setbitrate` asked for.
fn encoder(bitrate_mbit_s: u8) -> anyhow::Result<Encoder> {
    let config = if bitrate_mbit_s == 0 {
        EncoderConfig::new().rate_control_mode(RateControlMode::Off).qp(QpRange::new(24, 32))
    } else {
        EncoderConfig::new()
            .rate_control_mode(RateControlMode::Bitrate)
            .bitrate(BitRate::from_bps(u32::from(bitrate_mbit_s) * 1_000_000))
    };
    Ok(Encoder::with_api_config(OpenH264API::from_source(), config.skip_frames(false))?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use advswarm_tello::video::{AnnexBAssembler, VideoDecoder};
    use nalgebra::{UnitQuaternion, Vector3};

    fn look() -> Look {
        Look {
            camera: PinholeCamera::reference(),
            render: RenderConfig::default(),
            landmark_size: [0.47, 0.28],
            drone_size: [0.175, 0.041],
        }
    }

    /// 2.5 m south of the landmark at 0.7 m, facing north (+y), as Exp. 1's drones start.
    fn view(camera: &PinholeCamera) -> View {
        let attitude = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        View { position: Vector3::new(0.0, -2.5, 0.7), r_wc: camera.r_wc(&attitude) }
    }

    #[test]
    fn the_rendered_landmark_comes_back_through_the_codec_at_both_resolutions() {
        let look = look();
        for size in [(640, 480), (960, 720)] {
            let mut stream = Stream::new(&look, size, 0).expect("stream");
            let mut rgb = Vec::new();
            let labels = stream.renderer.render(&view(&look.camera), &[], None, 7, &mut rgb);
            let landmark = labels.iter().find(|l| l.class == 81).expect("the landmark in view");
            // The label scales with the picture: the same object, more pixels.
            let width_px = landmark.xywh[2];
            let expected = 616.6350942 * f64::from(size.0) / 640.0 * 0.47 / 2.5;
            assert!(
                (width_px / expected - 1.0).abs() < 0.1,
                "{size:?}: {width_px} px, ~{expected}"
            );
            let bits = stream.encode(&rgb).expect("encodes");
            let mut asm = AnnexBAssembler::new();
            let mut dec = VideoDecoder::new().expect("decoder");
            let mut nals: Vec<Vec<u8>> = bits.chunks(CHUNK).flat_map(|c| asm.push(c)).collect();
            nals.extend(asm.flush());
            let mut frames = Vec::new();
            for nal in nals {
                frames.extend(dec.decode_nal(&nal).expect("decodes"));
            }
            let f = frames.pop().expect("a frame");
            assert_eq!((f.width, f.height), size);
            // What the decoder gives is the rendered picture up to the codec's loss.
            let mean_abs =
                f.rgb.iter().zip(&rgb).map(|(a, b)| f64::from(a.abs_diff(*b))).sum::<f64>()
                    / rgb.len() as f64;
            assert!(mean_abs < 6.0, "{size:?}: mean |decoded - rendered| {mean_abs}");
            let [cx, cy, ..] = landmark.xywh;
            let decoded = f.pixel(cx as u32, cy as u32).expect("inside");
            let at = (cy as usize * size.0 as usize + cx as usize) * 3;
            let rendered = &rgb[at..at + 3];
            assert!(
                decoded.iter().zip(rendered).all(|(a, b)| a.abs_diff(*b) < 40),
                "{size:?}: landmark centre decoded {decoded:?}, rendered {rendered:?}"
            );
        }
    }

    #[test]
    fn a_crop_is_no_stream() {
        assert!(Stream::new(&look(), (1280, 720), 0).is_err());
    }
}
