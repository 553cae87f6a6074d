//! Agents that are other programs (`[[robots]] agent`, docs/wire.md "Writing an agent"):
//! examples/python/agent.py flies r2 of Exp. 1 (oracle camera) beside the built-in r1, started
//! by the launcher (`command`) and by the test (`external`), within 2 cm of the all-built-in
//! run on ground truth and byte for byte the same when repeated; the Rust example agent
//! (examples/custom_agent.rs, built by `cargo test` with the other examples) flies
//! configs/agents/exp01-rust-agent.toml; an external agent that never comes, or dies, fails the
//! run naming its robot; forged messages beside one are refused as ever; on a secure bus an
//! external agent joins with its robot's credentials and with another robot's reaches nobody.
//! Needs the `.venv` (scripts/python-env).

mod common;

use common::*;
use nix::sys::signal::Signal;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn python() -> PathBuf {
    let py = root().join(".venv/bin/python");
    assert!(py.exists(), "{} missing: run scripts/python-env", py.display());
    py
}

/// configs/agents/exp01-python-agent.toml, its program's paths made absolute (the test may run
/// anywhere).
fn python_config() -> String {
    let text =
        std::fs::read_to_string(root().join("configs/agents/exp01-python-agent.toml")).unwrap();
    let shipped = "[\".venv/bin/python\", \"examples/python/agent.py\"]";
    assert_eq!(text.matches(shipped).count(), 1, "the shipped command");
    let absolute = format!(
        "[{:?}, {:?}]",
        python().display().to_string(),
        root().join("examples/python/agent.py").display().to_string()
    );
    text.replace(shipped, &absolute)
}

/// Exp. 1 on the oracle camera with `agent_line` in r2's entry.
fn exp01_r2(agent_line: &str, more: &[(&str, &str)]) -> String {
    let r2 = format!("offset = [-0.9, 0.0]\n{agent_line}\n");
    let mut all = vec![("offset = [-0.9, 0.0]\n", r2.as_str())];
    all.extend_from_slice(more);
    exp01_with(&all)
}

/// The truth formation RMS of the pair r2–r1.
fn truth_rms(summary: &Value) -> f64 {
    field(summary, "formation.pairs.r2-r1.truth.rms_m").as_f64().expect("a formation RMS")
}

/// A log without its timing column.
fn untimed(path: &Path) -> Vec<Vec<String>> {
    let (header, rows) = read_csv(path);
    let t = header.iter().position(|h| h == "iter_us").expect("an iter_us column");
    rows.into_iter()
        .map(|mut r| {
            r.remove(t);
            r
        })
        .collect()
}

/// The all-built-in Exp. 1's truth formation RMS, once for the whole binary.
fn builtin_rms() -> f64 {
    static RMS: std::sync::OnceLock<f64> = std::sync::OnceLock::new();
    *RMS.get_or_init(|| {
        let done = Run::new(&exp01_with(&[])).finish();
        assert!(done.status.success(), "{}", done.stderr);
        truth_rms(&summary(&done))
    })
}

/// r2's rows of the joined log, and the ticks the run had.
fn covers_r2(out: &Path) {
    let (header, rows) = read_csv(&out.join("log.csv"));
    let robot = header.iter().position(|h| h == "robot").unwrap();
    let r2 = rows.iter().filter(|r| r[robot] == "r2").count();
    assert_eq!(r2, 1000, "log.csv has a row of r2 for every tick");
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("r2"), "the report covers r2");
    let contract: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("bus-r2.stats.json")).unwrap())
            .unwrap();
    assert_eq!(contract["ticks"], 1000, "{contract}");
    assert_eq!(contract["breaches"], serde_json::json!({}), "{contract}");
}

#[test]
fn the_python_agent_started_by_the_launcher_flies_r2_like_the_builtin_one_and_repeats() {
    let config = python_config();
    let first = Run::new(&config).finish();
    assert!(first.status.success(), "{}", first.stderr);
    let rms = truth_rms(&summary(&first));
    let builtin = builtin_rms();
    assert!((rms - builtin).abs() <= 0.02, "python r2 {rms:.4} m vs built-in {builtin:.4} m");
    covers_r2(&first.out);
    let second = Run::new(&config).finish();
    assert!(second.status.success(), "{}", second.stderr);
    for robot in ["r1", "r2"] {
        let file = format!("agent-{robot}.csv");
        assert_eq!(
            untimed(&first.out.join(&file)),
            untimed(&second.out.join(&file)),
            "{file} differs between two runs of one seed"
        );
    }
}

/// Waits (bounded) for run.json's `join` and returns it.
fn join_of(out: &Path) -> Value {
    let path = out.join("run.json");
    let started = Instant::now();
    loop {
        if let Ok(text) = std::fs::read_to_string(&path)
            && let Ok(v) = serde_json::from_str::<Value>(&text)
            && v.get("join").is_some()
        {
            return v["join"].clone();
        }
        assert!(started.elapsed() < Duration::from_secs(60), "no run.json with join in {out:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The Python agent started by hand with what run.json says of `robot`, plus `extra`.
fn start_python_agent(join: &Value, robot: &str, extra: &[String], log: &Path) -> Child {
    let agent = join["agents"]
        .as_array()
        .unwrap()
        .iter()
        .find(|a| a["robot"] == robot)
        .expect("the robot in run.json's join");
    let args: Vec<String> =
        agent["args"].as_array().unwrap().iter().map(|a| a.as_str().unwrap().into()).collect();
    Command::new(python())
        .arg(root().join("examples/python/agent.py"))
        .args(args)
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .unwrap()
}

#[test]
fn an_external_python_agent_started_by_the_test_joins_and_forgeries_beside_it_are_refused() {
    // An open bus: the forger is an outsider without credentials.
    let run = Run::new(&exp01_r2("agent = \"external\"", &[OPEN_BUS]));
    let mut launcher = spawn_run(&run);
    let join = join_of(&run.out());
    assert_eq!(join["clock"], "lockstep");
    assert_eq!(join["tick_s"], 0.035);
    let token = format!("advswarm/paper/r2/alive/{}", run_id_of(&run));
    assert_eq!(join["agents"][0]["token"], token.as_str(), "scoped to the run");
    let log = run.dir.path().join("python-r2.log");
    let mut agent = start_python_agent(&join, "r2", &[], &log);
    // Beside it, an outsider puts r2's state naming r1 in its header, and r2's state and
    // command of another run: every receiver refuses them, so the run is unchanged.
    let endpoint = join["connect"][0].as_str().unwrap().to_owned();
    let run_id = run_id_of(&run);
    let forger = std::thread::spawn(move || forge(&endpoint, run_id));
    let done = run.wait(&mut launcher);
    let status = agent.wait().unwrap();
    forger.join().unwrap();
    assert!(
        done.status.success(),
        "{}\n{}",
        done.stderr,
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    assert!(status.success(), "the agent exits 0 on the stop clock");
    let rms = truth_rms(&summary(&done));
    let builtin = builtin_rms();
    assert!((rms - builtin).abs() <= 0.02, "external r2 {rms:.4} m vs built-in {builtin:.4} m");
    covers_r2(&done.out);
    let r1: Value = serde_json::from_str(
        &std::fs::read_to_string(done.out.join("agent-r1.stats.json")).unwrap(),
    )
    .unwrap();
    let dropped = &r1["dropped"]["counts"];
    assert!(dropped["key_mismatch"].as_u64() >= Some(1), "{dropped}");
    assert!(dropped["other_run"].as_u64() >= Some(1), "{dropped}");
    let sim: Value =
        serde_json::from_str(&std::fs::read_to_string(done.out.join("sim.stats.json")).unwrap())
            .unwrap();
    assert!(sim["dropped"]["counts"]["other_run"].as_u64() >= Some(1), "{sim}");
}

/// Puts forged messages on the run's router for a few seconds (bounded).
fn forge(endpoint: &str, run_id: u64) {
    use advswarm_protocol::{Command as Cmd, Covariance6, Header, Key, RobotId, State, SwarmName};
    let rt = tokio::runtime::Runtime::new().unwrap();
    rt.block_on(async {
        let mut conf = zenoh::Config::default();
        conf.insert_json5("mode", "\"client\"").unwrap();
        conf.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]")).unwrap();
        conf.insert_json5("scouting/multicast/enabled", "false").unwrap();
        let session = zenoh::open(conf).await.unwrap();
        let swarm = SwarmName::new("paper").unwrap();
        let r2 = RobotId::new("r2").unwrap();
        let header = |robot: &str, tick: u64, run: u64| Header {
            run,
            ..Header::new(swarm.clone(), RobotId::new(robot).unwrap(), tick, 0)
        };
        let state = |h: Header| State {
            header: h,
            position: [5.0, 5.0, 0.7],
            velocity: [0.0; 3],
            covariance: Covariance6([0.0; 36]),
            position_measured: true,
            obs_ratio: 1.0,
            localized: Some(true),
            accuses: Vec::new(),
        };
        let state_key = Key::per_robot(swarm.clone(), r2.clone(), advswarm_protocol::Topic::State)
            .unwrap()
            .to_key_expr();
        let cmd_key = Key::per_robot(swarm.clone(), r2.clone(), advswarm_protocol::Topic::Cmd)
            .unwrap()
            .to_key_expr();
        for k in 0..100u64 {
            let named_r1 = state(header("r1", k, run_id));
            let other_run = state(header("r2", k, run_id ^ 1));
            let cmd = Cmd {
                header: header("r2", k, run_id ^ 1),
                tilt: [0.3, 0.3],
                vertical_speed: 1.0,
                yaw_rate: 0.0,
                rc: [100, 100, 100, 0],
            };
            for bytes in
                [advswarm_protocol::encode(&named_r1), advswarm_protocol::encode(&other_run)]
            {
                session.put(&state_key, bytes).await.unwrap();
            }
            session.put(&cmd_key, advswarm_protocol::encode(&cmd)).await.unwrap();
            tokio::time::sleep(Duration::from_millis(40)).await;
        }
        session.close().await.unwrap();
    });
}

#[test]
fn an_external_agent_that_never_comes_fails_the_run_saying_what_was_waited_for() {
    let config =
        exp01_r2("agent = \"external\"", &[("external_wait_s = 60.0", "external_wait_s = 2.0")]);
    let started = Instant::now();
    let done = Run::new(&config).finish();
    assert!(!done.status.success(), "{}", done.stderr);
    assert!(started.elapsed() >= Duration::from_secs(2));
    let run = field(&summary(&done), "run.run_id").as_u64().unwrap();
    let said = format!(
        "agent-r2 never joined: no liveliness token on advswarm/paper/r2/alive/{run} within 2.000 s"
    );
    assert!(done.stderr.contains(&said), "{}", done.stderr);
    let outcome = field(&summary(&done), "run.outcome").as_str().unwrap().to_owned();
    assert!(outcome.contains(&said), "{outcome}");
}

#[test]
fn an_external_agent_that_dies_mid_run_fails_it_naming_the_robot() {
    let run = Run::new(&exp01_r2("agent = \"external\"", &[]));
    let mut launcher = spawn_run(&run);
    let join = join_of(&run.out());
    let log = run.dir.path().join("python-r2.log");
    let mut agent = start_python_agent(&join, "r2", &[], &log);
    // Killed once the launcher has logged some of its ticks.
    assert!(
        wait_rows(&run.out().join("bus-r2.csv"), 100, Duration::from_secs(60)),
        "no 100 rows of r2"
    );
    kill_pid(agent.id(), Signal::SIGKILL);
    let _ = agent.wait();
    let done = run.wait(&mut launcher);
    assert!(!done.status.success(), "{}", done.stderr);
    let outcome = field(&summary(&done), "run.outcome").as_str().unwrap().to_owned();
    assert!(
        outcome.starts_with("failed: agent-r2 left the run: its liveliness token went away"),
        "{outcome}"
    );
}

#[test]
fn on_a_secure_bus_an_external_agent_joins_with_its_credentials_and_with_another_robots_reaches_nobody()
 {
    let secure = [
        ("external_wait_s = 60.0", "external_wait_s = 10.0"),
        // The default bus (exp01 says so explicitly).
        ("mode = \"usrpwd\" ", "mode = \"usrpwd\" "),
    ];
    // With r2's own credentials (run.json names the directory): as the open bus.
    let run = Run::new(&exp01_r2("agent = \"external\"", &secure));
    let mut launcher = spawn_run(&run);
    let join = join_of(&run.out());
    assert_eq!(join["security"], "usrpwd");
    let dir = join["agents"][0]["credentials"].as_str().unwrap().to_owned();
    assert!(dir.ends_with("agent-r2"), "{dir}");
    let log = run.dir.path().join("python-r2.log");
    let mut agent = start_python_agent(&join, "r2", &[], &log);
    let done = run.wait(&mut launcher);
    let _ = agent.wait();
    assert!(
        done.status.success(),
        "{}\n{}",
        done.stderr,
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    let rms = truth_rms(&summary(&done));
    assert!((rms - builtin_rms()).abs() <= 0.02, "secure external r2 {rms:.4} m");

    // With r1's: its token and its states are r2's keys, which r1's role may not put on.
    let run = Run::new(&exp01_r2("agent = \"external\"", &secure));
    let mut launcher = spawn_run(&run);
    let join = join_of(&run.out());
    let creds = PathBuf::from(join["agents"][0]["credentials"].as_str().unwrap());
    let r1 = creds.parent().unwrap().join("agent-r1/zenoh-usrpwd.json5");
    let extra = ["--zenoh-config".to_owned(), r1.display().to_string()];
    let log = run.dir.path().join("python-r2.log");
    let mut agent = start_python_agent(&join, "r2", &extra, &log);
    let done = run.wait(&mut launcher);
    kill_pid(agent.id(), Signal::SIGKILL);
    let _ = agent.wait();
    assert!(!done.status.success(), "{}", done.stderr);
    assert!(
        done.stderr
            .contains("agent-r2 never joined: no liveliness token on advswarm/paper/r2/alive/"),
        "{}",
        done.stderr
    );
    let contract: Value =
        serde_json::from_str(&std::fs::read_to_string(done.out.join("bus-r2.stats.json")).unwrap())
            .unwrap();
    assert_eq!(contract["ticks"], 0, "nothing of it reached the router's subscribers");
}

#[test]
fn the_rust_example_agent_flies_exp01_from_its_config() {
    let exe = root().join("target/debug/examples/custom_agent");
    assert!(exe.exists(), "{} missing: cargo build --example custom_agent", exe.display());
    let text =
        std::fs::read_to_string(root().join("configs/agents/exp01-rust-agent.toml")).unwrap();
    // The config names the program relative to the repository's root; the test runs anywhere.
    let text = text.replace(
        "\"target/debug/examples/custom_agent\"",
        &format!("{:?}", exe.display().to_string()),
    );
    let done = Run::new(&text).finish();
    assert!(done.status.success(), "{}", done.stderr);
    let s = summary(&done);
    let rms = truth_rms(&s);
    assert!(rms < 0.1, "the custom law holds the formation: {rms:.4} m");
    let (header, rows) = read_csv(&done.out.join("log.csv"));
    let robot = header.iter().position(|h| h == "robot").unwrap();
    assert_eq!(rows.iter().filter(|r| r[robot] == "r2").count(), 1000);
}
