//! The recorder's file against its reader: what goes in comes out, in order, with its
//! schema; a file cut short reads up to its last complete chunk.

use super::read::{Reading, Recorded};
use super::{Recorder, RecorderOptions};
use advswarm_protocol::{Clock, ClockMode, Header, RobotId, State, SwarmName, encode};
use std::time::Duration;
use zenoh::bytes::{Encoding, ZBytes};
use zenoh::key_expr::KeyExpr;

fn key(k: &'static str) -> KeyExpr<'static> {
    KeyExpr::new(k).unwrap()
}

fn bytes() -> Encoding {
    Encoding::ZENOH_BYTES
}

fn clock(k: u64) -> Vec<u8> {
    let swarm = SwarmName::new("lab").unwrap();
    encode(&Clock {
        header: Header::new(swarm, RobotId::new("r1").unwrap(), k, k * 35_000_000).in_run(7),
        tick: k,
        t_s: k as f64 * 0.035,
        dt_s: 0.035,
        mode: ClockMode::Lockstep,
        stop: false,
        topology_tick: Some(0),
    })
}

fn state(k: u64) -> Vec<u8> {
    let swarm = SwarmName::new("lab").unwrap();
    encode(&State {
        header: Header::new(swarm, RobotId::new("r2").unwrap(), k, k * 35_000_000).in_run(7),
        position: [k as f64, 0.5, 0.7],
        velocity: [0.0; 3],
        covariance: advswarm_protocol::Covariance6::ZERO,
        position_measured: true,
        obs_ratio: 1.0,
        localized: None,
        accuses: Vec::new(),
    })
}

fn record(path: &std::path::Path, ticks: u64, chunk_bytes: u64) {
    record_with(path, ticks, chunk_bytes, None);
}

/// A recording of `ticks` ticks in chunks of `chunk_bytes` at `path`: its bytes, and every
/// message it holds read whole.
fn recorded(path: &std::path::Path, ticks: u64, chunk_bytes: u64) -> (Vec<u8>, Vec<Recorded>) {
    record(path, ticks, chunk_bytes);
    let whole = std::fs::read(path).unwrap();
    (whole, Reading::open(path).unwrap().collect())
}

/// That `got` is the first messages of `full`, key and bytes.
fn assert_prefix(got: &[Recorded], full: &[Recorded], what: &str) {
    for (a, b) in got.iter().zip(full) {
        assert_eq!((&a.key, &a.data), (&b.key, &b.data), "{what}: a prefix of the whole");
    }
}

/// Records `ticks` ticks of a clock and r2's state, and a foreign sample, with Foxglove's
/// channels when `foxglove` says one frame in how many.
fn record_with(path: &std::path::Path, ticks: u64, chunk_bytes: u64, foxglove: Option<u64>) {
    let options = RecorderOptions {
        chunk_bytes,
        flush_every: Duration::from_secs(60),
        foxglove_image_every: foxglove,
        ..RecorderOptions::default()
    };
    let recorder = Recorder::create(path, options).unwrap();
    let sink = recorder.sink();
    for k in 0..ticks {
        sink.put_raw(key("advswarm/lab/clock"), bytes(), ZBytes::from(clock(k)), 1_000 + k);
        sink.put_raw(key("advswarm/lab/r2/state"), bytes(), ZBytes::from(state(k)), 1_001 + k);
    }
    let text = Encoding::TEXT_PLAIN;
    sink.put_raw(key("somebody/else"), text, ZBytes::from(b"hello".to_vec()), 5_000_000);
    drop(sink);
    let stats = recorder.finish().unwrap();
    assert_eq!(stats.messages, 2 * ticks + 1);
    // Per state: the scene's estimate and the observability series (a scene's graph needs a
    // topology first).
    assert_eq!(stats.foxglove_messages, if foxglove.is_some() { 2 * ticks } else { 0 });
    assert_eq!(stats.channels["advswarm/lab/clock"], ticks);
    assert_eq!(stats.undecodable, 1, "the foreign key's payload");
}

#[test]
fn what_is_recorded_reads_back_in_order_with_receive_and_header_times() {
    let dir = tempfile::TempDir::new().unwrap();
    let path = dir.path().join("a.mcap");
    record(&path, 50, 4 << 20);
    let mut reading = Reading::open(&path).unwrap();
    let all: Vec<_> = reading.by_ref().collect();
    assert_eq!(reading.ended_early, None);
    assert_eq!(all.len(), 101);
    for k in 0..50u64 {
        let (c, s) = (&all[2 * k as usize], &all[2 * k as usize + 1]);
        assert_eq!((c.key.as_str(), c.encoding.as_str()), ("advswarm/lab/clock", "cbor"));
        assert_eq!(c.data, clock(k), "the payload verbatim");
        assert_eq!((c.log_time, c.publish_time), (1_000 + k, k * 35_000_000));
        assert_eq!(s.key, "advswarm/lab/r2/state");
        assert_eq!(s.data, state(k));
    }
    let foreign = &all[100];
    assert_eq!((foreign.key.as_str(), foreign.encoding.as_str()), ("somebody/else", "text/plain"));
    assert_eq!(foreign.publish_time, 5_000_000, "no header: the receive time");
    // The schemas: one per message type, the type's rule first.
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a finished file has a summary");
    let mut names: Vec<_> = summary.schemas.values().map(|s| s.name.clone()).collect();
    names.sort();
    assert_eq!(names, ["advswarm.Clock", "advswarm.State"]);
    for s in summary.schemas.values() {
        assert_eq!(s.encoding, "cddl");
        let text = std::str::from_utf8(&s.data).unwrap();
        let rule = if s.name.ends_with("Clock") { "clock" } else { "state" };
        assert!(text.contains(&format!("\nroot = {rule}\n")), "{}", &text[..200]);
    }
    assert_eq!(summary.channels.len(), 3);
}

#[test]
fn a_file_cut_anywhere_reads_up_to_its_last_complete_chunk() {
    let dir = tempfile::TempDir::new().unwrap();
    let path = dir.path().join("a.mcap");
    // Small chunks: a few dozen messages each.
    let (whole, full) = recorded(&path, 400, 4096);
    let cut = dir.path().join("cut.mcap");
    let mut last = 0;
    // Cut inside the data section (after it come the summary and the footer).
    let data_end = mcap::read::footer(&whole).unwrap().summary_start as f64;
    for fraction in [0.4, 0.6, 0.8, 0.95] {
        let n = (data_end * fraction) as usize;
        std::fs::write(&cut, &whole[..n]).unwrap();
        let mut reading = Reading::open(&cut).unwrap();
        let got: Vec<_> = reading.by_ref().collect();
        assert!(reading.ended_early.is_some(), "cut at {fraction}: the reader says it ended early");
        assert!(
            got.len() > last,
            "cut at {fraction}: more of the file, more messages ({})",
            got.len()
        );
        assert!(
            got.len() < full.len(),
            "cut at {fraction} of {} bytes: {} of {}",
            whole.len(),
            got.len(),
            full.len()
        );
        assert_prefix(&got, &full, &format!("cut at {fraction}"));
        last = got.len();
    }
}

#[test]
fn foxglove_channels_sit_beside_the_verbatim_ones() {
    let dir = tempfile::TempDir::new().unwrap();
    let path = dir.path().join("f.mcap");
    record_with(&path, 20, 4 << 20, Some(10));
    let all: Vec<_> = Reading::open(&path).unwrap().collect();
    let on = |key: &str| all.iter().filter(|m| m.key == key).count();
    assert_eq!((on("advswarm/lab/r2/state"), on("/scene"), on("/r2/observability")), (20, 20, 20));
    let series = all.iter().find(|m| m.key == "/r2/observability").unwrap();
    assert_eq!(series.encoding, "json");
    let v: serde_json::Value = serde_json::from_slice(&series.data).unwrap();
    assert_eq!((v["obs_ratio"].as_f64(), v["stamp_ns"].as_u64()), (Some(1.0), Some(0)));
}

#[test]
fn a_damaged_file_reads_up_to_the_damage_and_never_panics() {
    let dir = tempfile::TempDir::new().unwrap();
    let path = dir.path().join("a.mcap");
    let (whole, full) = recorded(&path, 200, 4096);
    let damaged = dir.path().join("damaged.mcap");
    // A byte flipped at 300 places spread over the whole file (seeded, so the same each run):
    // in record headers, lengths, chunk payloads, CRCs, the summary, the footer. A chunk's CRC
    // is checked before its messages come out, and a chunk skipped whole (its opcode damaged)
    // leaves a gap in the channels' sequence numbers: whatever is read is a prefix. (The last
    // chunk skipped whole leaves no gap behind it: that one loss goes unsaid.)
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    for _ in 0..300 {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let at = (state % whole.len() as u64) as usize;
        let mut bytes = whole.clone();
        bytes[at] ^= 1 << (state >> 61);
        std::fs::write(&damaged, &bytes).unwrap();
        let Ok(reading) = Reading::open(&damaged) else { continue };
        let got: Vec<_> = reading.collect();
        assert!(got.len() <= full.len(), "byte {at}: {} messages of {}", got.len(), full.len());
        assert_prefix(&got, &full, &format!("byte {at}"));
    }
}

#[test]
fn a_file_that_is_not_mcap_is_refused_by_name() {
    let dir = tempfile::TempDir::new().unwrap();
    for (name, bytes) in [("empty.mcap", &b""[..]), ("text.mcap", b"advswarm/lab/clock 1 2 3\n")] {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let err = format!("{:#}", Reading::open(&path).err().expect("refused"));
        assert!(err.contains(name) && err.contains("not an MCAP file"), "{err}");
    }
}

#[test]
fn until_stop_follows_the_run_heard_first() {
    let mut watch = super::StopTick::default();
    let clock_of = |run: u64, k: u64, stop: bool| {
        let swarm = SwarmName::new("lab").unwrap();
        encode(&Clock {
            header: Header::new(swarm, RobotId::new("r1").unwrap(), k, k).in_run(run),
            tick: k,
            t_s: 0.0,
            dt_s: 0.035,
            mode: ClockMode::Lockstep,
            stop,
            topology_tick: None,
        })
    };
    assert!(!watch.heard(&clock_of(7, 0, false)));
    assert!(!watch.heard(&clock_of(9, 5, true)), "another run's stop");
    assert!(!watch.heard(b"garbage"));
    assert!(watch.heard(&clock_of(7, 6, true)));
}
