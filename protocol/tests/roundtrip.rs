//! encode → decode is the identity, for every message type (proptest), and non-finite floats
//! survive bit for bit.

mod common;

use advswarm_protocol::*;
use common::*;
use proptest::prelude::*;

/// Encodes, decodes, and checks equality; also checks `encode_into` gives the same bytes.
fn roundtrip<M: Message + PartialEq + std::fmt::Debug>(msg: &M) -> Result<(), TestCaseError> {
    let bytes = encode(msg);
    let back: M = decode(&bytes).map_err(|e| TestCaseError::fail(format!("{e}")))?;
    prop_assert_eq!(&back, msg);
    let mut buf = vec![1, 2, 3];
    encode_into(msg, &mut buf);
    prop_assert_eq!(&buf, &bytes);
    let header = decode_header(&bytes).map_err(|e| TestCaseError::fail(format!("{e}")))?;
    prop_assert_eq!(header, msg.header().clone());
    Ok(())
}

proptest! {
    #[test] fn camera_roundtrip(m in camera()) { roundtrip(&m)?; }
    #[test] fn detections_roundtrip(m in detections()) { roundtrip(&m)?; }
    #[test] fn vio_roundtrip(m in vio()) { roundtrip(&m)?; }
    #[test] fn state_roundtrip(m in state()) { roundtrip(&m)?; }
    #[test] fn command_roundtrip(m in command()) { roundtrip(&m)?; }
    #[test] fn truth_roundtrip(m in truth()) { roundtrip(&m)?; }
    #[test] fn telemetry_roundtrip(m in telemetry()) { roundtrip(&m)?; }
    #[test] fn clock_roundtrip(m in clock()) { roundtrip(&m)?; }
    #[test] fn topology_roundtrip(m in topology()) { roundtrip(&m)?; }
    #[test] fn attack_roundtrip(m in attack()) { roundtrip(&m)?; }
    #[test] fn alarm_roundtrip(m in alarm()) { roundtrip(&m)?; }

    /// decode_shared is decode, and a frame's pixels come out as a slice of the payload's own
    /// buffer (no copy); decode's are a buffer of their own.
    #[test]
    fn camera_decodes_shared(m in camera()) {
        let bytes = bytes::Bytes::from(encode(&m));
        let shared: CameraFrame = decode_shared(&bytes).map_err(|e| TestCaseError::fail(format!("{e}")))?;
        prop_assert_eq!(&shared, &m);
        let copied: CameraFrame = decode(&bytes).unwrap();
        let range = bytes.as_ptr_range();
        if let (Some(s), Some(c)) = (&shared.image, &copied.image)
            && !s.data.is_empty()
        {
            prop_assert!(range.contains(&s.data.as_ptr()), "shared pixels outside the payload");
            prop_assert!(!range.contains(&c.data.as_ptr()), "decode's pixels inside the payload");
        }
    }

    /// Any f64 bit pattern, NaNs with any payload included, survives our own encoder bit for bit.
    #[test]
    fn any_float_bits_survive(bits in any::<[u64; 6]>()) {
        let f: Vec<f64> = bits.iter().map(|b| f64::from_bits(*b)).collect();
        let mut m = sample_detections();
        m.boxes = vec![Detection { class: 81, conf: f[0], xywh: [f[1], f[2], f[3], f[4]] }];
        let back: Detections = decode(&encode(&m)).unwrap();
        let b = back.boxes[0];
        prop_assert_eq!(b.conf.to_bits(), bits[0]);
        for i in 0..4 {
            prop_assert_eq!(b.xywh[i].to_bits(), bits[i + 1]);
        }
        let mut s = sample_state();
        s.covariance.0[17] = f[5];
        s.obs_ratio = f[5];
        let back: State = decode(&encode(&s)).unwrap();
        prop_assert_eq!(back.covariance.0[17].to_bits(), bits[5]);
        prop_assert_eq!(back.obs_ratio.to_bits(), bits[5]);
    }
}

/// The values the estimator must reject travel unchanged: NaN, ±inf, -0.0, negative sizes.
#[test]
fn non_finite_and_negative_values_survive() {
    let specials = [
        f64::NAN,
        -f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        -0.0,
        -5.0,
        f64::MIN_POSITIVE / 2.0,
    ];
    let mut m = sample_detections();
    m.boxes = specials
        .iter()
        .map(|&v| Detection { class: 81, conf: v, xywh: [v, -v, -1.0, v] })
        .collect();
    let back: Detections = decode(&encode(&m)).unwrap();
    assert_eq!(back.boxes.len(), specials.len());
    for (got, want) in back.boxes.iter().zip(&m.boxes) {
        assert_eq!(got.conf.to_bits(), want.conf.to_bits());
        for i in 0..4 {
            assert_eq!(got.xywh[i].to_bits(), want.xywh[i].to_bits());
        }
    }
    let mut t = sample_telemetry();
    t.nis = Some(f64::NAN);
    t.p_norm2 = f64::INFINITY;
    let back: Telemetry = decode(&encode(&t)).unwrap();
    assert!(back.nis.unwrap().is_nan());
    assert_eq!(back.p_norm2, f64::INFINITY);
}

/// Our encoder always writes doubles: every float is 0xfb + 8 bytes (no shrinking).
#[test]
fn floats_are_always_doubles() {
    let m = sample_vio();
    let bytes = encode(&m);
    // velocity [0.1, -0.2, 0.0]: 0x83 then three doubles.
    let mut want = vec![0x83, 0xfb];
    want.extend(0.1f64.to_be_bytes());
    want.push(0xfb);
    want.extend((-0.2f64).to_be_bytes());
    want.push(0xfb);
    want.extend(0.0f64.to_be_bytes());
    assert!(bytes.windows(want.len()).any(|w| w == want.as_slice()), "{}", hex(&bytes));
}

/// Every message type's key comes from its header (and the target for attack logs).
#[test]
fn message_keys() {
    assert_eq!(sample_camera().key().to_string(), "advswarm/lab/r1/camera");
    assert_eq!(sample_detections().key().to_string(), "advswarm/lab/r2/detections");
    assert_eq!(sample_vio().key().to_string(), "advswarm/lab/r1/vio");
    assert_eq!(sample_state().key().to_string(), "advswarm/lab/r2/state");
    assert_eq!(sample_command().key().to_string(), "advswarm/lab/r1/cmd");
    assert_eq!(sample_truth().key().to_string(), "advswarm/lab/r1/truth");
    assert_eq!(sample_telemetry().key().to_string(), "advswarm/lab/r2/telemetry");
    assert_eq!(sample_clock().key().to_string(), "advswarm/lab/clock");
    assert_eq!(sample_topology().key().to_string(), "advswarm/lab/topology");
    assert_eq!(sample_attack().key().to_string(), "advswarm/lab/attack/r2/log");
    assert_eq!(sample_alarm().key().to_string(), "advswarm/lab/r1/alarm");
    assert_eq!(Key::of::<State>(swarm(), rid("r9")).to_string(), "advswarm/lab/r9/state");
    assert_eq!(Key::of::<Clock>(swarm(), rid("r9")).to_string(), "advswarm/lab/clock");
}
