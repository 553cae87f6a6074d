//! Tests of [`super`] (video.rs).

use super::*;
use openh264::OpenH264API;
use openh264::encoder::{Encoder, EncoderConfig, FrameType, QpRange, RateControlMode};
use openh264::formats::{RgbSliceU8, YUVBuffer};
use std::net::{Ipv4Addr, SocketAddr};
use tokio::time::timeout;

const W: usize = 320;
const H: usize = 240;
const SQ: usize = 32;

/// Top-left corner of the bright square in source frame `i`.
fn square_at(i: usize) -> (usize, usize) {
    (8 + 3 * i, 20 + 2 * i)
}

/// A dark moving gradient with a white square.
fn synth(i: usize) -> YUVBuffer {
    let (sx, sy) = square_at(i);
    let mut rgb = vec![0u8; W * H * 3];
    for y in 0..H {
        for x in 0..W {
            let inside = (sx..sx + SQ).contains(&x) && (sy..sy + SQ).contains(&y);
            rgb[(y * W + x) * 3..][..3].copy_from_slice(&if inside {
                [255; 3]
            } else {
                [((x + i * 3) % 100) as u8, (y % 80) as u8, 60]
            });
        }
    }
    YUVBuffer::from_rgb8_source(RgbSliceU8::new(&rgb, (W, H)))
}

/// Encodes `n` frames, an IDR every `gop`; one Annex-B access unit per frame.
fn encode(n: usize, gop: usize) -> Vec<Vec<u8>> {
    // Constant quality, no rate control: every frame coded, none skipped.
    let config = EncoderConfig::new()
        .rate_control_mode(RateControlMode::Off)
        .qp(QpRange::new(22, 28))
        .skip_frames(false);
    let mut enc = Encoder::with_api_config(OpenH264API::from_source(), config).unwrap();
    (0..n)
        .map(|i| {
            if i % gop == 0 {
                enc.force_intra_frame();
            }
            let bits = enc.encode(&synth(i)).unwrap();
            assert_eq!(bits.frame_type() == FrameType::IDR, i % gop == 0, "frame {i}");
            bits.to_vec()
        })
        .collect()
}

/// As a Tello sends it: each access unit cut into 1460-byte datagrams.
fn datagrams(aus: &[Vec<u8>]) -> Vec<Vec<u8>> {
    aus.iter().flat_map(|au| au.chunks(TELLO_MAX_DATAGRAM).map(<[u8]>::to_vec)).collect()
}

fn assemble(chunks: impl IntoIterator<Item = Vec<u8>>) -> (Vec<Vec<u8>>, AssemblerStats) {
    let mut asm = AnnexBAssembler::new();
    let mut nals: Vec<Vec<u8>> = chunks.into_iter().flat_map(|c| asm.push(&c)).collect();
    nals.extend(asm.flush());
    (nals, asm.stats())
}

/// The source frame whose square the decoded frame shows, checked to within 2 px.
fn source_index(f: &Frame) -> usize {
    let (mut n, mut sx, mut sy) = (0, 0, 0);
    for y in 0..f.height {
        for x in 0..f.width {
            if f.pixel(x, y).unwrap().iter().all(|&c| c > 200) {
                (n, sx, sy) = (n + 1, sx + x as usize, sy + y as usize);
            }
        }
    }
    assert!((SQ * SQ * 8 / 10..SQ * SQ * 12 / 10).contains(&n), "{n} bright pixels");
    let (cx, cy) = (sx / n - SQ / 2, sy / n - SQ / 2);
    let i = (cx.saturating_sub(8) + 1) / 3;
    let (ex, ey) = square_at(i);
    assert!(cx.abs_diff(ex) <= 2 && cy.abs_diff(ey) <= 2, "square ({cx}, {cy}) vs {i}");
    i
}

fn decode_all(nals: &[Vec<u8>]) -> (Vec<Frame>, DecoderStats) {
    let mut dec = VideoDecoder::new().unwrap();
    let frames = nals.iter().filter_map(|n| dec.decode_nal(n).ok().flatten()).collect();
    (frames, dec.stats())
}

#[test]
fn assembler_split_anywhere_gives_same_nals() {
    let aus = encode(30, 30);
    let stream = aus.concat();
    let (whole, stats) = assemble([stream.clone()]);
    // Nothing lost or added, every unit starts with a start code, as many as openh264 sees.
    assert!(whole.concat() == stream);
    assert!(whole.iter().all(|n| start_code_len(n) > 0));
    assert_eq!(whole.len(), openh264::nal_units(&stream).count());
    assert_eq!(stats, AssemblerStats { nal_units: whole.len() as u64, ..<_>::default() });
    let types: Vec<u8> = whole.iter().take(3).map(|n| n[start_code_len(n)] & 0x1f).collect();
    assert_eq!(types, [7, 8, 5]);
    let bytes = stream.iter().map(|&b| vec![b]);
    assert!(assemble(bytes).0 == whole, "byte by byte");
    let sizes = [1, 2, 3, 4, 5, 7, 1460, 13, 2, 999];
    let (mut awkward, mut at) = (Vec::new(), 0);
    while at < stream.len() {
        let end = (at + sizes[awkward.len() % sizes.len()]).min(stream.len());
        awkward.push(stream[at..end].to_vec());
        at = end;
    }
    assert!(assemble(awkward).0 == whole, "awkward splits");
    assert!(assemble(datagrams(&aus)).0 == whole, "datagrams");
}

#[test]
fn assembler_drops_leading_garbage_and_counts() {
    let aus = encode(3, 30);
    let garbage = vec![0xde, 0xad, 0x00, 0x01, 0xbe, 0x00, 0x00];
    let (clean, _) = assemble(datagrams(&aus));
    let (nals, stats) = assemble(std::iter::once(garbage.clone()).chain(datagrams(&aus)));
    assert!(nals == clean);
    assert_eq!(stats.garbage_bytes, garbage.len() as u64);
}

#[test]
fn assembler_drops_oversized_nal() {
    let mut asm = AnnexBAssembler::with_max_nal_size(4000);
    let mut junk = vec![0, 0, 0, 1, 0x65];
    junk.resize(10_000, 0xaa);
    for d in junk.chunks(TELLO_MAX_DATAGRAM) {
        assert!(asm.push(d).is_empty());
        assert!(asm.buffered() <= 4000 + TELLO_MAX_DATAGRAM);
    }
    assert_eq!(asm.stats().oversized, 1);
    let stream = encode(3, 30).concat();
    let mut nals = asm.push(&stream);
    nals.extend(asm.flush());
    assert!(nals.concat() == stream, "resynchronised at the next start code");
    assert!(asm.stats().garbage_bytes > 0);
}

#[test]
fn decodes_synthetic_sequence_and_finds_square() {
    let (nals, _) = assemble(datagrams(&encode(30, 30)));
    let (frames, stats) = decode_all(&nals);
    assert_eq!(frames.len(), 30);
    assert_eq!(stats.decode_errors, 0);
    for (i, f) in frames.iter().enumerate() {
        assert_eq!((f.width, f.height, f.rgb.len(), f.index), (320, 240, W * H * 3, i as u64));
        assert_eq!(source_index(f), i);
    }
    assert!(VideoDecoder::new().unwrap().decode_nal(&[0x65, 1, 2]).is_err());
}

#[test]
fn recovers_at_next_idr_after_loss_and_garbage() {
    let aus = encode(90, 30);
    let mut junk = vec![0, 0, 0, 1, 0x41];
    junk.extend((0..700u32).map(|k| (k.wrapping_mul(2_654_435_761) >> 24) as u8 | 0x80));
    let mut grams = Vec::new();
    for (i, au) in aus.iter().enumerate() {
        let mut g = datagrams(std::slice::from_ref(au));
        match i {
            10 => continue,                  // a whole frame lost
            11 => g.truncate(g.len() / 2),   // half of the next one
            40 => g.insert(0, junk.clone()), // a bogus P slice before frame 40
            _ => {}
        }
        grams.extend(g);
    }
    let last = grams.last_mut().unwrap();
    last.truncate(last.len() / 3); // the stream ends mid-NAL
    let (nals, _) = assemble(grams);
    let (frames, stats) = decode_all(&nals);
    assert!(stats.decode_errors >= 2 && stats.skipped_awaiting_intra > 0, "{stats:?}");
    // Every picture that comes out shows its square where it was drawn: nothing smeared.
    let seen: Vec<usize> = frames.iter().map(source_index).collect();
    assert!(seen.windows(2).all(|w| w[0] < w[1]), "{seen:?}");
    assert_eq!(seen[..10], (0..10).collect::<Vec<_>>()[..]);
    assert!(seen.iter().all(|i| !(11..30).contains(i)), "{seen:?}");
    assert!((30..39).all(|i| seen.contains(&i)), "{seen:?}");
    // From the IDR at 60 on, everything but the truncated last frame decodes.
    let tail: Vec<usize> = seen.iter().copied().filter(|&i| i >= 60).collect();
    assert_eq!(tail, (60..89).collect::<Vec<_>>());
}

async fn wait_for(rx: &VideoReceiver, what: impl Fn(&VideoStats) -> bool) -> VideoStats {
    let poll = async {
        loop {
            let s = rx.stats();
            if what(&s) {
                return s;
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    };
    timeout(Duration::from_secs(20), poll).await.unwrap_or_else(|_| panic!("{:?}", rx.stats()))
}

async fn bound() -> (UdpSocket, SocketAddr) {
    let s = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0)).await.unwrap();
    let a = s.local_addr().unwrap();
    (s, a)
}

#[tokio::test]
async fn receiver_over_udp_publishes_latest_frame() {
    let (sock, to) = bound().await;
    let (tx, _) = bound().await;
    let mut rx = spawn_receiver(sock, Some(IpAddr::V4(Ipv4Addr::LOCALHOST)));
    let mut frames = rx.frames();
    let grams: Vec<Vec<u8>> =
        std::iter::once(vec![0x42; 100]).chain(datagrams(&encode(30, 30))).collect();
    let mut first = None;
    for g in &grams {
        tx.send_to(g, to).await.unwrap();
        // Pace like a camera so the socket buffer never overflows on a loaded machine.
        tokio::time::sleep(Duration::from_millis(1)).await;
        if first.is_none() && frames.has_changed().unwrap() {
            first = frames.borrow_and_update().clone(); // held: a busy consumer
        }
    }
    // Each picture ends with its short last datagram: the last one is decoded without waiting
    // for a next picture's start code.
    let s = wait_for(&rx, |s| s.decoder.frames_decoded >= 30).await;
    assert_eq!(
        (s.datagrams, s.wrong_source, s.assembler.garbage_bytes),
        (grams.len() as u64, 0, 100)
    );
    assert_eq!(s.bytes, grams.iter().map(|g| g.len() as u64).sum::<u64>());
    let latest = timeout(Duration::from_secs(5), frames.wait_for(|f| f.is_some()))
        .await
        .unwrap()
        .unwrap()
        .clone()
        .unwrap();
    assert_eq!((latest.width, latest.height, latest.index), (320, 240, 29));
    assert_eq!(source_index(&latest), 29);
    assert!(latest.arrived.is_some_and(|t| t.elapsed() < Duration::from_secs(60)));
    let first = first.expect("a frame arrived while sending");
    // Held from `first` on: every later frame but the one in the channel went unseen.
    assert_eq!(s.frames_dropped_stale, 28u64.saturating_sub(first.index), "{s:?}");
    assert!(first.index < 28, "first frame {} came too late to test staleness", first.index);
    rx.shutdown();
    let closed = timeout(Duration::from_secs(5), frames.changed()).await.unwrap();
    assert!(closed.is_err(), "channel closes after shutdown");
}

#[tokio::test]
async fn receiver_ignores_wrong_source() {
    let (sock, to) = bound().await;
    let (tx, _) = bound().await;
    let rx = spawn_receiver(sock, Some("192.0.2.1".parse().unwrap()));
    let grams = datagrams(&encode(5, 30));
    for g in &grams {
        tx.send_to(g, to).await.unwrap();
    }
    let s = wait_for(&rx, |s| s.wrong_source == grams.len() as u64).await;
    assert_eq!((s.datagrams, s.decoder.frames_decoded), (0, 0));
    assert!(rx.frames().borrow().is_none());
}
