//! Fuzz target `tello_state`: Tello state datagrams through
//! advswarm_agent::tello::TelloState::parse. The body is the entry
//! `agent/tests/fuzz_targets/tello_state.rs`, which the stable `tests/fuzz_regressions.rs` beside
//! it runs over this target's corpus.
#![no_main]

#[path = "../../agent/tests/fuzz_targets/tello_state.rs"]
mod entry;

libfuzzer_sys::fuzz_target!(|data: &[u8]| entry::run(data));
