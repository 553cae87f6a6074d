//! Fuzz target `tello_command`: SDK command datagrams through the virtual Tello
//! (advswarm_tello::virtual_drone) and the agent's Command parser. The body is the entry
//! `tello/tests/fuzz_targets/tello_command.rs`, which the stable `tests/fuzz_regressions.rs` beside
//! it runs over this target's corpus.
#![no_main]

#[path = "../../tello/tests/fuzz_targets/tello_command.rs"]
mod entry;

libfuzzer_sys::fuzz_target!(|data: &[u8]| entry::run(data));
