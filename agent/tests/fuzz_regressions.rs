//! The fuzz target `replay_line` on stable: its entry (the same code libFuzzer runs,
//! `tests/fuzz_targets/`) over the committed corpus and every input that once failed
//! (`tests/fixtures/fuzz/<target>/`). See BENCHMARKS.md, "Fuzzing".

#[path = "../../fuzz/regressions.rs"]
mod regressions;

#[path = "fuzz_targets/replay_line.rs"]
mod replay_line;

#[test]
fn replay_line_never_panics_on_its_corpus() {
    regressions::check(env!("CARGO_MANIFEST_DIR"), "replay_line", replay_line::run);
}
