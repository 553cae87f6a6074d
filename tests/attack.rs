//! The attacker in the loop: spawns `advswarm run` with configs/paper/expNN.toml (sim, agents and
//! the attacker process over Zenoh) and `advswarm reproduce`, and checks the attack as done
//! against the attack as the estimator saw it.

mod common;

use common::{Run, kill_pid, read_csv, spawn_run, summary, wait_rows};
use nix::sys::signal::Signal;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// configs/paper/expNN.toml on the oracle camera: these tests are about the detection-level
/// attacks, which act on boxes whichever camera made them.
fn paper(exp: u32) -> String {
    std::fs::read_to_string(common::root().join(format!("configs/paper/exp{exp:02}.toml")))
        .unwrap()
        .replace(common::DETECTOR, common::ORACLE)
}

/// Ticks of the attack log with β_k = 1.
fn induced(out: &Path) -> usize {
    let (header, rows) = read_csv(&out.join("attack-r2.csv"));
    let col = header.iter().position(|h| h == "misclassification_active").unwrap();
    rows.iter().filter(|r| r[col] == "true").count()
}

#[test]
fn at_p_095_every_missed_measurement_is_one_the_attacker_induced() {
    let run = Run::new(&paper(6)).finish();
    assert!(run.status.success(), "{}", run.stderr);
    let s = summary(&run);
    let missed = s["per_robot"][1]["missed"].as_u64().unwrap() as usize;
    let beta = induced(&run.out);
    assert!(beta > 900, "Bin(1000, 0.95) gave only {beta} active ticks");
    assert_eq!(missed, beta, "estimator's missed measurements vs the attack log's beta_k = 1");
    // The untouched robot sees the landmark nearly always.
    assert!(s["per_robot"][0]["missed"].as_u64().unwrap() < 50);
}

#[test]
fn the_same_seed_gives_the_same_attack_and_the_same_flight() {
    let a = Run::new(&paper(16)).finish();
    let b = Run::new(&paper(16)).finish();
    assert!(a.status.success() && b.status.success(), "{}{}", a.stderr, b.stderr);
    let read = |out: &Path, f: &str| std::fs::read_to_string(out.join(f)).unwrap();
    assert_eq!(read(&a.out, "attack-r2.csv"), read(&b.out, "attack-r2.csv"));
    let (h, ra) = read_csv(&a.out.join("log.csv"));
    let (_, rb) = read_csv(&b.out.join("log.csv"));
    let skip = h.iter().position(|c| c == "iter_us").unwrap();
    let strip = |rows: Vec<Vec<String>>| {
        rows.into_iter()
            .map(|mut r| {
                r.remove(skip);
                r
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(strip(ra), strip(rb));
    // Exp. 16: misclassification blocks and spurious boxes both happened.
    let (header, rows) = read_csv(&a.out.join("attack-r2.csv"));
    let added = header.iter().position(|c| c == "spurious_added").unwrap();
    assert!(rows.iter().any(|r| r[added] == "5"));
    assert!(induced(&a.out) > 100);
}

#[test]
fn reproduce_in_parallel_and_over_peer_links_gives_the_tables_of_one_run_after_another() {
    // Lockstep runs are a function of (config, seed): running three at once, each its own
    // router on a free port, and asked for peer links (which the authenticated bus turns into
    // client links), must not change a digit (and every run must finish).
    let dir = tempfile::TempDir::new().unwrap();
    let tables = |jobs: &str, mode: &str| {
        let out = dir.path().join(format!("jobs-{jobs}"));
        let output = Command::new(env!("CARGO_BIN_EXE_advswarm"))
            .args(["reproduce", "--seeds", "2", "--only", "3,12", "--perception", "oracle"])
            .args(["--jobs", jobs, "--network-mode", mode, "--out"])
            .arg(&out)
            .arg("--configs")
            .arg(common::root().join("configs/paper"))
            .output()
            .unwrap();
        let log = String::from_utf8_lossy(&output.stderr).into_owned();
        assert!(output.status.success(), "--jobs {jobs}: {log}");
        assert!(log.contains("(4 runs in") && log.contains("0 failed"), "--jobs {jobs}: {log}");
        // The paper's configs are on an authenticated bus, which refuses peer links: the
        // batch goes through the router instead, and says so once.
        let said = "an authenticated bus refuses peer links: its runs go through the router";
        assert_eq!(log.matches(said).count(), usize::from(mode == "peer"), "{log}");
        std::fs::read_to_string(out.join("tables.csv")).unwrap()
    };
    assert_eq!(tables("1", "client"), tables("3", "peer"));
}

#[test]
fn reproduce_shows_table_one_trends() {
    let dir = tempfile::TempDir::new().unwrap();
    let out = dir.path().join("repro");
    let status = Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .args(["reproduce", "--seeds", "1", "--only", "2,3,4,7,8,9", "--perception", "oracle"])
        .arg("--out")
        .arg(&out)
        .arg("--configs")
        .arg(common::root().join("configs/paper"))
        .status()
        .unwrap();
    assert!(status.success());
    let (header, rows) = read_csv(&out.join("tables.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let sum = |exp: &str| -> f64 {
        rows.iter().find(|r| r[0] == exp).unwrap()[col("sum_P_mean")].parse().unwrap()
    };
    // Σ‖P_k‖₂ rises with p, for n = 1000 and for n = 200 …
    assert!(
        sum("2") < sum("3") && sum("3") < sum("4"),
        "n = 1000: {} {} {}",
        sum("2"),
        sum("3"),
        sum("4")
    );
    assert!(
        sum("7") < sum("8") && sum("8") < sum("9"),
        "n = 200: {} {} {}",
        sum("7"),
        sum("8"),
        sum("9")
    );
    // … and longer blocks hurt more at the same p.
    for (n200, n1000) in [("7", "2"), ("8", "3"), ("9", "4")] {
        assert!(sum(n200) >= sum(n1000), "exp {n200} vs {n1000}");
    }
    // The Riccati prediction over the same seed's schedules lands within 10 % of the simulated
    // Σ‖P_k‖₂, row by row (at the same T_s, without a simulation).
    for exp in ["2", "3", "4", "7", "8", "9"] {
        let row = rows.iter().find(|r| r[0] == exp).unwrap();
        let predicted: f64 = row[col("sum_P_predicted_mean")].parse().unwrap();
        let simulated = sum(exp);
        assert!(
            (predicted - simulated).abs() <= 0.10 * simulated,
            "exp {exp}: predicted {predicted} against simulated {simulated}"
        );
    }
    // Every metric is judged against the paper, and the score counts what the columns say.
    let mut reproduced = 0;
    for name in ["rms_p21_reproduced", "sup_P_reproduced", "sum_P_reproduced"] {
        for r in &rows {
            assert!(
                ["true", "false"].contains(&r[col(name)].as_str()),
                "{name}: {:?}",
                r[col(name)]
            );
            reproduced += usize::from(r[col(name)] == "true");
        }
    }
    let md = std::fs::read_to_string(out.join("tables.md")).unwrap();
    assert!(md.contains("## Table I") && md.contains("| 8 | Bin(200, 0.4)"));
    assert!(md.contains(&format!("**Fidelity: {reproduced} of 18 reproduce")), "{md}");
    let score: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("fidelity.json")).unwrap()).unwrap();
    assert_eq!(score["score"]["sum_p"]["judged"], 6);
    assert_eq!(score["variant"], "paper");
    // The tables say which perception made them, and each run's config is what it ran.
    assert!(md.contains("**Perception: oracle**"), "{md}");
    assert!(rows.iter().all(|r| r[col("perception")] == "oracle"));
    let used = std::fs::read_to_string(out.join("runs/exp08/seed-1/config.toml")).unwrap();
    assert!(used.contains("source = \"oracle\""), "{used}");
    assert!(out.join("plots/fig5ab.png").exists() && out.join("plots/fig5ab.svg").exists());
}

#[test]
fn reproduce_survives_its_binary_being_replaced_mid_batch() {
    // A `cargo build` during a long reproduce replaces target/release/advswarm: the runs after
    // it must still start their children (from the running binary, not the path).
    let dir = tempfile::TempDir::new().unwrap();
    let exe = dir.path().join("advswarm");
    std::fs::copy(env!("CARGO_BIN_EXE_advswarm"), &exe).unwrap();
    let out = dir.path().join("repro");
    let mut child = Command::new(&exe)
        .args(["reproduce", "--seeds", "3", "--only", "2", "--perception", "oracle"])
        .arg("--out")
        .arg(&out)
        .arg("--configs")
        .arg(common::root().join("configs/paper"))
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let first = out.join("runs/exp02/seed-1/summary.json");
    let deadline = std::time::Instant::now() + Duration::from_secs(120);
    while !first.exists() && std::time::Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(first.exists(), "the first run did not finish");
    // Seed 3 at least starts after this, whatever seed 2 did meanwhile.
    std::fs::remove_file(&exe).unwrap();
    let status = child.wait().unwrap();
    assert!(status.success(), "a run after the binary was removed failed");
    let (header, rows) = read_csv(&out.join("tables.csv"));
    let runs = header.iter().position(|h| h == "runs").unwrap();
    assert_eq!(rows[0][runs], "3");
}

#[test]
fn a_killed_attacker_leaves_the_target_on_missed_measurements() {
    let config = paper(2)
        .replace("clock = \"lockstep\"", "clock = \"realtime\"")
        .replace("ticks = 1000", "ticks = 300")
        .replace("n = 1000\n", "n = 300\n");
    let run = Run::new(&config);
    let mut child = spawn_run(&run);
    assert!(wait_rows(&run.out().join("attack-r2.csv"), 60, Duration::from_secs(30)));
    kill_pid(common::pid_of(&run, "attacker"), Signal::SIGKILL);
    let finished = run.wait(&mut child);
    // The agents fly on without it, but a configured attacker that died fails the run.
    assert!(!finished.status.success(), "a run whose attacker died is a failure");
    assert!(finished.stderr.contains("attacker died"), "{}", finished.stderr);
    let s = summary(&finished);
    let (attack_header, attack_rows) = read_csv(&finished.out.join("attack-r2.csv"));
    let tick = attack_header.iter().position(|h| h == "tick").unwrap();
    let last = attack_rows.iter().filter_map(|r| r[tick].parse::<u64>().ok()).max().unwrap();
    let outcome = s["run"]["outcome"].as_str().unwrap_or_default();
    assert_eq!(outcome, format!("failed: attacker died of SIGKILL at tick {last}"));
    assert_eq!(s["partial"], true);
    let (header, rows) = read_csv(&finished.out.join("agent-r2.csv"));
    let acc = header.iter().position(|h| h == "accepted").unwrap();
    assert!(rows.len() >= 250, "r2 kept running: {} ticks", rows.len());
    let tail = &rows[rows.len() - 50..];
    assert!(tail.iter().all(|r| r[acc] == "false"), "after the attacker died r2 gets no boxes");
    let stats: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(finished.out.join("agent-r2.stats.json")).unwrap(),
    )
    .unwrap();
    assert!(stats["ticks_without_detections"].as_u64().unwrap() >= 50, "{stats}");
}

#[test]
fn garbage_on_the_attackers_input_is_counted_and_never_fatal() {
    let port = common::free_port();
    let config = paper(16)
        .replace("listen = \"tcp/127.0.0.1:0\"", &format!("listen = \"tcp/127.0.0.1:{port}\""))
        .replace(common::OPEN_BUS.0, common::OPEN_BUS.1);
    let run = Run::new(&config);
    let mut child = spawn_run(&run);
    let sent = common::spam_garbage(&run, port, &mut child);
    assert!(sent > 50);
    let finished = run.wait(&mut child);
    assert!(finished.status.success(), "{}", finished.stderr);
    let stats: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(finished.out.join("attacker.stats.json")).unwrap(),
    )
    .unwrap();
    let drops = &stats["dropped"]["counts"];
    assert!(drops["undecodable"].as_u64().unwrap_or(0) > 0, "{drops}");
    assert!(drops["wrong_robot"].as_u64().unwrap_or(0) > 0, "{drops}");
    // Every tick still got exactly one tampered frame.
    let (_, rows) = read_csv(&finished.out.join("attack-r2.csv"));
    assert_eq!(rows.len(), 1000);
}

/// Exp. 13 (10 spurious boxes on robot 2) with the paper's loop timing: each tick's T_s drawn
/// (`dt_jitter`) and 0.6 ms of loop per box beyond the first (`overload_s_per_box`).
fn exp13_with_paper_timing() -> String {
    paper(13)
        .replace(
            "# dt_jitter = { kind = \"shifted_exponential\", min_s = 0.020, mean_s = 0.035, max_s = 0.109 }",
            "dt_jitter = { kind = \"shifted_exponential\", min_s = 0.020, mean_s = 0.035, max_s = 0.109 }",
        )
        .replace("overload_s_per_box = 0.0 ", "overload_s_per_box = 0.0006 ")
}

#[test]
fn the_papers_loop_timing_is_seeded_and_the_overloaded_robot_falls_behind() {
    let config = exp13_with_paper_timing();
    assert!(config.contains("\ndt_jitter =") && config.contains("overload_s_per_box = 0.0006"));
    let a = Run::new(&config).args(&["--seed", "3"]).finish();
    let b = Run::new(&config).args(&["--seed", "3"]).finish();
    let c = Run::new(&config).args(&["--seed", "4"]).finish();
    for r in [&a, &b, &c] {
        assert!(r.status.success(), "{}", r.stderr);
    }
    let (h, rows) = read_csv(&a.out.join("log.csv"));
    let col = |name: &str| h.iter().position(|c| c == name).unwrap();
    let of = |rows: &[Vec<String>], robot: &str| -> Vec<Vec<String>> {
        rows.iter().filter(|r| r[col("robot")] == robot).cloned().collect()
    };
    let times = |rows: &[Vec<String>]| -> Vec<f64> {
        of(rows, "r1").iter().map(|r| r[col("t")].parse().unwrap()).collect()
    };
    // Bit-identical for a seed (but the computation's own time), another seed other ticks.
    let strip = |rows: &[Vec<String>]| -> Vec<Vec<String>> {
        rows.iter()
            .map(|r| {
                r.iter()
                    .enumerate()
                    .filter(|(i, _)| *i != col("iter_us"))
                    .map(|(_, v)| v.clone())
                    .collect()
            })
            .collect()
    };
    let (_, rows_b) = read_csv(&b.out.join("log.csv"));
    assert_eq!(strip(&rows), strip(&rows_b));
    let (_, rows_c) = read_csv(&c.out.join("log.csv"));
    assert_ne!(times(&rows), times(&rows_c));
    // The ticks are the paper's: 20 to 109 ms, 35 ms on average (less the truncation's 0.24).
    let t = times(&rows);
    let dts: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    assert!(dts.iter().all(|d| (0.020 - 1e-9..=0.109 + 1e-9).contains(d)), "{dts:?}");
    let mean = dts.iter().sum::<f64>() / dts.len() as f64;
    assert!((mean - 0.0348).abs() < 0.0015, "mean T_s {mean}");
    assert!(dts.iter().any(|d| *d > 0.06), "no long tick in {}", dts.len());
    // The ground truth is on the same clock: the world was stepped by the drawn T_s.
    let truth_t: Vec<f64> = of(&rows, "r1")
        .iter()
        .filter(|r| !r[col("true_x")].is_empty())
        .map(|r| r[col("t")].parse().unwrap())
        .collect();
    assert_eq!(truth_t.len(), t.len());
    // Robot 1 sees one box a frame and never falls behind; robot 2 spends exactly the ticks the
    // model says, replayed from its own log: each processed tick owes 0.6 ms a box beyond the
    // first, and a tick that begins with a whole T_s owed is spent catching up.
    let busy = |r: &Vec<String>| r[col("busy")] == "true";
    assert!(of(&rows, "r1").iter().all(|r| !busy(r)));
    let r2 = of(&rows, "r2");
    let (mut owed, mut last_t, mut expected) = (0.0_f64, None::<f64>, Vec::new());
    for r in &r2 {
        let tk: f64 = r[col("t")].parse().unwrap();
        let dt = last_t.map_or(0.035, |p| tk - p);
        last_t = Some(tk);
        let spent = owed >= dt;
        if spent {
            owed -= dt;
        } else {
            let boxes: usize = r[col("candidates")].parse().unwrap();
            owed += 0.0006 * boxes.saturating_sub(1) as f64;
        }
        expected.push(spent);
    }
    let got: Vec<bool> = r2.iter().map(busy).collect();
    let n_busy = got.iter().filter(|b| **b).count();
    assert!(n_busy > 10, "only {n_busy} busy ticks");
    assert_eq!(got, expected);
    // A busy tick holds the estimate and associates nothing.
    for w in r2.windows(2).filter(|w| busy(&w[1])) {
        assert_eq!(w[1][col("est_x")], w[0][col("est_x")]);
        assert_eq!(w[1][col("accepted")], "false");
    }
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.out.join("agent-r2.stats.json")).unwrap())
            .unwrap();
    assert_eq!(stats["busy_ticks"].as_u64(), Some(n_busy as u64));
}

#[test]
fn one_sigint_stops_a_reproduce_batch_within_five_seconds_and_leaves_no_process() {
    use std::time::{Duration, Instant};
    let dir = tempfile::TempDir::new().unwrap();
    let out = dir.path().join("repro");
    let mut child = Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .args(["reproduce", "--seeds", "3", "--only", "2,3,4", "--perception", "oracle"])
        .args(["--jobs", "1", "--out"])
        .arg(&out)
        .arg("--configs")
        .arg(common::root().join("configs/paper"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Once the first run's processes are up: every pid of it, then one SIGINT to the batch.
    let started = Instant::now();
    let processes = loop {
        let found = walk(&out).into_iter().find(|p| p.ends_with("processes.json"));
        if let Some(path) = found
            && let Ok(text) = std::fs::read_to_string(&path)
            && let Ok(list) = serde_json::from_str::<Vec<serde_json::Value>>(&text)
        {
            break list;
        }
        assert!(started.elapsed() < Duration::from_secs(60), "no run started");
        std::thread::sleep(Duration::from_millis(20));
    };
    let pids: Vec<u32> =
        processes.iter().filter_map(|p| p["pid"].as_u64()).map(|p| p as u32).collect();
    kill_pid(child.id(), Signal::SIGINT);
    let signalled = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if signalled.elapsed() > Duration::from_secs(5) {
            let _ = child.kill();
            panic!("reproduce still running 5 s after one SIGINT");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut log = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut log).unwrap();
    assert!(!status.success(), "an interrupted batch is no success: {log}");
    assert!(log.contains("SIGINT: stopping the 1 runs in flight"), "{log}");
    assert!(log.contains("of 9 runs not started"), "{log}");
    let left = advswarm_testkit::processes::wait_all_dead(&pids, Duration::from_secs(1));
    assert!(left.is_empty(), "processes of the interrupted run left: {left:?}");
}

/// Every file under `dir`.
fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let p = e.path();
        if p.is_dir() {
            out.extend(walk(&p));
        } else {
            out.push(p);
        }
    }
    out
}
