//! `advswarm replay` end to end: spawns the real binary on traces and checks its output.

use serde_json::Value;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tempfile::TempDir;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn replay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .arg("replay")
        .args(args)
        .output()
        .expect("spawn advswarm")
}

fn lines(out: &Output) -> Vec<Value> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("output is JSON"))
        .collect()
}

/// Writes `text` to `name` inside `dir` (a per-test temporary directory, removed when dropped).
fn temp_file(dir: &TempDir, name: &str, text: &str) -> PathBuf {
    let path = dir.path().join(name);
    std::fs::File::create(&path).unwrap().write_all(text.as_bytes()).unwrap();
    path
}

fn nums(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

/// R_WC of a level camera looking along +x of W: C's z is W's x, C's x is W's −y, C's y is W's −z.
const LEVEL_R_WC: &str = "[0,0,1,-1,0,0,0,-1,0]";

/// A centred box of width f_x·0.47/2 is the landmark 2 m ahead: y_pos = (−2, 0, 0).
/// k = 0 updates (0, P_0) directly: x_p = −2 · 1/(1 + 0.07), P_pp = 1 − 1/1.07,
/// P_vv = 0.05 − 0.05²/(0.05 + 0.078), ‖P‖₂ = P_pp (the largest eigenvalue).
#[test]
fn first_line_matches_hand_derived_update() {
    let dir = TempDir::new().unwrap();
    let w = 616.6350942 * 0.47 / 2.0;
    let trace = format!(
        "{{\"t\": 0.0, \"R_wc\": {LEVEL_R_WC}, \"y_vel\": [0,0,0], \"boxes\": [{{\"class\": 81, \"conf\": 0.85, \"xywh\": [312.89515447, 238.21955117, {w}, 40]}}]}}\n"
    );
    let cfg = temp_file(&dir, "level.toml", "[camera]\npitch_down_deg = 0.0\n");
    let path = temp_file(&dir, "one.jsonl", &trace);
    let out = replay(&["--trace", path.to_str().unwrap(), "--config", cfg.to_str().unwrap()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let l = &lines(&out)[0];
    assert_eq!(l["k"], 0);
    assert_eq!(l["accepted"], 0);
    let x = nums(&l["x"]);
    assert!((x[0] + 2.0 / 1.07).abs() < 1e-12 && x[1].abs() < 1e-12 && x[2].abs() < 1e-12, "{x:?}");
    let p = nums(&l["P"]);
    assert_eq!(p.len(), 36);
    assert!((p[0] - (1.0 - 1.0 / 1.07)).abs() < 1e-12);
    assert!((p[3 * 6 + 3] - (0.05 - 0.0025 / 0.128)).abs() < 1e-12);
    assert!((l["P_norm2"].as_f64().unwrap() - (1.0 - 1.0 / 1.07)).abs() < 1e-12);
    assert_eq!(l["obs_ratio"].as_f64().unwrap(), 1.0);
}

#[test]
fn shipped_example_replays_and_tracks_the_truth() {
    let trace = root().join("examples/traces/exp16-robot2.jsonl");
    let out = replay(&["--trace", trace.to_str().unwrap(), "--extended"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let outs = lines(&out);
    let truth: Vec<Vec<f64>> = std::fs::read_to_string(&trace)
        .unwrap()
        .lines()
        .map(|l| nums(&serde_json::from_str::<Value>(l).unwrap()["p_true"]))
        .collect();
    assert_eq!(outs.len(), truth.len());
    let mut errors = Vec::new();
    for (k, (o, t)) in outs.iter().zip(&truth).enumerate() {
        assert_eq!(o["k"].as_u64(), Some(k as u64));
        let p = nums(&o["P"]);
        for i in 0..6 {
            for j in 0..6 {
                assert_eq!(p[i * 6 + j], p[j * 6 + i], "P symmetric at k = {k}");
            }
        }
        let ratio = o["obs_ratio"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&ratio));
        let x = nums(&o["x"]);
        errors.push(((x[0] - t[0]).powi(2) + (x[1] - t[1]).powi(2) + (x[2] - t[2]).powi(2)).sqrt());
    }
    // A fifth of the frames are misclassified (Exp. 16): the estimator reports each as missed.
    let missed = outs.iter().filter(|o| o["accepted"].is_null()).count();
    assert!((150..=260).contains(&missed), "missed {missed}");
    // Spurious boxes are mostly rejected: the median error stays at the centimetre level.
    errors.sort_by(f64::total_cmp);
    assert!(errors[errors.len() / 2] < 0.05, "median error {}", errors[errors.len() / 2]);
    let gated: u64 = outs.iter().map(|o| o["rejected"]["gated_out"].as_u64().unwrap()).sum();
    assert!(gated > 100, "gated {gated}");
    // The summary's truth comparison is the RMS of the same errors.
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let want = format!("position error against p_true: RMS {rms:.4} m over {} lines", errors.len());
    assert!(stderr.contains(&want), "wanted {want:?} in {stderr}");
}

#[test]
fn paper_config_file_reproduces_the_defaults() {
    let trace = root().join("examples/traces/exp16-robot2.jsonl");
    let cfg = root().join("configs/replay/paper.toml");
    let a = replay(&["--trace", trace.to_str().unwrap()]);
    let b = replay(&["--trace", trace.to_str().unwrap(), "--config", cfg.to_str().unwrap()]);
    assert!(a.status.success() && b.status.success());
    assert_eq!(a.stdout, b.stdout);
}

fn good_line(t: f64) -> String {
    format!("{{\"t\": {t}, \"R_wc\": {LEVEL_R_WC}, \"y_vel\": [0,0,0], \"boxes\": []}}")
}

#[test]
fn malformed_line_is_named_by_number() {
    let dir = TempDir::new().unwrap();
    let bad = [
        ("{\"t\": 0.1, \"R_wc\": [1,0,0]}", "R_wc"), // wrong length
        ("{\"t\": 0.1, \"R_wc\": [2,0,0,0,2,0,0,0,2], \"boxes\": []}", "not a rotation"),
        ("{\"R_wc\": [1,0,0,0,1,0,0,0,1]}", "missing field `t`"),
        ("not json", "expected"),
        ("{\"t\": 0.01, \"R_wc\": [1,0,0,0,1,0,0,0,1]}", "backwards"), // earlier than line 2
        (
            "{\"t\": 0.1, \"R_wc\": [1,0,0,0,1,0,0,0,1], \"boxes\": [{\"class\": 81, \"conf\": 0.5}]}",
            "xywh",
        ),
    ];
    for (line, why) in bad {
        let text = format!("{}\n{}\n{line}\n{}\n", good_line(0.0), good_line(0.05), good_line(0.2));
        let path = temp_file(&dir, "bad.jsonl", &text);
        let out = replay(&["--trace", path.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{line}");
        assert!(err.contains("bad.jsonl:3"), "{line}: {err}");
        assert!(err.contains(why), "{line}: {err}");
        assert_eq!(lines(&out).len(), 2, "lines before the bad one are kept");
        // --keep-going skips it, replays the rest, and still fails at the end.
        let out = replay(&["--trace", path.to_str().unwrap(), "--keep-going"]);
        assert!(!out.status.success());
        assert_eq!(lines(&out).len(), 3);
    }
}

#[test]
fn bad_config_and_missing_files_are_clear_errors() {
    let dir = TempDir::new().unwrap();
    let trace = temp_file(&dir, "ok.jsonl", &format!("{}\n", good_line(0.0)));
    let cfg = temp_file(&dir, "typo.toml", "[filter]\nq_poss = 0.1\n");
    let out = replay(&["--trace", trace.to_str().unwrap(), "--config", cfg.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("typo.toml") && err.contains("q_poss"), "{err}");
    let cfg = temp_file(&dir, "neg.toml", "[filter]\nr_vel = -1.0\n");
    let out = replay(&["--trace", trace.to_str().unwrap(), "--config", cfg.to_str().unwrap()]);
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("r_vel"));
    let out = replay(&["--trace", Path::new("/nonexistent/trace.jsonl").to_str().unwrap()]);
    assert!(
        !out.status.success()
            && String::from_utf8_lossy(&out.stderr).contains("/nonexistent/trace.jsonl")
    );
}
