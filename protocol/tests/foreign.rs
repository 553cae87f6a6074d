//! Bytes from other encoders decode: (a) ciborium at test time, which writes every float in
//! the smallest lossless width; (b) Python cbor2 with `canonical=True` (shrunk floats, sorted
//! keys), from the committed fixtures written by `tests/fixtures/make_cbor2_fixtures.py`.

mod common;

use std::path::PathBuf;

use advswarm_protocol::*;
use common::*;
use proptest::prelude::*;

fn ciborium_bytes<T: serde::Serialize>(v: &T) -> Vec<u8> {
    let mut out = Vec::new();
    ciborium::ser::into_writer(v, &mut out).unwrap();
    out
}

/// ciborium's bytes decode to the same message.
fn via_ciborium<M: Message + PartialEq + std::fmt::Debug>(msg: &M) -> Result<(), TestCaseError> {
    let bytes = ciborium_bytes(msg);
    let back: M =
        decode(&bytes).map_err(|e| TestCaseError::fail(format!("{e}: {}", hex(&bytes))))?;
    prop_assert_eq!(&back, msg);
    Ok(())
}

proptest! {
    #[test] fn ciborium_camera(m in camera()) { via_ciborium(&m)?; }
    #[test] fn ciborium_detections(m in detections()) { via_ciborium(&m)?; }
    #[test] fn ciborium_vio(m in vio()) { via_ciborium(&m)?; }
    #[test] fn ciborium_state(m in state()) { via_ciborium(&m)?; }
    #[test] fn ciborium_command(m in command()) { via_ciborium(&m)?; }
    #[test] fn ciborium_truth(m in truth()) { via_ciborium(&m)?; }
    #[test] fn ciborium_telemetry(m in telemetry()) { via_ciborium(&m)?; }
    #[test] fn ciborium_clock(m in clock()) { via_ciborium(&m)?; }
    #[test] fn ciborium_topology(m in topology()) { via_ciborium(&m)?; }
    #[test] fn ciborium_attack(m in attack()) { via_ciborium(&m)?; }
}

/// The ciborium path really is the slow one: cbor4ii alone refuses its shrunk floats.
#[test]
fn ciborium_shrinks_and_cbor4ii_alone_refuses() {
    let m = sample_vio();
    let bytes = ciborium_bytes(&m);
    assert!(bytes.contains(&0xf9), "expected a half float in {}", hex(&bytes));
    assert!(cbor4ii::serde::from_slice::<Vio>(&bytes).is_err());
    assert_eq!(decode::<Vio>(&bytes).unwrap(), m);
}

fn fixture(name: &str) -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(format!("{name}.cbor"));
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Decodes a cbor2 fixture and checks it equals `want`; unless `all_doubles` (no float of the
/// message shrinks), also checks that it did need the lenient path.
fn cbor2_case<M: Message + PartialEq + std::fmt::Debug>(name: &str, want: M, all_doubles: bool) {
    let bytes = fixture(name);
    assert_eq!(
        cbor4ii::serde::from_slice::<M>(&bytes).is_ok(),
        all_doubles,
        "{name}: strict cbor4ii should refuse exactly the fixtures with shrunk floats"
    );
    let got: M = decode(&bytes).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(got, want, "{name}");
}

#[test]
fn cbor2_camera() {
    cbor2_case("camera", sample_camera(), false);
}
#[test]
fn cbor2_detections() {
    cbor2_case("detections", sample_detections(), false);
}
#[test]
fn cbor2_vio() {
    cbor2_case("vio", sample_vio(), false);
}
#[test]
fn cbor2_state() {
    cbor2_case("state", sample_state(), false);
}
#[test]
fn cbor2_command() {
    cbor2_case("command", sample_command(), false);
}
#[test]
fn cbor2_truth() {
    cbor2_case("truth", sample_truth(), false);
}
#[test]
fn cbor2_telemetry() {
    cbor2_case("telemetry", sample_telemetry(), false);
}
#[test]
fn cbor2_clock() {
    cbor2_case("clock", sample_clock(), true);
}
#[test]
fn cbor2_topology() {
    cbor2_case("topology", sample_topology(), false);
}
#[test]
fn cbor2_attack_log() {
    cbor2_case("attack_log", sample_attack(), false);
}

/// NaN, ±inf, -0.0, integers in float fields (1, 320, -2), a single (1e10), the largest half
/// (65504), and an unknown field that must be ignored.
#[test]
fn cbor2_special_values() {
    let d: Detections = decode(&fixture("detections_special")).unwrap();
    assert_eq!(d.header, header("r2"));
    let [a, b] = d.boxes.as_slice() else { panic!("want 2 boxes, got {:?}", d.boxes) };
    assert!(a.conf.is_nan());
    assert_eq!(a.xywh[0], f64::INFINITY);
    assert_eq!(a.xywh[1], f64::NEG_INFINITY);
    assert_eq!(a.xywh[2].to_bits(), (-0.0f64).to_bits());
    assert_eq!(a.xywh[3], -5.0);
    assert_eq!(b.conf, 1.0);
    assert_eq!(b.xywh, [320.0, -2.0, 1e10, 65504.0]);
}

/// An omitted optional field decodes as `None`.
#[test]
fn cbor2_missing_option_is_none() {
    let v: Vio = decode(&fixture("vio_no_var")).unwrap();
    assert_eq!(v.velocity_var, None);
    assert_eq!(v.velocity, [0.1, -0.2, 0.0]);
}

/// Another schema version is refused as such, although its other fields are not ours.
#[test]
fn cbor2_other_schema() {
    assert_eq!(
        decode::<State>(&fixture("state_schema2")),
        Err(DecodeError::SchemaMismatch { found: 2, expected: 1 })
    );
    assert_eq!(
        decode_header(&fixture("state_schema2")),
        Err(DecodeError::SchemaMismatch { found: 2, expected: 1 })
    );
}

/// cbor2's default mode writes doubles, but NaN and inf as halves anyway.
#[test]
fn cbor2_default_mode() {
    let d: Detections = decode(&fixture("detections_default_mode")).unwrap();
    let b = d.boxes[0];
    assert!(b.conf.is_nan());
    assert_eq!(b.xywh[..2], [0.5, 1.0]);
    assert_eq!(b.xywh[2], f64::INFINITY);
}
