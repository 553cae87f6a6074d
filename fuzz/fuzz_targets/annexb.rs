//! Fuzz target `annexb`: an H.264 Annex-B stream cut into datagrams through
//! advswarm_tello::video::AnnexBAssembler. The body is the entry
//! `tello/tests/fuzz_targets/annexb.rs`, which the stable `tests/fuzz_regressions.rs` beside it
//! runs over this target's corpus.
#![no_main]

#[path = "../../tello/tests/fuzz_targets/annexb.rs"]
mod entry;

libfuzzer_sys::fuzz_target!(|data: &[u8]| entry::run(data));
