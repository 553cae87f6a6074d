//! The fuzz target `config` on stable: its entry (the same code libFuzzer runs,
//! `experiment/tests/fuzz_targets/config.rs`) over the committed corpus and every input that once failed
//! (`tests/fixtures/fuzz/config/`). See BENCHMARKS.md, "Fuzzing".

#[path = "../../fuzz/regressions.rs"]
mod regressions;

#[path = "fuzz_targets/config.rs"]
mod config;

#[test]
fn config_never_panics_on_its_corpus() {
    regressions::check(env!("CARGO_MANIFEST_DIR"), "config", config::run);
}
