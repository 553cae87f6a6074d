//! Fuzz entry `replay_line` (fuzz/fuzz_targets/replay_line.rs runs it under libFuzzer,
//! tests/fuzz_regressions.rs over the corpus on stable): the input is a trace file for
//! `advswarm replay`, each line read as src/replay.rs reads it (serde_json through
//! serde_path_to_error into `advswarm_agent::trace::TraceLine`, nothing after the object, the
//! rotation check) and stepped through the paper's estimator.
//!
//! Beyond "never panics", the estimator's promise: whatever the lines, its state stays finite.

use advswarm_agent::estimator::{Estimator, EstimatorConfig};
use advswarm_agent::trace::{TraceLine, rotation};

/// One line as `replay::parse_line` reads it; its error text is built as there, for the cost.
fn parse_line(text: &str) -> Option<TraceLine> {
    let mut de = serde_json::Deserializer::from_str(text);
    match serde_path_to_error::deserialize::<_, TraceLine>(&mut de) {
        Ok(line) => de.end().is_ok().then_some(line),
        Err(e) => {
            let _ = (e.path().to_string(), e.into_inner().to_string());
            None
        }
    }
}

/// The entry: never panics, whatever `data` is.
pub fn run(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(mut estimator) = Estimator::new(&EstimatorConfig::default()) else {
        panic!("the default estimator configuration is valid")
    };
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let Some(line) = parse_line(line) else { continue };
        let Ok(r_wc) = rotation(&line.r_wc) else { continue };
        let Ok(out) = estimator.step(&line.step_input(r_wc)) else { continue };
        let finite = out.state.x.iter().chain(out.state.p.iter()).all(|v| v.is_finite());
        assert!(finite, "step {} left a non-finite state: {:?}", out.k, out.state);
    }
}
