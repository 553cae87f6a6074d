//! Fuzz target `tello_state`: Tello state datagrams through
//! advswarm_tello::TelloState::parse. The body is the entry
//! `tello/tests/fuzz_targets/tello_state.rs`, which the stable `tests/fuzz_regressions.rs` beside
//! it runs over this target's corpus.
#![no_main]

#[path = "../../tello/tests/fuzz_targets/tello_state.rs"]
mod entry;

libfuzzer_sys::fuzz_target!(|data: &[u8]| entry::run(data));
