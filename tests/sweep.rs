//! `advswarm sweep` end to end: a grid of two loss rates × two seeds of Exp. 1 (oracle camera,
//! 80 ticks) writes its table, Markdown and figure, and its numbers follow the model; a bad
//! value is refused before any run starts, naming the point and the field.

mod common;

use common::{exp01_with, read_csv};
use std::process::Command;

fn sweep(dir: &std::path::Path, sets: &[&str]) -> std::process::Output {
    let config = dir.join("exp.toml");
    let text = exp01_with(&[]).replacen("ticks = 1000 ", "ticks = 80 ", 1);
    std::fs::write(&config, text).unwrap();
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_advswarm"));
    cmd.arg("sweep")
        .arg(&config)
        .args(["--seeds", "2", "--jobs", "2", "--out"])
        .arg(dir.join("out"));
    for s in sets {
        cmd.args(["--set", s]);
    }
    cmd.output().expect("advswarm sweep runs")
}

#[test]
fn a_grid_of_loss_rates_and_seeds_gives_its_table_and_figure() {
    let dir = tempfile::tempdir().unwrap();
    let out = sweep(dir.path(), &["network.links.loss=0,0.9", "agent.neighbour_timeout_s=0.03"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let root = dir.path().join("out");
    let (h, rows) = read_csv(&root.join("sweep.csv"));
    assert_eq!(rows.len(), 2, "two points");
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    for row in &rows {
        assert_eq!(row[col("runs_completed")], "2");
        assert_eq!(row[col("runs_failed")], "0");
    }
    let delivered = |r: &Vec<String>| r[col("delivered_fraction_mean")].parse::<f64>().unwrap();
    // A hold shorter than a tick: a link delivers a tick exactly when its message arrived.
    assert!((delivered(&rows[0]) - 79.0 / 80.0).abs() < 1e-9, "loss 0: all but tick 0");
    assert!((delivered(&rows[1]) - 0.1).abs() < 0.06, "loss 0.9: {}", delivered(&rows[1]));
    assert_eq!(rows[0][col("network.links.loss")], "0");
    assert_eq!(rows[1][col("agent.neighbour_timeout_s")], "0.03");
    for f in ["sweep.md", "plots/sweep.png", "plots/sweep.svg", "runs/p1/config.toml"] {
        assert!(root.join(f).exists(), "{f}");
    }
    assert!(root.join("runs/p1/seed-2/graph.csv").exists(), "seeds 1 and 2 of each point ran");
    let md = std::fs::read_to_string(root.join("sweep.md")).unwrap();
    assert!(md.contains("| 0.9 | 0.03 |"), "{md}");
}

#[test]
fn a_bad_value_is_refused_before_any_run_naming_the_point_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let out = sweep(dir.path(), &["network.links.loss=0.1,1.5"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("point 1 (network.links.loss=1.5)"), "{err}");
    assert!(err.contains("network.links.loss = 1.5"), "{err}");
    assert!(!dir.path().join("out/runs/p0/seed-1").exists(), "no run started");
    let out = sweep(dir.path(), &["network.links.loss"]);
    assert!(String::from_utf8_lossy(&out.stderr).contains("write PATH=V1,V2"));
}
