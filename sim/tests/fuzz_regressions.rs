//! The fuzz target `tello_command` on stable: its entry (the same code libFuzzer runs,
//! `tests/fuzz_targets/`) over the committed corpus and every input that once failed
//! (`tests/fixtures/fuzz/tello_command/`). See BENCHMARKS.md, "Fuzzing (issue 14)".

#[path = "../../fuzz/regressions.rs"]
mod regressions;

#[path = "fuzz_targets/tello_command.rs"]
mod tello_command;

#[test]
fn tello_command_never_panics_on_its_corpus() {
    regressions::check(env!("CARGO_MANIFEST_DIR"), "tello_command", tello_command::run);
}
