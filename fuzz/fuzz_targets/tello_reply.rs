//! Fuzz target `tello_reply`: Tello reply datagrams through advswarm_tello::Reply::parse.
//! The body is the entry `tello/tests/fuzz_targets/tello_reply.rs`, which the stable
//! `tests/fuzz_regressions.rs` beside it runs over this target's corpus.
#![no_main]

#[path = "../../tello/tests/fuzz_targets/tello_reply.rs"]
mod entry;

libfuzzer_sys::fuzz_target!(|data: &[u8]| entry::run(data));
