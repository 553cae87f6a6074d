//! The fuzz targets `protocol_decode` and `protocol_key` on stable: their entries (the same code
//! libFuzzer runs, `tests/fuzz_targets/`) over the committed corpus and every input that once
//! failed (`tests/fixtures/fuzz/<target>/`). See BENCHMARKS.md, "Fuzzing".

#[path = "../../fuzz/regressions.rs"]
mod regressions;

#[path = "fuzz_targets/protocol_decode.rs"]
mod protocol_decode;
#[path = "fuzz_targets/protocol_key.rs"]
mod protocol_key;

#[test]
fn protocol_decode_never_panics_on_its_corpus() {
    regressions::check(env!("CARGO_MANIFEST_DIR"), "protocol_decode", protocol_decode::run);
}

#[test]
fn protocol_key_never_panics_on_its_corpus() {
    regressions::check(env!("CARGO_MANIFEST_DIR"), "protocol_key", protocol_key::run);
}
