//! The fuzz targets `tello_state`, `tello_reply`, `tello_command` and `annexb` on stable: their
//! entries (the same code libFuzzer runs, `tests/fuzz_targets/`) over the committed corpus and
//! every input that once failed (`tests/fixtures/fuzz/<target>/`). See BENCHMARKS.md,
//! "Fuzzing".

#[path = "../../fuzz/regressions.rs"]
mod regressions;

#[cfg(feature = "video")]
#[path = "fuzz_targets/annexb.rs"]
mod annexb;
#[path = "fuzz_targets/tello_command.rs"]
mod tello_command;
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

#[test]
fn tello_command_never_panics_on_its_corpus() {
    regressions::check(env!("CARGO_MANIFEST_DIR"), "tello_command", tello_command::run);
}

#[cfg(feature = "video")]
#[test]
fn annexb_never_panics_on_its_corpus() {
    regressions::check(env!("CARGO_MANIFEST_DIR"), "annexb", annexb::run);
}
