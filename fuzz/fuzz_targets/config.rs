//! Fuzz target `config`: the experiment TOML's library sections and the replay config, parsed,
//! validated and built. The body is the entry `experiment/tests/fuzz_targets/config.rs`, which the stable
//! `tests/fuzz_regressions.rs` beside it runs over this target's corpus.
#![no_main]

#[path = "../../experiment/tests/fuzz_targets/config.rs"]
mod entry;

libfuzzer_sys::fuzz_target!(|data: &[u8]| entry::run(data));
