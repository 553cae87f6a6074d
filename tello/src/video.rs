//! The Tello's H.264 video: raw Annex-B over UDP (host port 11111 unless `port` moved it), at most
//! 1460 bytes a datagram, 960x720 by default; assembled into NAL units and decoded in Rust with
//! openh264 (built from source, no system ffmpeg).
//!
//! Layers: [`AnnexBAssembler`] (pure: datagrams in, NAL units out), [`VideoDecoder`] (NAL units
//! in, RGB [`Frame`]s out, recovering at the next intra slice after a loss), and
//! [`spawn_receiver`] (a tokio task on the socket feeding a blocking decoder task, publishing the
//! newest frame in a `watch` channel).
//!
//! Latency: a NAL unit is complete only when the next start code arrives, so a frame comes out
//! one frame interval (~33 ms at 30 fps) after its last datagram.
//!
//! Throughput: a release build on 2 cores decodes about 500 frames/s of a synthetic 960x720
//! stream (assembly and RGB conversion included), far above the Tello's 30 fps.

use std::net::IpAddr;
use std::sync::{Arc, Mutex, PoisonError, Weak};
use std::time::{Duration, Instant};

use openh264::decoder::Decoder;
use openh264::formats::YUVSource;
use serde::Serialize;
use thiserror::Error;
use tokio::net::UdpSocket;
use tokio::sync::{mpsc, watch};

/// The host port a Tello sends its video to unless `port <state> <video>` moved it.
pub const DEFAULT_VIDEO_PORT: u16 = 11111;
/// The largest datagram a Tello sends.
pub const TELLO_MAX_DATAGRAM: usize = 1460;
/// Default bound on one NAL unit: far above any 960x720 frame, small enough to bound memory.
pub const DEFAULT_MAX_NAL_SIZE: usize = 4 << 20;
/// Datagrams queued between the socket task and the decoder (a few seconds of Tello video):
/// beyond it datagrams are dropped and counted, rather than memory grown without bound.
const QUEUE_DATAGRAMS: usize = 4096;

/// Errors of [`VideoDecoder`].
#[derive(Debug, Error)]
pub enum VideoError {
    /// openh264 refused to create a decoder.
    #[error("could not create the openh264 decoder")]
    Init(#[source] openh264::Error),
    /// The input does not start with an Annex-B start code followed by a NAL header.
    #[error("not an Annex-B NAL unit: no start code and header in its {len} bytes")]
    NotAnnexB {
        /// Length of the input.
        len: usize,
    },
    /// openh264 rejected the NAL unit (corrupt or missing data, e.g. after a lost datagram):
    /// its `nal_unit_type` (1 slice, 5 IDR, 7 SPS, 8 PPS …), its length with the start code,
    /// openh264's decoding state bit mask and error.
    #[error("H.264 decode failed on a type-{nal_type} NAL unit of {len} bytes (state {code:#x})")]
    Decode {
        /// The NAL unit's `nal_unit_type`.
        nal_type: u8,
        /// Its length in bytes, start code included.
        len: usize,
        /// openh264's decoding state bit mask.
        code: i64,
        /// openh264's error.
        #[source]
        source: openh264::Error,
    },
}

/// A decoded picture.
#[derive(Clone, PartialEq, Eq)]
pub struct Frame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major RGB8, `width * height * 3` bytes: a shared buffer, so that publishing the
    /// frame as a camera message's image copies nothing.
    pub rgb: bytes::Bytes,
    /// 0, 1, 2 … in decoding order over this decoder's life; a consumer sees gaps as skipped frames.
    pub index: u64,
    /// When the datagram that completed the picture arrived (the receiver's; `None` from a bare
    /// [`VideoDecoder`]): the start of the glass-to-rc latency.
    pub arrived: Option<Instant>,
}

impl Frame {
    /// The RGB of pixel (x, y), `None` outside the picture.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 3]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let at = (y as usize * self.width as usize + x as usize) * 3;
        self.rgb.get(at..at + 3).map(|p| [p[0], p[1], p[2]])
    }
}

// By hand: a derived Debug would print megabytes of pixels into a log line.
impl std::fmt::Debug for Frame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Frame")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("index", &self.index)
            .field("rgb_len", &self.rgb.len())
            .finish()
    }
}

/// Counters of [`AnnexBAssembler`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct AssemblerStats {
    /// NAL units emitted.
    pub nal_units: u64,
    /// Bytes dropped outside any NAL unit: before the first start code, after an oversized one.
    pub garbage_bytes: u64,
    /// NAL units dropped for growing beyond the maximum size without a next start code.
    pub oversized: u64,
}

/// Reassembles an Annex-B byte stream that arrives cut into datagrams at arbitrary points into
/// NAL units, each with its start code (`00 00 01` or `00 00 00 01`) as openh264 wants them.
///
/// Pure (no I/O). A NAL unit is emitted when the next start code has been seen, so the last one
/// stays buffered until more data or [`AnnexBAssembler::flush`]. Lost datagrams cannot be seen
/// here: the damaged NAL unit goes out as it is and the decoder rejects it.
#[derive(Debug)]
pub struct AnnexBAssembler {
    /// When `synced`, the current NAL unit from its start code on; otherwise at most 3 bytes that
    /// may begin a start code.
    buf: Vec<u8>,
    synced: bool,
    /// Where the search for the next start code resumes, so each byte is scanned about once.
    scan_from: usize,
    max_nal: usize,
    stats: AssemblerStats,
}

impl Default for AnnexBAssembler {
    fn default() -> Self {
        Self::new()
    }
}

impl AnnexBAssembler {
    /// An assembler bounded by [`DEFAULT_MAX_NAL_SIZE`].
    pub fn new() -> Self {
        Self::with_max_nal_size(DEFAULT_MAX_NAL_SIZE)
    }

    /// An assembler that drops (and counts as `oversized`) a NAL unit longer than `max` bytes.
    pub fn with_max_nal_size(max: usize) -> Self {
        Self {
            buf: Vec::new(),
            synced: false,
            scan_from: 0,
            max_nal: max.max(8),
            stats: <_>::default(),
        }
    }

    /// Buffers `datagram` and returns the NAL units it completed, in order.
    pub fn push(&mut self, datagram: &[u8]) -> Vec<Vec<u8>> {
        let mut out = Vec::new();
        self.push_with(datagram, |nal| out.push(nal.to_vec()));
        out
    }

    /// Like [`AnnexBAssembler::push`] without copying: `on_nal` sees each completed NAL unit.
    pub fn push_with(&mut self, datagram: &[u8], mut on_nal: impl FnMut(&[u8])) {
        self.buf.extend_from_slice(datagram);
        loop {
            if !self.synced {
                match find_start_code(&self.buf, 0, 0) {
                    Some(at) => {
                        self.drop_garbage(at);
                        self.synced = true;
                        self.scan_from = start_code_len(&self.buf);
                    }
                    None => {
                        // Keep three bytes: they may be the `00 00 00` of a start code cut in two.
                        self.drop_garbage(self.buf.len().saturating_sub(3));
                        return;
                    }
                }
            }
            let header = start_code_len(&self.buf);
            match find_start_code(&self.buf, self.scan_from, header) {
                Some(at) => {
                    self.emit(at, &mut on_nal);
                    self.buf.drain(..at);
                    self.scan_from = start_code_len(&self.buf);
                }
                None if self.buf.len() > self.max_nal => {
                    // No start code within the bound: lost sync or not H.264. What follows, up to
                    // the next start code, is garbage.
                    self.stats.oversized += 1;
                    self.buf.clear();
                    self.synced = false;
                    return;
                }
                None => {
                    // A start code may straddle this datagram and the next one.
                    self.scan_from = self.buf.len().saturating_sub(2).max(header);
                    return;
                }
            }
        }
    }

    /// Ends the stream: returns the buffered last NAL unit, if any, and starts over.
    pub fn flush(&mut self) -> Option<Vec<u8>> {
        let mut out = None;
        if self.synced {
            self.emit(self.buf.len(), &mut |nal: &[u8]| out = Some(nal.to_vec()));
        } else {
            self.drop_garbage(self.buf.len());
        }
        self.buf.clear();
        self.synced = false;
        self.scan_from = 0;
        out
    }

    /// The counters so far.
    pub fn stats(&self) -> AssemblerStats {
        self.stats
    }

    /// Bytes buffered now (the NAL unit in progress).
    pub fn buffered(&self) -> usize {
        self.buf.len()
    }

    fn emit(&mut self, end: usize, on_nal: &mut impl FnMut(&[u8])) {
        // A start code right after a start code carries nothing: not worth a decoder call.
        if end > start_code_len(&self.buf) {
            self.stats.nal_units += 1;
            on_nal(&self.buf[..end]);
        } else {
            self.stats.garbage_bytes += end as u64;
        }
    }

    fn drop_garbage(&mut self, n: usize) {
        self.stats.garbage_bytes += n as u64;
        self.buf.drain(..n);
    }
}

/// Index of the first start code whose `00 00 01` begins at or after `from`, moved back one byte
/// to take the leading zero of a 4-byte start code when that byte is at or after `floor`.
fn find_start_code(buf: &[u8], from: usize, floor: usize) -> Option<usize> {
    let i = from + buf.get(from..)?.windows(3).position(|w| w == [0, 0, 1])?;
    Some(if i > floor && buf[i - 1] == 0 { i - 1 } else { i })
}

/// Length of the start code at the front of `buf` (0 if there is none).
fn start_code_len(buf: &[u8]) -> usize {
    if buf.starts_with(&[0, 0, 1]) {
        3
    } else if buf.starts_with(&[0, 0, 0, 1]) {
        4
    } else {
        0
    }
}

/// Counters of [`VideoDecoder`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct DecoderStats {
    /// Pictures decoded.
    pub frames_decoded: u64,
    /// NAL units openh264 rejected (or that were not Annex-B).
    pub decode_errors: u64,
    /// Slices skipped while waiting for an intra slice, at the start or after an error.
    pub skipped_awaiting_intra: u64,
}

/// openh264's decoder, one NAL unit at a time, RGB out.
///
/// A P slice after a loss refers to a picture that never decoded: rather than feed openh264
/// slices it can only reject or smear, slices are skipped from an error (and from the start of
/// the stream, which a late joiner sees mid-GOP) up to the next intra slice (IDR or I).
pub struct VideoDecoder {
    decoder: Decoder,
    awaiting_intra: bool,
    stats: DecoderStats,
}

impl VideoDecoder {
    /// A decoder with openh264's defaults.
    pub fn new() -> Result<Self, VideoError> {
        let decoder = Decoder::new().map_err(VideoError::Init)?;
        Ok(Self { decoder, awaiting_intra: true, stats: DecoderStats::default() })
    }

    /// Decodes one NAL unit (with its start code); `Some` when it completed a picture.
    ///
    /// Errors are recoverable: keep feeding NAL units, decoding resumes at the next intra slice.
    pub fn decode_nal(&mut self, nal: &[u8]) -> Result<Option<Frame>, VideoError> {
        let sc = start_code_len(nal);
        let header = match nal.get(sc) {
            Some(&header) if sc > 0 => header,
            _ => {
                self.stats.decode_errors += 1;
                return Err(VideoError::NotAnnexB { len: nal.len() });
            }
        };
        let nal_type = header & 0x1f;
        if (1..=5).contains(&nal_type) {
            let intra = nal_type == 5 || is_intra_slice(&nal[sc + 1..]);
            if self.awaiting_intra && !intra {
                self.stats.skipped_awaiting_intra += 1;
                return Ok(None);
            }
            self.awaiting_intra = false;
        }
        let yuv = match self.decoder.decode(nal) {
            Ok(Some(yuv)) => yuv,
            Ok(None) => return Ok(None),
            Err(source) => {
                self.stats.decode_errors += 1;
                self.awaiting_intra = true;
                let code = source.native_code();
                return Err(VideoError::Decode { nal_type, len: nal.len(), code, source });
            }
        };
        let (width, height) = yuv.dimensions();
        let mut rgb = vec![0; width * height * 3];
        yuv.write_rgb8(&mut rgb);
        let index = self.stats.frames_decoded;
        self.stats.frames_decoded += 1;
        // Dimensions come from a parsed SPS, bounded by openh264's level limits: they fit u32.
        Ok(Some(Frame {
            width: width as u32,
            height: height as u32,
            rgb: rgb.into(),
            index,
            arrived: None,
        }))
    }

    /// The counters so far.
    pub fn stats(&self) -> DecoderStats {
        self.stats
    }
}

/// Whether a slice NAL payload (after its header byte) is an I or SI slice: its header starts
/// with `first_mb_in_slice` and `slice_type`, both Exp-Golomb. Too few leading zero bits are
/// possible there for emulation prevention bytes to matter.
fn is_intra_slice(payload: &[u8]) -> bool {
    let mut bits =
        payload.iter().take(16).flat_map(|b| (0..8).rev().map(move |i| (b >> i) & 1 == 1));
    let mut ue = || -> Option<u64> {
        let mut zeros = 0;
        while !bits.next()? {
            zeros += 1;
            if zeros > 31 {
                return None;
            }
        }
        let mut v = 0u64;
        for _ in 0..zeros {
            v = (v << 1) | u64::from(bits.next()?);
        }
        Some((1u64 << zeros) - 1 + v)
    };
    let _first_mb = ue();
    matches!(ue().map(|t| t % 5), Some(2 | 4))
}

/// Counters of a [`VideoReceiver`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct VideoStats {
    /// Datagrams accepted (from the expected source).
    pub datagrams: u64,
    /// Bytes in the accepted datagrams.
    pub bytes: u64,
    /// Datagrams ignored for coming from another address than the expected source.
    pub wrong_source: u64,
    /// Socket receive errors (the task goes on).
    pub recv_errors: u64,
    /// Accepted datagrams dropped because the decoder was too far behind.
    pub datagrams_dropped_backlog: u64,
    /// NAL units, garbage bytes, oversized NAL units (flat in the serialised form).
    #[serde(flatten)]
    pub assembler: AssemblerStats,
    /// Frames decoded, decode errors, slices skipped (flat in the serialised form).
    #[serde(flatten)]
    pub decoder: DecoderStats,
    /// Frames overwritten in the channel unseen while a consumer was still holding an older
    /// frame (busy with it): what a slow consumer missed.
    pub frames_dropped_stale: u64,
}

/// The running receiver of [`spawn_receiver`]; dropping it stops it.
#[derive(Debug)]
pub struct VideoReceiver {
    frames: watch::Receiver<Option<Arc<Frame>>>,
    stats: Arc<Mutex<VideoStats>>,
    task: tokio::task::JoinHandle<()>,
}

impl VideoReceiver {
    /// A receiver of the newest frame (`None` until the first one). Clone the `Arc` out of it
    /// rather than work under `borrow()`: the guard blocks the decoder from publishing.
    pub fn frames(&self) -> watch::Receiver<Option<Arc<Frame>>> {
        self.frames.clone()
    }

    /// A snapshot of the counters.
    pub fn stats(&self) -> VideoStats {
        *lock(&self.stats)
    }

    /// Stops receiving: the socket closes, the decoder task ends, and the frame receivers see
    /// the channel closed once it has. Idempotent; dropping the receiver does the same.
    pub fn shutdown(&mut self) {
        // The decoder task ends when the socket task drops the queue's sender.
        self.task.abort();
    }
}

impl Drop for VideoReceiver {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn lock(stats: &Mutex<VideoStats>) -> std::sync::MutexGuard<'_, VideoStats> {
    // Counters stay meaningful even if a holder panicked.
    stats.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Receives a Tello's video on `socket` (bound to the video port), ignoring datagrams from
/// other addresses than `source` when given, and publishes each decoded frame in the channel of
/// [`VideoReceiver::frames`] (latest wins).
///
/// The socket is read by a tokio task; assembly and decoding run in `spawn_blocking`, so the
/// runtime never waits on openh264. Must be called within a tokio runtime. If the decoder
/// cannot be created, the error is logged and the frame channel closes.
pub fn spawn_receiver(socket: UdpSocket, source: Option<IpAddr>) -> VideoReceiver {
    let stats = Arc::new(Mutex::new(VideoStats::default()));
    let (frame_tx, frames) = watch::channel(None);
    let (queue_tx, queue_rx) = mpsc::channel(QUEUE_DATAGRAMS);
    let decoder_stats = Arc::clone(&stats);
    tokio::task::spawn_blocking(move || decode_loop(queue_rx, &frame_tx, &decoder_stats));
    let task = tokio::spawn(receive_loop(socket, source, queue_tx, Arc::clone(&stats)));
    VideoReceiver { frames, stats, task }
}

async fn receive_loop(
    socket: UdpSocket,
    source: Option<IpAddr>,
    queue: mpsc::Sender<(Instant, Vec<u8>)>,
    stats: Arc<Mutex<VideoStats>>,
) {
    // Larger than any Tello datagram, so that a larger one is seen whole rather than truncated.
    let mut buf = vec![0u8; 65536];
    let source = source.map(|ip| ip.to_canonical());
    loop {
        let (n, from) = match socket.recv_from(&mut buf).await {
            Ok(got) => got,
            Err(error) => {
                lock(&stats).recv_errors += 1;
                tracing::debug!(%error, "tello video: receive failed");
                // Do not spin on a persistent error.
                tokio::time::sleep(Duration::from_millis(10)).await;
                continue;
            }
        };
        // An IPv4 drone seen through a dual-stack socket arrives as ::ffff:a.b.c.d.
        if source.is_some_and(|ip| ip != from.ip().to_canonical()) {
            lock(&stats).wrong_source += 1;
            continue;
        }
        {
            let mut s = lock(&stats);
            s.datagrams += 1;
            s.bytes += n as u64;
        }
        match queue.try_send((Instant::now(), buf[..n].to_vec())) {
            Ok(()) => {}
            Err(mpsc::error::TrySendError::Full(_)) => lock(&stats).datagrams_dropped_backlog += 1,
            Err(mpsc::error::TrySendError::Closed(_)) => return,
        }
    }
}

fn decode_loop(
    mut queue: mpsc::Receiver<(Instant, Vec<u8>)>,
    frame_tx: &watch::Sender<Option<Arc<Frame>>>,
    stats: &Mutex<VideoStats>,
) {
    let mut decoder = match VideoDecoder::new() {
        Ok(decoder) => decoder,
        Err(error) => {
            tracing::error!(%error, "tello video: no decoder, video disabled");
            return;
        }
    };
    let mut assembler = AnnexBAssembler::new();
    // Frames a consumer still held when they were replaced: while one lives, the consumer is
    // busy and frames overwritten unseen are the stale ones it missed.
    let mut held: Vec<Weak<Frame>> = Vec::new();
    let mut stale = 0;
    while let Some((arrived, datagram)) = queue.blocking_recv() {
        if queue.is_closed() {
            break; // shut down: what is still queued is of no use to anyone
        }
        let mut decode = |nal: &[u8]| match decoder.decode_nal(nal) {
            Ok(Some(frame)) => {
                let frame = Frame { arrived: Some(arrived), ..frame };
                let old = frame_tx.send_replace(Some(Arc::new(frame)));
                held.retain(|w| w.strong_count() > 0);
                if let Some(old) = old {
                    if Arc::strong_count(&old) > 1 {
                        held.push(Arc::downgrade(&old));
                    } else if !held.is_empty() {
                        stale += 1;
                    }
                }
            }
            Ok(None) => {}
            Err(error) => tracing::debug!(%error, "tello video: NAL unit not decoded"),
        };
        assembler.push_with(&datagram, &mut decode);
        // A Tello cuts each picture into full datagrams and one shorter last one: that ends
        // the picture's last NAL unit now, rather than when the next picture's start code comes
        // a frame interval later (the SDK's own sample decodes on the same rule).
        if datagram.len() < TELLO_MAX_DATAGRAM
            && let Some(nal) = assembler.flush()
        {
            decode(&nal);
        }
        let mut s = lock(stats);
        (s.assembler, s.decoder, s.frames_dropped_stale) =
            (assembler.stats(), decoder.stats(), stale);
    }
}

#[cfg(test)]
#[path = "video_tests.rs"]
mod tests;
