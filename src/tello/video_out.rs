//! A virtual Tello's video: after `streamon`, each camera frame is drawn, encoded to H.264 by
//! openh264 and sent as Annex-B in datagrams of at most 1460 bytes to the controller's video port,
//! as a Tello does. The picture is a stand-in until the renderer exists: a gradient floor with the
//! oracle camera's boxes filled in (the landmark white, drones red), at the camera's resolution.
//!
//! Encoding runs on a thread of its own per drone, fed through a one-frame queue: the world's
//! tick never waits for the encoder, and a frame the encoder has no time for is dropped
//! (counted), like a late frame on a real link.

use advswarm_protocol::Detection;
use openh264::OpenH264API;
use openh264::encoder::{Encoder, EncoderConfig, QpRange, RateControlMode};
use openh264::formats::{RgbSliceU8, YUVBuffer};
use std::net::{SocketAddr, UdpSocket};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::mpsc::{SyncSender, TrySendError, sync_channel};

/// A Tello's video datagrams are at most this long.
const CHUNK: usize = 1460;
/// An IDR every this many frames, so a receiver that joins or loses data recovers.
const GOP: u64 = 15;

/// One frame to draw: the boxes in pixels of a `width` × `height` image, and where to send it.
pub struct Picture {
    /// The controller's video address.
    pub to: SocketAddr,
    /// Image width, pixels (even).
    pub width: u32,
    /// Image height, pixels (even).
    pub height: u32,
    /// The oracle camera's boxes.
    pub boxes: Vec<Detection>,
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
    /// Starts the thread; it sends from a socket bound to `from` (the drone's address, port 0).
    ///
    /// # Errors
    /// The socket cannot be bound or the thread cannot start.
    pub fn start(from: std::net::IpAddr) -> std::io::Result<VideoOut> {
        let socket = UdpSocket::bind(SocketAddr::new(from, 0))?;
        let (tx, rx) = sync_channel::<Picture>(1);
        let stats = Arc::new(VideoOutStats::default());
        let counters = stats.clone();
        std::thread::Builder::new().name("virtual-tello-video".into()).spawn(move || {
            let mut encoder: Option<(Encoder, u32, u32)> = None;
            let mut index = 0u64;
            while let Ok(p) = rx.recv() {
                if encoder.as_ref().is_none_or(|(_, w, h)| (*w, *h) != (p.width, p.height)) {
                    let config = EncoderConfig::new()
                        .rate_control_mode(RateControlMode::Off)
                        .qp(QpRange::new(24, 32))
                        .skip_frames(false);
                    match Encoder::with_api_config(OpenH264API::from_source(), config) {
                        Ok(e) => encoder = Some((e, p.width, p.height)),
                        Err(e) => {
                            tracing::warn!("virtual Tello video: no encoder: {e}");
                            counters.errors.fetch_add(1, Relaxed);
                            continue;
                        }
                    }
                }
                let Some((enc, _, _)) = encoder.as_mut() else { continue };
                if index.is_multiple_of(GOP) {
                    enc.force_intra_frame();
                }
                index += 1;
                let rgb = draw(&p);
                let yuv = YUVBuffer::from_rgb8_source(RgbSliceU8::new(
                    &rgb,
                    (p.width as usize, p.height as usize),
                ));
                match enc.encode(&yuv) {
                    Ok(bits) => {
                        for chunk in bits.to_vec().chunks(CHUNK) {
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

/// The stand-in picture: a gradient, then each box filled (later boxes over earlier ones).
pub fn draw(p: &Picture) -> Vec<u8> {
    let (w, h) = (p.width as usize, p.height as usize);
    let mut rgb = vec![0u8; w * h * 3];
    for y in 0..h {
        let shade = (40 + 60 * y / h.max(1)) as u8;
        for px in rgb[y * w * 3..(y + 1) * w * 3].chunks_exact_mut(3) {
            px.copy_from_slice(&[shade, shade, shade + 10]);
        }
    }
    for b in &p.boxes {
        let colour = if b.class == 81 { [240, 240, 240] } else { [200, 60, 60] };
        let [cx, cy, bw, bh] = b.xywh;
        if ![cx, cy, bw, bh].iter().all(|v| v.is_finite()) {
            continue;
        }
        let x0 = (cx - bw / 2.0).clamp(0.0, w as f64) as usize;
        let x1 = (cx + bw / 2.0).clamp(0.0, w as f64) as usize;
        let y0 = (cy - bh / 2.0).clamp(0.0, h as f64) as usize;
        let y1 = (cy + bh / 2.0).clamp(0.0, h as f64) as usize;
        for y in y0..y1 {
            for px in rgb[(y * w + x0) * 3..(y * w + x1) * 3].chunks_exact_mut(3) {
                px.copy_from_slice(&colour);
            }
        }
    }
    rgb
}

#[cfg(test)]
mod tests {
    use super::*;
    use advswarm_agent::tello::video::{AnnexBAssembler, VideoDecoder};

    #[test]
    fn the_landmark_box_comes_back_through_the_codec() {
        let p = Picture {
            to: "127.0.0.1:9".parse().unwrap(),
            width: 320,
            height: 240,
            boxes: vec![Detection { class: 81, conf: 0.9, xywh: [200.0, 120.0, 60.0, 40.0] }],
        };
        let rgb = draw(&p);
        let config =
            EncoderConfig::new().rate_control_mode(RateControlMode::Off).qp(QpRange::new(24, 32));
        let mut enc = Encoder::with_api_config(OpenH264API::from_source(), config).unwrap();
        let bits = enc
            .encode(&YUVBuffer::from_rgb8_source(RgbSliceU8::new(&rgb, (320, 240))))
            .unwrap()
            .to_vec();
        let mut asm = AnnexBAssembler::new();
        let mut dec = VideoDecoder::new().unwrap();
        let mut frames = Vec::new();
        let mut nals: Vec<Vec<u8>> = bits.chunks(CHUNK).flat_map(|c| asm.push(c)).collect();
        nals.extend(asm.flush());
        for nal in nals {
            frames.extend(dec.decode_nal(&nal).unwrap());
        }
        let f = frames.pop().expect("a frame");
        assert_eq!((f.width, f.height), (320, 240));
        // Inside the box white, outside the gradient.
        assert!(f.pixel(200, 120).unwrap().iter().all(|&c| c > 200));
        assert!(f.pixel(100, 120).unwrap().iter().all(|&c| c < 130));
        assert!(f.pixel(225, 135).unwrap().iter().all(|&c| c > 200), "near the box's corner");
        assert!(f.pixel(240, 120).unwrap().iter().all(|&c| c < 130), "just outside it");
    }
}
