//! Bad payloads give the right `DecodeError` and never panic.

mod common;

use advswarm_protocol::*;
use common::*;
use proptest::prelude::*;

/// Re-encodes a message through a generic CBOR value so a test can tamper with single fields.
fn tamper<M: Message>(
    msg: &M,
    f: impl FnOnce(&mut Vec<(ciborium::Value, ciborium::Value)>),
) -> Vec<u8> {
    let bytes = encode(msg);
    let mut v: ciborium::Value = ciborium::de::from_reader(bytes.as_slice()).unwrap();
    let ciborium::Value::Map(fields) = &mut v else { panic!("not a map") };
    f(fields);
    let mut out = Vec::new();
    ciborium::ser::into_writer(&v, &mut out).unwrap();
    out
}

/// The value of field `name` in a map.
fn field<'a>(
    fields: &'a mut [(ciborium::Value, ciborium::Value)],
    name: &str,
) -> &'a mut ciborium::Value {
    fields
        .iter_mut()
        .find(|(k, _)| k.as_text() == Some(name))
        .map(|(_, v)| v)
        .unwrap_or_else(|| panic!("no field {name}"))
}

fn header_field<'a>(
    fields: &'a mut [(ciborium::Value, ciborium::Value)],
    name: &str,
) -> &'a mut ciborium::Value {
    let ciborium::Value::Map(h) = field(fields, "header") else { panic!("header not a map") };
    let h: &'a mut Vec<_> = h;
    field(h, name)
}

fn is_invalid<T: std::fmt::Debug>(r: Result<T, DecodeError>, needle: &str) {
    match r {
        Err(DecodeError::InvalidField(msg)) => {
            assert!(msg.contains(needle), "{msg:?} lacks {needle:?}")
        }
        other => panic!("expected InvalidField({needle}), got {other:?}"),
    }
}

#[test]
fn every_truncation_is_truncated() {
    let bytes = encode(&sample_camera());
    for n in 0..bytes.len() {
        assert_eq!(decode::<CameraFrame>(&bytes[..n]), Err(DecodeError::Truncated), "prefix {n}");
    }
    let bytes = encode(&sample_state());
    for n in 0..bytes.len() {
        assert_eq!(decode::<State>(&bytes[..n]), Err(DecodeError::Truncated), "prefix {n}");
    }
}

#[test]
fn trailing_bytes_are_refused() {
    let mut bytes = encode(&sample_clock());
    bytes.extend([0x00, 0xff, 0x12]);
    assert_eq!(decode::<Clock>(&bytes), Err(DecodeError::TrailingBytes { count: 3 }));
    // Also on the lenient path (shrunk floats from ciborium).
    let mut bytes = Vec::new();
    ciborium::ser::into_writer(&sample_vio(), &mut bytes).unwrap();
    bytes.push(0xf6);
    assert_eq!(decode::<Vio>(&bytes), Err(DecodeError::TrailingBytes { count: 1 }));
    // Two messages back to back.
    let mut two = encode(&sample_clock());
    let n = two.len();
    two.extend(encode(&sample_clock()));
    assert_eq!(decode::<Clock>(&two), Err(DecodeError::TrailingBytes { count: n }));
}

#[test]
fn malformed_cbor() {
    // A reserved initial byte (major 7, info 28).
    assert!(matches!(decode::<Clock>(&[0xfc]), Err(DecodeError::Malformed(_))));
    // A text string where the message map should be.
    assert!(matches!(decode::<Clock>(&[0x61, b'a']), Err(DecodeError::Malformed(_))));
    // Invalid UTF-8 in a key.
    assert!(matches!(decode::<Clock>(&[0xa1, 0x61, 0xff, 0x00]), Err(DecodeError::Malformed(_))));
    // A float field holding a string is refused on both paths.
    let bytes = tamper(&sample_clock(), |f| *field(f, "t_s") = ciborium::Value::Text("0.8".into()));
    assert!(decode::<Clock>(&bytes).is_err());
}

#[test]
fn wrong_schema_version() {
    let mut clock = sample_clock();
    clock.header.schema = 2;
    let bytes = encode(&clock);
    assert_eq!(decode::<Clock>(&bytes), Err(DecodeError::SchemaMismatch { found: 2, expected: 1 }));
    assert_eq!(decode_header(&bytes), Err(DecodeError::SchemaMismatch { found: 2, expected: 1 }));
    // A version-0 message whose body is not ours at all: still a schema mismatch.
    let bytes = tamper(&sample_state(), |f| {
        *header_field(f, "schema") = ciborium::Value::Integer(0.into());
        f.retain(|(k, _)| k.as_text() == Some("header"));
    });
    assert_eq!(decode::<State>(&bytes), Err(DecodeError::SchemaMismatch { found: 0, expected: 1 }));
}

#[test]
fn bad_robot_id_and_swarm() {
    for bad in ["", "clock", "a/b", "r*", "x".repeat(33).as_str(), "ünï"] {
        let bytes = tamper(&sample_state(), |f| {
            *header_field(f, "robot") = ciborium::Value::Text(bad.into())
        });
        is_invalid(decode::<State>(&bytes), "RobotId");
    }
    let bytes = tamper(&sample_state(), |f| {
        *header_field(f, "swarm") = ciborium::Value::Text("a b".into())
    });
    is_invalid(decode::<State>(&bytes), "SwarmName");
    let bytes = tamper(&sample_topology(), |f| {
        *field(f, "robots") = ciborium::Value::Array(vec!["r1".into(), "topology".into()])
    });
    is_invalid(decode::<Topology>(&bytes), "RobotId");
    let bytes =
        tamper(&sample_attack(), |f| *field(f, "target") = ciborium::Value::Text("attack".into()));
    is_invalid(decode::<AttackLog>(&bytes), "RobotId");
}

#[test]
fn wrong_covariance_length() {
    for n in [0usize, 35, 37, 72] {
        let bytes = tamper(&sample_state(), |f| {
            *field(f, "covariance") = ciborium::Value::Array(vec![ciborium::Value::Float(0.5); n])
        });
        is_invalid(decode::<State>(&bytes), &format!("invalid length {n}"));
    }
}

#[test]
fn wrong_adjacency_length_or_duplicates() {
    for n in [0usize, 3, 5, 9] {
        let bytes = tamper(&sample_topology(), |f| {
            *field(f, "adjacency") = ciborium::Value::Array(vec![ciborium::Value::Float(1.0); n])
        });
        is_invalid(decode::<Topology>(&bytes), &format!("adjacency has {n} entries"));
    }
    let bytes = tamper(&sample_topology(), |f| {
        *field(f, "robots") = ciborium::Value::Array(vec!["r1".into(), "r1".into()])
    });
    is_invalid(decode::<Topology>(&bytes), "listed twice");
    assert!(matches!(
        Topology::new(header("sim"), vec![rid("a")], vec![]),
        Err(TopologyError::AdjacencyLength { n: 1, found: 0, expected: 1 })
    ));
}

#[test]
fn wrong_fixed_array_length_missing_field_unknown_variant() {
    let bytes = tamper(&sample_vio(), |f| {
        *field(f, "velocity") = ciborium::Value::Array(vec![ciborium::Value::Float(0.5); 2])
    });
    is_invalid(decode::<Vio>(&bytes), "length");
    let bytes = tamper(&sample_vio(), |f| f.retain(|(k, _)| k.as_text() != Some("attitude")));
    is_invalid(decode::<Vio>(&bytes), "missing field `attitude`");
    let bytes =
        tamper(&sample_clock(), |f| *field(f, "mode") = ciborium::Value::Text("warp".into()));
    is_invalid(decode::<Clock>(&bytes), "unknown variant");
    // rc out of i8 range.
    let bytes = tamper(&sample_command(), |f| {
        *field(f, "rc") = ciborium::Value::Array(vec![200.into(), 0.into(), 0.into(), 0.into()])
    });
    assert!(decode::<Command>(&bytes).is_err());
}

#[test]
fn unknown_fields_are_ignored() {
    let bytes = tamper(&sample_state(), |f| {
        f.push(("future".into(), ciborium::Value::Array(vec![1.5.into(), "x".into()])));
        if let ciborium::Value::Map(h) = field(f, "header") {
            h.push(("trace_id".into(), ciborium::Value::Bytes(vec![1, 2, 3])));
        }
    });
    assert_eq!(decode::<State>(&bytes).unwrap(), sample_state());
}

#[test]
fn a_message_is_not_another() {
    // A Clock payload is not a State: missing fields.
    assert!(matches!(decode::<State>(&encode(&sample_clock())), Err(DecodeError::InvalidField(_))));
}

proptest! {
    /// Random bytes never panic, for every type.
    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..256)) {
        let _ = decode::<CameraFrame>(&bytes);
        let _ = decode::<Detections>(&bytes);
        let _ = decode::<Vio>(&bytes);
        let _ = decode::<State>(&bytes);
        let _ = decode::<Command>(&bytes);
        let _ = decode::<Truth>(&bytes);
        let _ = decode::<Telemetry>(&bytes);
        let _ = decode::<Clock>(&bytes);
        let _ = decode::<Topology>(&bytes);
        let _ = decode::<AttackLog>(&bytes);
        let _ = decode_header(&bytes);
    }

    /// Corrupting bytes of a valid message never panics either (reaches deeper than random bytes).
    #[test]
    fn mutated_messages_never_panic(m in telemetry(), edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..6)) {
        let mut bytes = encode(&m);
        for (i, b) in edits {
            let i = i.index(bytes.len());
            bytes[i] = b;
        }
        let _ = decode::<Telemetry>(&bytes);
        let _ = decode_header(&bytes);
    }

    /// Deeply nested input hits the depth limit as an error, not a stack overflow.
    #[test]
    fn deep_nesting_is_an_error(depth in 200usize..100_000) {
        // In an unknown field, which is skipped: the skipping must be depth-limited too.
        let mut bytes = vec![0xa1, 0x66];
        bytes.extend(b"future");
        bytes.extend(std::iter::repeat_n(0x81u8, depth));
        bytes.push(0x00);
        prop_assert!(decode::<Clock>(&bytes).is_err());
    }
}
