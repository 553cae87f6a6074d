//! The learned perception end to end: `advswarm run` with the simulator rendering each camera,
//! the agents running the shipped ONNX detector on the frames, and the attacker tampering with
//! pixels. Needs ONNX Runtime in .venv (scripts/test runs scripts/python-env first).

mod common;

use common::{DETECTOR, Run, exp01_detector_with, summary};
use serde_json::Value;
use std::sync::Mutex;

/// The runs of this file take both cores each: one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn stats(out: &std::path::Path, name: &str) -> Value {
    let path = out.join(format!("{name}.stats.json"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// Fraction of robot `r`'s frames in which its detector returned a landmark box.
fn landmark_frames(out: &std::path::Path, r: &str) -> f64 {
    let p = &stats(out, &format!("agent-{r}"))["perception"];
    p["frames_with_class"]["81"].as_f64().unwrap_or(0.0) / p["frames"].as_f64().unwrap()
}

#[test]
fn exp01_on_rendered_frames_and_the_learned_detector_converges() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let run = Run::new(&exp01_detector_with(&[])).finish();
    assert!(run.status.success(), "{}", run.stderr);
    let s = summary(&run);
    // The paper's criterion on ground truth, for t >= 10 s.
    let truth = s["formation"]["pairs"]["r2-r1"]["truth"]["rms_m"].as_f64().unwrap();
    assert!(truth <= 0.1, "ground-truth RMS of p21 - p*21 = {truth} m");
    assert_eq!(stats(&run.out, "sim")["perception"], "detector");
    for r in ["r1", "r2"] {
        let p = &stats(&run.out, &format!("agent-{r}"))["perception"];
        // Every tick's frame went through the model, none was rejected.
        assert_eq!(p["frames"], 1000, "{r}: {p}");
        assert_eq!(p["rejected"], serde_json::json!({}), "{r}: {p}");
        let seen = landmark_frames(&run.out, r);
        assert!(seen >= 0.95, "{r}: the landmark found in {:.1} % of the frames", 100.0 * seen);
    }
    // Robot 2 had a position fix on nearly every tick.
    let misses = s["per_robot"][1]["missed"].as_u64().unwrap();
    assert!(misses < 100, "robot 2 missed {misses} measurements");
}

#[test]
fn image_attacks_reach_the_detector_through_the_pixels() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let short = [("ticks = 1000 ", "ticks = 250 ")];
    // The target's box painted over on every frame: robot 2's detector stops seeing it, robot
    // 1's (not attacked) does not.
    let occluded = exp01_detector_with(&short)
        + "\n[attack]\ntargets = [\"r2\"]\n[attack.image.occlusion]\nfraction = 1.0\nmargin = 0.25\n";
    let run = Run::new(&occluded).finish();
    assert!(run.status.success(), "{}", run.stderr);
    let (r1, r2) = (landmark_frames(&run.out, "r1"), landmark_frames(&run.out, "r2"));
    assert!(r1 >= 0.95 && r2 <= 0.05, "landmark frames: r1 {r1:.3}, r2 {r2:.3}");
    let attacker = stats(&run.out, "attacker");
    assert!(attacker.to_string().contains("attacked"), "{attacker}");

    // Four pasted copies a frame (boxes by the spurious-box corner rule, so some overlap the
    // landmark and NMS merges them, and some are degenerate and skipped): the detector itself
    // produces the extra landmark boxes, robot 1's detector (not attacked) one a frame.
    let pasted = exp01_detector_with(&short)
        + "\n[attack]\ntargets = [\"r2\"]\n[attack.image.paste]\nb = 4\nq = 0.25\n";
    let run = Run::new(&pasted).finish();
    assert!(run.status.success(), "{}", run.stderr);
    let per_frame = |r: &str| {
        let p = &stats(&run.out, &format!("agent-{r}"))["perception"];
        p["boxes_by_class"]["81"].as_f64().unwrap_or(0.0) / p["frames"].as_f64().unwrap()
    };
    let (clean, attacked) = (per_frame("r1"), per_frame("r2"));
    assert!(
        (0.95..=1.05).contains(&clean) && attacked >= clean + 0.15,
        "landmark boxes per frame: r1 {clean:.2}, r2 under 4 pasted copies {attacked:.2}"
    );
}

#[test]
fn a_missing_model_stops_the_run_and_names_the_file() {
    let config = exp01_detector_with(&[
        ("ticks = 1000 ", "ticks = 20 "),
        ("model = \"models/landmark-detector.onnx\"", "model = \"models/no-such-model.onnx\""),
    ]);
    assert!(config.contains(DETECTOR));
    let run = Run::new(&config).finish();
    assert!(!run.status.success(), "a run without its model must fail");
    let logs = std::fs::read_dir(run.out.join("logs"))
        .map(|d| {
            d.flatten()
                .map(|e| std::fs::read_to_string(e.path()).unwrap_or_default())
                .collect::<String>()
        })
        .unwrap_or_default();
    let all = format!("{}{logs}", run.stderr);
    assert!(all.contains("models/no-such-model.onnx"), "{all}");
}
