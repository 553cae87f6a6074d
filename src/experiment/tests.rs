//! Loading and planning experiments: the shipped files, σ(t) in both clock modes, and configs
//! that must be refused at load with the field named.

use super::*;
use std::path::PathBuf;

fn config_path(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("configs").join(rel)
}

/// Every experiment file we ship loads and validates, and its σ(t) resolves.
#[test]
fn every_shipped_experiment_loads() {
    let root = config_path("");
    let mut n = 0;
    for dir in ["paper", "scenarios", "bench"] {
        for entry in std::fs::read_dir(root.join(dir)).expect("configs dir") {
            let path = entry.expect("entry").path();
            if path.extension().is_some_and(|e| e == "toml") {
                let exp = Experiment::load(&path).unwrap_or_else(|e| panic!("{e:#}"));
                assert!(!exp.schedule().segments().is_empty(), "{}", path.display());
                assert_eq!(exp.robot_ids().len(), exp.robots.len(), "{}", path.display());
                n += 1;
            }
        }
    }
    assert!(n >= 16 + 4 + 6, "{n} files");
}

#[test]
fn switch_times_become_ticks_of_the_clock_mode() {
    let exp = Experiment::load(&config_path("scenarios/five-drone-switching.toml")).expect("loads");
    let ticks = |exp: &Experiment| -> Vec<u64> {
        exp.schedule().segments().iter().map(|s| s.from_tick).collect()
    };
    // Lockstep T_s = 0.035 s: 8 s is tick 229 (228.57 rounded).
    assert_eq!(ticks(&exp), vec![0, 229, 457, 686, 914]);
    // Realtime at 50 Hz: 8 s is tick 400.
    let mut config = exp.into_config();
    config.experiment.clock = ClockKind::Realtime;
    let exp = Experiment::from_config(config).expect("plans");
    assert_eq!(ticks(&exp), vec![0, 400, 800, 1200, 1600]);
}

/// The attacker declares itself on the bus as `attacker`: no robot may take that name.
#[test]
fn a_robot_named_like_the_attacker_is_refused() {
    let mut config = ExperimentConfig::read(&config_path("paper/exp03.toml")).expect("reads");
    assert!(config.attack.is_some(), "exp03 has an [attack]");
    assert_eq!(config.robots[0].name, "r1", "r1 is no target");
    config.robots[0].name = ATTACKER_NAME.into();
    let err = format!("{:#}", Experiment::from_config(config).expect_err("refused"));
    assert!(err.contains("robots[0].name") && err.contains("\"attacker\""), "{err}");
}

/// A bad adjacency is an error at load, never a silent complete graph.
#[test]
fn an_invalid_adjacency_fails_at_load() {
    let mut config = ExperimentConfig::read(&config_path("paper/exp01.toml")).expect("reads");
    config.topology.adjacency = vec![vec![0.0, 1.0]];
    let err = format!("{:#}", Experiment::from_config(config.clone()).expect_err("refused"));
    assert!(err.contains("topology.adjacency"), "{err}");
    config.topology.adjacency = vec![vec![0.0, 1.0], vec![-1.0, 0.0]];
    let err = format!("{:#}", Experiment::from_config(config).expect_err("refused"));
    assert!(err.contains("topology.adjacency"), "{err}");
}

/// A mode serde refuses is named by its path, in `[network]` and `[network.comm]` alike.
#[test]
fn a_bad_network_mode_names_its_field() {
    let text = std::fs::read_to_string(config_path("paper/exp01.toml")).expect("exp01.toml");
    assert!(text.contains("mode = \"client\""), "exp01 sets network.mode");
    let bad = text.replacen("mode = \"client\"", "mode = \"router\"", 1);
    let err =
        format!("{:#}", crate::config::parse_toml::<ExperimentConfig>(&bad).expect_err("bad"));
    assert!(err.contains("network.mode") && err.contains("router"), "{err}");
    let comm = format!("{text}\n[network.comm]\nmode = \"router\"\n");
    // exp01 has no [network.comm] yet, so appending one is a valid table.
    let err =
        format!("{:#}", crate::config::parse_toml::<ExperimentConfig>(&comm).expect_err("bad"));
    assert!(err.contains("network.comm.mode"), "{err}");
    let good = crate::config::parse_toml::<ExperimentConfig>(&text).expect("parses");
    assert_eq!(good.network.mode, NetworkMode::Client);
}
