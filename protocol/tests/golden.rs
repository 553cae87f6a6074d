//! Golden bytes: a fixed instance of every message encodes to exactly the hex checked in under
//! `tests/golden/<name>.hex`, and those bytes decode back to the instance. The wire format
//! cannot drift silently: a change here is a schema change (bump `SCHEMA_VERSION`).
//!
//! The files were written once by the encoder (`ADVSWARM_BLESS=1 cargo test -p
//! advswarm-protocol --test golden` rewrites them; do that only for an intended change) and
//! `command.hex` was checked by hand against RFC 8949, see `command_bytes_by_hand` below.
//! Re-blessed once for the header's added `run` field (additive: older writers' messages still
//! decode, with run 0, as the cbor2 fixtures of tests/foreign.rs show; the schema is unchanged).

mod common;

use std::path::PathBuf;

use advswarm_protocol::*;
use common::*;

fn golden<M: Message + PartialEq + std::fmt::Debug>(name: &str, msg: &M) {
    let path =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden").join(format!("{name}.hex"));
    let bytes = encode(msg);
    if std::env::var_os("ADVSWARM_BLESS").is_some() {
        std::fs::write(&path, format!("{}\n", hex(&bytes))).unwrap();
    }
    let want = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(hex(&bytes), want.trim(), "wire format of {name} changed");
    let back: M = decode(&unhex(&want)).unwrap();
    assert_eq!(&back, msg);
}

#[test]
fn golden_camera() {
    golden("camera", &sample_camera());
}
#[test]
fn golden_detections() {
    golden("detections", &sample_detections());
}
#[test]
fn golden_vio() {
    golden("vio", &sample_vio());
}
#[test]
fn golden_state() {
    golden("state", &sample_state());
}
#[test]
fn golden_command() {
    golden("command", &sample_command());
}
#[test]
fn golden_truth() {
    golden("truth", &sample_truth());
}
#[test]
fn golden_telemetry() {
    golden("telemetry", &sample_telemetry());
}
#[test]
fn golden_clock() {
    golden("clock", &sample_clock());
}
#[test]
fn golden_topology() {
    golden("topology", &sample_topology());
}
#[test]
fn golden_attack() {
    golden("attack_log", &sample_attack());
}

#[test]
fn golden_alarm() {
    golden("alarm", &sample_alarm());
}

/// `command.hex`, built item by item from RFC 8949 (initial byte = major type << 5 | info).
#[test]
fn command_bytes_by_hand() {
    let mut b: Vec<u8> = Vec::new();
    let text = |b: &mut Vec<u8>, s: &str| {
        assert!(s.len() < 24);
        b.push(0x60 | s.len() as u8); // major 3 (text), length in the initial byte
        b.extend(s.as_bytes());
    };
    let double = |b: &mut Vec<u8>, v: f64| {
        b.push(0xfb); // major 7, info 27: IEEE 754 double follows
        b.extend(v.to_be_bytes());
    };
    b.push(0xa5); // major 5 (map), 5 pairs
    text(&mut b, "header");
    b.push(0xa6); // map, 6 pairs
    text(&mut b, "schema");
    b.push(0x01); // major 0, value 1
    text(&mut b, "swarm");
    text(&mut b, "lab");
    text(&mut b, "robot");
    text(&mut b, "r1");
    text(&mut b, "tick");
    b.push(0x18); // major 0, info 24: one-byte uint follows
    b.push(42);
    text(&mut b, "stamp_ns");
    b.push(0x1a); // major 0, info 26: four-byte uint follows
    b.extend(840_000_000u32.to_be_bytes());
    text(&mut b, "run");
    b.push(0x00); // 0: of no particular run
    text(&mut b, "tilt");
    b.push(0x82); // major 4 (array), 2 items
    double(&mut b, 0.05);
    double(&mut b, -0.025);
    text(&mut b, "vertical_speed");
    double(&mut b, 0.1);
    text(&mut b, "yaw_rate");
    double(&mut b, 0.0);
    text(&mut b, "rc");
    b.push(0x84); // array, 4 items: -12, 30, 0, -100
    b.push(0x2b); // major 1 (negative), -1 - 11 = -12
    b.push(0x18); // uint, one byte follows
    b.push(30);
    b.push(0x00); // 0
    b.push(0x38); // major 1, info 24: one byte follows, -1 - 99 = -100
    b.push(99);
    assert_eq!(hex(&b), hex(&encode(&sample_command())));
    let file = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/command.hex"),
    )
    .unwrap();
    assert_eq!(hex(&b), file.trim());
}

/// The header's run nonce travels and comes back; a header written before the field existed
/// (no `run` key) decodes as run 0.
#[test]
fn the_run_nonce_round_trips_and_defaults_to_zero() {
    let mut msg = sample_command();
    msg.header = msg.header.clone().in_run(0xDEAD_BEEF_0000_0001);
    let back: Command = decode(&encode(&msg)).unwrap();
    assert_eq!(back.header.run, 0xDEAD_BEEF_0000_0001);
    // The pre-run header: remove the "run": 0 pair from the golden bytes by hand.
    let golden = unhex(
        std::fs::read_to_string(
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/golden/command.hex"),
        )
        .unwrap()
        .trim(),
    );
    let pair = [&[0x63][..], b"run", &[0x00]].concat();
    let at = golden.windows(pair.len()).position(|w| w == pair).expect("the run pair");
    let mut old = golden.clone();
    old.drain(at..at + pair.len());
    let header_map = old.iter().position(|&b| b == 0xa6).expect("the 6-pair header map");
    old[header_map] = 0xa5;
    let back: Command = decode(&old).unwrap();
    assert_eq!(back, sample_command());
    assert_eq!(back.header.run, 0);
}
