//! The fuzz targets `tello_state`, `tello_reply`, `annexb` and `replay_line` on stable: their
//! entries (the same code libFuzzer runs, `tests/fuzz_targets/`) over the committed corpus and
//! every input that once failed (`tests/fixtures/fuzz/<target>/`). See BENCHMARKS.md,
//! "Fuzzing (issue 14)".

#[path = "../../fuzz/regressions.rs"]
mod regressions;

#[cfg(feature = "video")]
#[path = "fuzz_targets/annexb.rs"]
mod annexb;
#[path = "fuzz_targets/replay_line.rs"]
mod replay_line;
#[path = "fuzz_targets/tello_reply.rs"]
mod tello_reply;
#[path = "fuzz_targets/tello_state.rs"]
mod tello_state;

#[test]
fn tello_state_never_panics_on_its_corpus() {
    regressions::check(env!("CARGO_MANIFEST_DIR"), "tello_state", tello_state::run);
}

#[test]
fn tello_reply_never_panics_on_its_corpus() {
    regressions::check(env!("CARGO_MANIFEST_DIR"), "tello_reply", tello_reply::run);
}

#[cfg(feature = "video")]
#[test]
fn annexb_never_panics_on_its_corpus() {
    regressions::check(env!("CARGO_MANIFEST_DIR"), "annexb", annexb::run);
}

#[test]
fn replay_line_never_panics_on_its_corpus() {
    regressions::check(env!("CARGO_MANIFEST_DIR"), "replay_line", replay_line::run);
}
