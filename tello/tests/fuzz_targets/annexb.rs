//! Fuzz entry `annexb` (fuzz/fuzz_targets/annexb.rs runs it under libFuzzer,
//! tests/fuzz_regressions.rs over the corpus on stable): the input is a Tello video stream,
//! cut into datagrams and reassembled by `AnnexBAssembler` as the video receiver does.
//!
//! Input: byte 0 chooses how the rest is cut (a seed for the datagram sizes), bytes 1.. are the
//! stream. Beyond "never panics", the assembler's contract: the NAL units do not depend on how
//! the stream was cut (one datagram or many), each begins with a start code and holds more,
//! and every byte is accounted for (in a NAL unit, counted as garbage, or still buffered); a
//! small bound on the NAL size exercises the oversized path.

use advswarm_tello::video::AnnexBAssembler;

/// Datagram sizes from `seed`: 1..=64 bytes, or 1..=1460 (a Tello's largest) when bit 7 is set.
fn cuts(seed: u8, len: usize) -> Vec<usize> {
    let max = if seed & 0x80 != 0 { 1460 } else { 64 };
    let mut x = u32::from(seed) | 1;
    let mut out = Vec::new();
    let mut at = 0;
    while at < len {
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        let n = (x as usize % max + 1).min(len - at);
        out.push(n);
        at += n;
    }
    out
}

/// Every NAL unit of `stream` fed in pieces of `sizes`, the flushed last one included, and the
/// assembler's counters.
fn assemble(
    stream: &[u8],
    sizes: &[usize],
    max_nal: usize,
) -> (Vec<Vec<u8>>, advswarm_tello::video::AssemblerStats) {
    let mut a = AnnexBAssembler::with_max_nal_size(max_nal);
    let mut nals = Vec::new();
    let mut at = 0;
    for &n in sizes {
        nals.extend(a.push(&stream[at..at + n]));
        at += n;
    }
    nals.extend(a.flush());
    assert_eq!(a.buffered(), 0, "flush leaves bytes buffered");
    (nals, a.stats())
}

fn starts_with_start_code(nal: &[u8]) -> bool {
    let sc = if nal.starts_with(&[0, 0, 1]) {
        3
    } else if nal.starts_with(&[0, 0, 0, 1]) {
        4
    } else {
        return false;
    };
    nal.len() > sc
}

/// The entry: never panics, whatever `data` is.
pub fn run(data: &[u8]) {
    let Some((&seed, stream)) = data.split_first() else { return };
    let whole = assemble(stream, &[stream.len()], usize::MAX);
    let cut = assemble(stream, &cuts(seed, stream.len()), usize::MAX);
    assert_eq!(whole.0, cut.0, "the NAL units depend on the datagram boundaries");
    assert_eq!(whole.1, cut.1, "the counters depend on the datagram boundaries");
    let (nals, stats) = whole;
    assert_eq!(stats.nal_units, nals.len() as u64);
    assert_eq!(stats.oversized, 0);
    for nal in &nals {
        assert!(starts_with_start_code(nal), "a NAL unit without start code: {nal:02x?}");
    }
    let emitted: usize = nals.iter().map(Vec::len).sum();
    assert_eq!(emitted as u64 + stats.garbage_bytes, stream.len() as u64, "bytes lost");
    // The oversized path: a bound far below the stream's NAL units.
    let (small, stats) = assemble(stream, &cuts(seed, stream.len()), 16);
    assert_eq!(stats.nal_units, small.len() as u64);
    for nal in &small {
        assert!(starts_with_start_code(nal), "a NAL unit without start code: {nal:02x?}");
    }
}
