//! Fuzz target `annexb`: an H.264 Annex-B stream cut into datagrams through
//! advswarm_agent::tello::video::AnnexBAssembler. The body is the entry
//! `agent/tests/fuzz_targets/annexb.rs`, which the stable `tests/fuzz_regressions.rs` beside it
//! runs over this target's corpus.
#![no_main]

#[path = "../../agent/tests/fuzz_targets/annexb.rs"]
mod entry;

libfuzzer_sys::fuzz_target!(|data: &[u8]| entry::run(data));
