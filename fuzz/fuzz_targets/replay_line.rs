//! Fuzz target `replay_line`: `advswarm replay` trace lines (JSON) through advswarm_agent::trace
//! and the estimator. The body is the entry `agent/tests/fuzz_targets/replay_line.rs`, which the
//! stable `tests/fuzz_regressions.rs` beside it runs over this target's corpus.
#![no_main]

#[path = "../../agent/tests/fuzz_targets/replay_line.rs"]
mod entry;

libfuzzer_sys::fuzz_target!(|data: &[u8]| entry::run(data));
