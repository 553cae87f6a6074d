//! `advswarm run` end to end: spawns the real launcher, which spawns the real sim and agent
//! processes over Zenoh on loopback, and checks what the run wrote.

mod common;

use common::{
    Finished, Run, exp01_with, field, five_robot_config, kill_pid, read_csv, spawn_run, summary,
    wait_rows,
};
use nix::sys::signal::Signal;
use serde_json::Value;
use std::time::Duration;

/// The pair metric of robot `pair` ("r2-r1") on "estimate" or "truth".
fn pair_rms(s: &Value, pair: &str, on: &str) -> f64 {
    s["formation"]["pairs"][pair][on]["rms_m"].as_f64().unwrap_or(f64::NAN)
}

/// log.csv without the iteration-time column, the one thing that depends on the machine.
fn deterministic_log(run: &Finished) -> Vec<Vec<String>> {
    let (header, rows) = read_csv(&run.out.join("log.csv"));
    let drop = header.iter().position(|h| h == "iter_us").expect("iter_us column");
    rows.into_iter()
        .map(|mut r| {
            r.remove(drop);
            r
        })
        .collect()
}

/// summary.json without the run statistics and iteration times (wall-clock measurements).
fn deterministic_summary(run: &Finished) -> Value {
    let mut s = summary(run);
    s.as_object_mut().unwrap().remove("run");
    s.as_object_mut().unwrap().remove("config");
    for r in s["per_robot"].as_array_mut().unwrap() {
        r.as_object_mut().unwrap().remove("iteration_us");
    }
    s
}

#[test]
fn exp01_lockstep_converges_and_is_bit_identical_under_load() {
    let first = Run::new(&exp01_with(&[])).finish();
    assert!(first.status.success(), "{}", first.stderr);
    let s = summary(&first);
    let truth = pair_rms(&s, "r2-r1", "truth");
    let estimate = pair_rms(&s, "r2-r1", "estimate");
    assert!(truth <= 0.1, "ground-truth RMS of p21 - p*21 = {truth} m");
    assert!(estimate <= 0.1, "estimated RMS of p21 - p*21 = {estimate} m");
    assert_eq!(s["per_robot"][0]["ticks_logged"], 1000);
    assert_eq!(s["per_robot"][1]["ticks_logged"], 1000);
    // Nothing was dropped in a clean run.
    for p in ["agent-r1", "agent-r2"] {
        assert_eq!(s["run"]["stats"][p]["dropped_total"], 0, "{p}");
    }

    // The same config and seed again, with both cores busy beside it: identical results.
    let hog = common::CpuHog::start(2);
    let second = Run::new(&exp01_with(&[])).finish();
    drop(hog);
    assert!(second.status.success(), "{}", second.stderr);
    assert_eq!(deterministic_log(&first), deterministic_log(&second));
    assert_eq!(deterministic_summary(&first), deterministic_summary(&second));

    // Another seed gives another run (the noise is really seeded).
    let third = Run::new(&exp01_with(&[])).args(&["--seed", "2"]).finish();
    assert!(third.status.success(), "{}", third.stderr);
    assert_ne!(deterministic_log(&first), deterministic_log(&third));
}

#[test]
fn five_robots_on_the_reference_laplacian_reach_formation() {
    let run = Run::new(&five_robot_config()).finish();
    assert!(run.status.success(), "{}", run.stderr);
    let s = summary(&run);
    let consensus = s["formation"]["consensus"]["truth"]["rms_m"].as_f64().unwrap();
    assert!(consensus <= 0.1, "team consensus error on truth {consensus} m");
    for i in 2..=5 {
        let pair = format!("r{i}-r1");
        let truth = pair_rms(&s, &pair, "truth");
        assert!(truth <= 0.15, "{pair}: {truth} m");
    }
}

#[test]
fn realtime_sigkill_of_one_agent_leaves_the_others_flying_and_fails_the_run() {
    // The RMS window opens after r2 is dead: its truth, logged by the simulator, must still
    // give the formation error on truth (r2 hovers where it died while r1 flies on).
    let config = exp01_with(&[
        ("clock = \"lockstep\"", "clock = \"realtime\""),
        ("ticks = 1000", "ticks = 300"),
        ("rms_from_s = 10.0", "rms_from_s = 3.0"),
    ]);
    let run = Run::new(&config);
    let mut child = spawn_run(&run);
    let r2_log = run.out().join("agent-r2.csv");
    assert!(wait_rows(&r2_log, 60, Duration::from_secs(30)), "agent r2 never logged 60 ticks");
    let pid = common::pid_of(&run, "agent-r2");
    kill_pid(pid, Signal::SIGKILL);
    let finished = run.wait(&mut child);
    assert!(!finished.status.success(), "a run in which an agent died is a failure");
    assert!(finished.stderr.contains("agent-r2 died"), "{}", finished.stderr);

    let (header, r1) = read_csv(&run.out().join("agent-r1.csv"));
    assert!(r1.len() >= 250, "r1 kept flying: {} ticks", r1.len());
    // r2's own log is intact up to its death: every row whole and parseable.
    let (_, r2) = read_csv(&r2_log);
    assert!(r2.len() >= 60 && r2.len() < 300, "r2 rows {}", r2.len());
    assert!(r2.iter().all(|row| row.len() == header.len()));
    let tick = header.iter().position(|h| h == "tick").unwrap();
    let last = r2.iter().filter_map(|r| r[tick].parse::<u64>().ok()).max().unwrap();
    let s = summary(&finished);
    assert_eq!(
        field(&s, "run.outcome"),
        &Value::from(format!("failed: agent-r2 died of SIGKILL at tick {last}"))
    );
    let failure = &field(&s, "run.failures")[0];
    assert_eq!(
        (&failure["process"], &failure["tick"]),
        (&Value::from("agent-r2"), &Value::from(last))
    );
    assert_eq!(s["partial"], true);
    let missing = s["missing"].as_array().unwrap();
    assert!(missing.iter().any(|m| m["robot"] == "r2" && m["log"] == "agent"), "{missing:?}");
    let truth = pair_rms(&s, "r2-r1", "truth");
    assert!(truth.is_finite() && truth > 0.0, "formation RMS on truth {truth}");
    let stale = s["per_robot"][0]["neighbours_stale_total"].as_u64().unwrap();
    assert!(stale > 0, "r1 counted r2 as a broken link");
    let procs = s["run"]["processes"].as_array().unwrap();
    let r2p = procs.iter().find(|p| p["process"] == "agent-r2").unwrap();
    assert_eq!(r2p["success"], false);

    // `advswarm report` over the same files (as for processes started by hand): it cannot know
    // how r2 ended, but its log shows where it stopped, and the truth gives the same RMS.
    let report = std::process::Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .arg("report")
        .arg("--config")
        .arg(run.out().join("config.toml"))
        .arg("--out")
        .arg(run.out())
        .output()
        .unwrap();
    assert!(!report.status.success(), "a report of a short log is a failure");
    let again = summary(&finished);
    assert_eq!(
        field(&again, "run.outcome"),
        &Value::from(format!(
            "failed: agent-r2 stopped before the stop tick (of 300 ticks) at tick {last}"
        ))
    );
    assert_eq!(
        (&again["partial"], pair_rms(&again, "r2-r1", "truth")),
        (&Value::from(true), truth)
    );
}

#[test]
fn sigterm_to_the_launcher_stops_every_process_and_keeps_the_logs() {
    let run = Run::new(&exp01_with(&[("ticks = 1000", "ticks = 1000000")]));
    let mut child = spawn_run(&run);
    assert!(wait_rows(&run.out().join("agent-r1.csv"), 200, Duration::from_secs(30)));
    let pids: Vec<u32> =
        ["sim", "agent-r1", "agent-r2"].iter().map(|p| common::pid_of(&run, p)).collect();
    kill_pid(child.id(), Signal::SIGTERM);
    let finished = run.wait(&mut child);
    assert!(!finished.status.success(), "an interrupted run is not a success");
    for pid in pids {
        assert!(!common::alive(pid), "process {pid} outlived the launcher");
    }
    let (_, rows) = read_csv(&run.out().join("log.csv"));
    assert!(rows.len() >= 400, "log.csv keeps what was flown: {} rows", rows.len());
    let s = summary(&finished);
    assert!(field(&s, "run.outcome").as_str().unwrap().contains("interrupted"));
}

#[test]
fn garbage_on_every_input_key_is_counted_and_ignored() {
    let port = common::free_port();
    let config = exp01_with(&[
        ("listen = \"tcp/127.0.0.1:0\"", &format!("listen = \"tcp/127.0.0.1:{port}\"")),
        // The garbage comes from an outsider without credentials.
        common::OPEN_BUS,
    ]);
    let run = Run::new(&config);
    let mut child = spawn_run(&run);
    let sent = common::spam_garbage(&run, port, &mut child);
    assert!(sent > 50, "the spammer got {sent} messages out");
    let finished = run.wait_status(child);
    assert!(finished.status.success(), "{}", finished.stderr);
    let s = summary(&finished);
    let drops = &s["run"]["stats"]["agent-r1"]["dropped"]["counts"];
    for reason in [
        "undecodable",
        "wrong_schema",
        "wrong_robot",
        "unknown_robot",
        "key_mismatch",
        "topology_mismatch",
        "bad_weights",
        "other_run",
        "bad_stamp",
    ] {
        assert!(drops[reason].as_u64().unwrap_or(0) > 0, "{reason} not counted: {drops}");
    }
    let stale =
        drops["stale_tick"].as_u64().unwrap_or(0) + drops["duplicate_tick"].as_u64().unwrap_or(0);
    assert!(stale > 0, "stale or duplicate ticks not counted: {drops}");
    assert_eq!(
        (field(&s, "run.outcome"), &s["partial"]),
        (&Value::from("completed"), &Value::from(false))
    );
    // …and the run is as good as a clean one.
    let truth = pair_rms(&s, "r2-r1", "truth");
    assert!(truth <= 0.1, "{truth}");
}

/// exp01's adjacency line, the anchor of the topology cases.
const TWO_BY_TWO: &str = "adjacency = [[0, 1], [1, 0]]";

#[test]
fn bad_experiment_files_are_clear_errors() {
    for (from, to, says) in [
        ("rms_from_s = 10.0", "rms_from_s = 10.0\nrms_from = 3", "rms_from"),
        ("ticks = 1000", "ticks = 0", "ticks"),
        ("adjacency = [[0, 1], [1, 0]]", "adjacency = [[0, 1]]", "topology.adjacency"),
        ("attitude_tau = 0.1", "attitude_tau = -0.1", "attitude_tau"),
        ("mode = \"client\" ", "mode = \"router\" ", "network.mode"),
        // σ(t): contradictory or impossible graphs and switches, each named.
        (
            TWO_BY_TWO,
            "adjacency = [[0, 1], [1, 0]]\ngenerator = \"ring\"",
            "either adjacency or generator",
        ),
        (TWO_BY_TWO, "generator = \"star\"\nhub = 5", "star hub 5"),
        (TWO_BY_TWO, "generator = \"hexagon\"", "unknown variant"),
        (
            TWO_BY_TWO,
            "schedule = [{ from_tick = 5, from_s = 1.0, generator = \"ring\" }]",
            "exactly one of from_tick and from_s",
        ),
        (
            TWO_BY_TWO,
            "schedule = [{ from_tick = 9, generator = \"ring\" }, { from_tick = 5, generator = \"path\" }]",
            "sorted",
        ),
        (
            TWO_BY_TWO,
            "schedule = [{ from_tick = 9, adjacency = [[0, 1]] }]",
            "topology.schedule[0]",
        ),
        (
            TWO_BY_TWO,
            "schedule = [{ from_tick = 9, generator = \"ring\" }]\nrandom = { dwell_ticks = 10 }",
            "either schedule or random",
        ),
        (
            TWO_BY_TWO,
            "random = { dwell_ticks = 10, dwell_s = 1.0 }",
            "exactly one of dwell_ticks and dwell_s",
        ),
        (TWO_BY_TWO, "random = { dwell_ticks = 10, edge_probability = 1.5 }", "edge_probability"),
        // [network] and [netlab].
        ("[agent]", "lease_ms = 5\n\n[agent]", "lease_ms"),
        ("[agent]", "[network.comm]\nmode = \"router\"\n\n[agent]", "network.comm.mode"),
        (
            "[agent]",
            "[netlab]\nrouters = [{ name = \"a\" }]\nhosts = [{ name = \"r1\", router = \"a\" }]\n\n[agent]",
            "\"r2\" has no host",
        ),
        (
            "[agent]",
            "[netlab]\nrouters = [{ name = \"a\" }]\nhosts = [{ name = \"r1\", router = \"a\" }, { name = \"r2\", router = \"b\" }]\n\n[agent]",
            "\"b\"",
        ),
        (
            "[agent]",
            "[netlab]\nrouters = [{ name = \"a\" }]\nhosts = [{ name = \"r1\", router = \"a\" }, { name = \"r2\", router = \"a\" }]\nfaults = [{ at_s = 1.0, router = \"zz\", down_s = 1.0 }]\n\n[agent]",
            "no router named \"zz\"",
        ),
    ] {
        let run = Run::new(&exp01_with(&[(from, to)])).finish();
        assert!(!run.status.success(), "{to}");
        assert!(run.stderr.contains(says), "{to}: {}", run.stderr);
    }
}

/// A finite but absurd duration (it made every agent panic in `Duration::from_secs_f64` once
/// they had all started) is refused by the launcher: a quick failure naming the field, and no
/// process started, so no process log and no agent CSV.
#[test]
fn a_huge_duration_is_refused_before_any_process_starts() {
    let started = std::time::Instant::now();
    let run =
        Run::new(&exp01_with(&[("neighbour_timeout_s = 0.2", "neighbour_timeout_s = 1e300")]))
            .finish();
    let took = started.elapsed();
    assert!(!run.status.success(), "{}", run.stderr);
    assert!(
        run.stderr.contains("agent.neighbour_timeout_s") && run.stderr.contains("1e300"),
        "{}",
        run.stderr
    );
    assert!(!run.stderr.contains("panicked"), "{}", run.stderr);
    assert!(took < Duration::from_secs(20), "took {took:?}");
    let files: Vec<std::path::PathBuf> = ["logs", "."]
        .iter()
        .filter_map(|d| std::fs::read_dir(run.out.join(d)).ok())
        .flatten()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
            name.ends_with(".log") || (name.starts_with("agent-") && name.ends_with(".csv"))
        })
        .collect();
    assert!(files.is_empty(), "a process ran: {files:?}");
}

#[test]
fn peer_mode_flies_the_same_lockstep_run_as_client_mode() {
    // The authenticated default and an open bus over peer links (peers would go around the
    // router's rules, so an authenticated bus refuses them, naming the way out).
    let client = Run::new(&exp01_with(&[("ticks = 1000", "ticks = 300")])).finish();
    let peer_config = |open: bool| {
        let mut all =
            vec![("ticks = 1000", "ticks = 300"), ("mode = \"client\" ", "mode = \"peer\" ")];
        if open {
            all.push(common::OPEN_BUS);
        }
        exp01_with(&all)
    };
    let refused = Run::new(&peer_config(false)).finish();
    assert!(!refused.status.success());
    assert!(
        refused.stderr.contains("security: mode = \"usrpwd\" needs network.mode = \"client\"")
            && refused.stderr.contains("[security] mode = \"none\""),
        "{}",
        refused.stderr
    );
    let peer = Run::new(&peer_config(true)).finish();
    assert!(client.status.success(), "{}", client.stderr);
    assert!(peer.status.success(), "{}", peer.stderr);
    // Direct peer links on an open bus instead of the router on an authenticated one: other
    // paths, the same ticks, bit for bit.
    assert_eq!(deterministic_log(&client), deterministic_log(&peer));
}

/// The process names a run's errors start with.
const PROCESSES: [&str; 5] = ["launcher", "sim", "attacker", "agent-r1", "agent-r2"];

#[test]
fn a_full_disk_fails_the_run_naming_the_file_and_the_process_and_leaves_no_empty_json() {
    // An open bus: the run's credentials would fill the disk before any log does.
    let run = Run::new(&exp01_with(&[("ticks = 1000", "ticks = 300"), common::OPEN_BUS]));
    // 64 KiB: the config, processes.json and the first ticks of every log fit, 300 ticks of
    // two agents' rows and the truth do not.
    let Some(fs) = common::TinyTmpfs::mount(&run.out(), "64k") else { return };
    let mut child = spawn_run(&run);
    let finished = run.wait(&mut child);
    assert!(!finished.status.success(), "a run whose disk filled up is no success");

    // Every "No space left" names the process and the file it could not write.
    let out = run.out().display().to_string();
    let full: Vec<&str> =
        finished.stderr.lines().filter(|l| l.contains("No space left on device")).collect();
    assert!(!full.is_empty(), "the full disk is reported: {}", finished.stderr);
    for line in &full {
        let named = PROCESSES.iter().any(|p| line.contains(&format!("{p}: cannot write {out}/")));
        assert!(named, "names its process and file: {line}\n{}", finished.stderr);
    }

    // What is there is whole: the JSON files complete (or absent), the logs ending on a row,
    // no temporary file left.
    let mut checked = Vec::new();
    for dir in [run.out(), run.out().join("plots")] {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for entry in entries {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            assert!(!name.ends_with(".tmp"), "a temporary file was left: {name}");
            let text = || std::fs::read_to_string(&path).unwrap();
            if name.ends_with(".json") {
                let parsed = serde_json::from_str::<Value>(&text());
                assert!(parsed.is_ok(), "{name} is not whole JSON: {parsed:?}");
                checked.push(name);
            } else if name.ends_with(".csv") {
                let text = text();
                assert!(text.is_empty() || text.ends_with('\n'), "{name} ends in half a row");
            }
        }
    }
    eprintln!("whole after the full disk: {checked:?}");
    drop(fs);
}

#[test]
fn a_team_more_processes_than_the_host_can_run_is_refused_with_the_numbers() {
    // One robot more than 64 agent processes a core, one process each.
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let n = 64 * cores + 1;
    let ring =
        std::fs::read_to_string(common::root().join("configs/topology/ring100.toml")).unwrap();
    let (head, rest) = ring.split_at(ring.find("[[robots]]").unwrap());
    let tail = &rest[rest.find("[topology]").unwrap()..];
    let robots: String = (1..=n)
        .map(|i| {
            let x = i as f64 * 0.3;
            format!(
                "[[robots]]\nname = \"r{i}\"\nposition = [{x}, -4.0, 0.7]\noffset = [{x}, 0.0]\n\n"
            )
        })
        .collect();
    let text = format!("{head}{robots}{tail}").replacen(
        "robots_per_process = 34 ",
        "robots_per_process = 1 ",
        1,
    );
    let started = std::time::Instant::now();
    let run = Run::new(&text).finish();
    assert!(!run.status.success(), "{}", run.stderr);
    let said =
        format!("{n} robots, 1 a process: {n} agent processes, more than this host's {cores}");
    assert!(run.stderr.contains(&said), "{}", run.stderr);
    assert!(run.stderr.contains("set [agent] robots_per_process = 2 or more"), "{}", run.stderr);
    assert!(started.elapsed() < Duration::from_secs(60));
    assert!(!run.out.join("logs/sim.log").exists(), "nothing was spawned");
}
