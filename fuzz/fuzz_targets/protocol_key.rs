//! Fuzz target `protocol_key`: Zenoh key expressions through advswarm_protocol::Key::parse, and
//! names through RobotId/SwarmName. The body is the entry
//! `protocol/tests/fuzz_targets/protocol_key.rs`, which the stable `tests/fuzz_regressions.rs`
//! beside it runs over this target's corpus.
#![no_main]

#[path = "../../protocol/tests/fuzz_targets/protocol_key.rs"]
mod entry;

libfuzzer_sys::fuzz_target!(|data: &[u8]| entry::run(data));
