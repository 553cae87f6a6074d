//! Fuzz entry `protocol_decode` (fuzz/fuzz_targets/protocol_decode.rs runs it under libFuzzer,
//! tests/fuzz_regressions.rs over the corpus on stable): the input is one payload as a Zenoh
//! sample brings it, decoded as every message type and as a bare header.
//!
//! Beyond "never panics", for every type it decodes as: our encoding of the value decodes again
//! (strict path) to a value with the same encoding, and `decode_header` accepts the payload with
//! the same header, since the nodes drop by header before decoding whole.

use advswarm_protocol::*;

/// Decodes `data` as `M`; on success checks the round trip and the header.
fn check<M: Message>(data: &[u8]) {
    let Ok(msg) = decode::<M>(data) else { return };
    let bytes = encode(&msg);
    let again = match decode::<M>(&bytes) {
        Ok(m) => m,
        Err(e) => panic!("{:?}: our encoding of a decoded message fails: {e}", M::TOPIC),
    };
    assert_eq!(encode(&again), bytes, "{:?}: encoding not stable", M::TOPIC);
    match decode_header(data) {
        Ok(h) => assert_eq!(&h, msg.header(), "{:?}: decode_header disagrees", M::TOPIC),
        Err(e) => panic!("{:?} decodes but its header does not: {e}", M::TOPIC),
    }
    // The key of a decoded message is always a valid key.
    let key = msg.key();
    assert_eq!(Key::parse(&key.to_string()).as_ref(), Ok(&key));
}

/// The entry: never panics, whatever `data` is.
pub fn run(data: &[u8]) {
    let _ = decode_header(data);
    check::<CameraFrame>(data);
    check::<Detections>(data);
    check::<Vio>(data);
    check::<State>(data);
    check::<Command>(data);
    check::<Truth>(data);
    check::<Telemetry>(data);
    check::<Clock>(data);
    check::<Topology>(data);
    check::<AttackLog>(data);
}
