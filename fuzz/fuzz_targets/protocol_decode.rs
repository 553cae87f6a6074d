//! Fuzz target `protocol_decode`: every protocol message, and the header alone, through
//! advswarm_protocol::decode (strict and lenient CBOR paths). The body is the entry
//! `protocol/tests/fuzz_targets/protocol_decode.rs`, which the stable `tests/fuzz_regressions.rs`
//! beside it runs over this target's corpus.
#![no_main]

#[path = "../../protocol/tests/fuzz_targets/protocol_decode.rs"]
mod entry;

libfuzzer_sys::fuzz_target!(|data: &[u8]| entry::run(data));
