//! The launcher tells the truth about how a run ended and leaves no process behind: a child that
//! dies or stops early fails the run (exit status, `run.outcome` naming the process, its tick
//! and the signal), the metrics are still computed from what was logged and marked partial, and
//! a launcher killed outright takes its children with it.
//!
//! Every test kills whatever it started on the way out (a `Leftovers` guard), so a failing
//! assertion leaves no agent flying into the next test's run.

mod common;

use common::{Leftovers, Run, exp01_with, field, kill_pid, spawn_run, summary, wait_rows};
use nix::sys::signal::Signal;
use serde_json::Value;
use std::path::Path;
use std::time::Duration;

/// The pids of the run's processes in processes.json, once it lists `names`.
fn pids_of(run: &Run, names: &[&str]) -> Vec<u32> {
    names.iter().map(|p| common::pid_of(run, p)).collect()
}

/// The largest tick in a CSV log (its "tick" column), `None` without a row.
fn last_tick(path: &Path) -> Option<u64> {
    let (header, rows) = common::read_csv(path);
    let col = header.iter().position(|h| h == "tick")?;
    rows.iter().filter_map(|r| r.get(col)?.parse().ok()).max()
}

/// The run's outcome text.
fn outcome(s: &Value) -> &str {
    field(s, "run.outcome").as_str().unwrap_or_else(|| panic!("no outcome text: {}", s["run"]))
}

#[test]
fn a_normal_lockstep_run_completes_whole() {
    // 400 ticks of 0.035 s: 14 s, past the RMS window's start at 10 s.
    let run = Run::new(&exp01_with(&[("ticks = 1000", "ticks = 400")])).finish();
    assert!(run.status.success(), "{}", run.stderr);
    let s = summary(&run);
    assert_eq!(outcome(&s), "completed");
    assert_eq!(s["partial"], false, "{}", s["missing"]);
    assert!(s["missing"].as_array().is_some_and(Vec::is_empty), "{}", s["missing"]);
    assert!(field(&s, "run.failures").as_array().is_none_or(Vec::is_empty));
    assert!(s["formation"]["pairs"]["r2-r1"]["truth"]["rms_m"].is_number());
}

#[test]
fn a_lockstep_agent_killed_fails_the_run_naming_it_and_its_tick() {
    let run = Run::new(&exp01_with(&[("ticks = 1000", "ticks = 1000000")]));
    let mut child = spawn_run(&run);
    let _guard = Leftovers(vec![child.id()]);
    let r1_log = run.out().join("agent-r1.csv");
    assert!(wait_rows(&r1_log, 100, Duration::from_secs(60)), "agent r1 never logged 100 ticks");
    let _children = Leftovers(pids_of(&run, &["sim", "agent-r1", "agent-r2"]));
    kill_pid(common::pid_of(&run, "agent-r1"), Signal::SIGKILL);
    let finished = run.wait(&mut child);
    assert!(!finished.status.success(), "a run whose agent died is a failure");
    let s = summary(&finished);
    let tick = last_tick(&r1_log).expect("r1 logged rows");
    assert_eq!(outcome(&s), format!("failed: agent-r1 died of SIGKILL at tick {tick}"));
    assert_eq!(field(&s, "run.failures")[0]["cause"]["signal"], "SIGKILL");
    assert_eq!(s["partial"], true);
}

#[test]
fn a_realtime_agent_stopping_early_fails_the_run() {
    // SIGTERM: the agent stops cleanly, exit status 0, long before the stop tick.
    let config = exp01_with(&[
        ("clock = \"lockstep\"", "clock = \"realtime\""),
        ("ticks = 1000", "ticks = 300"),
    ]);
    let run = Run::new(&config);
    let mut child = spawn_run(&run);
    let _guard = Leftovers(vec![child.id()]);
    let r2_log = run.out().join("agent-r2.csv");
    assert!(wait_rows(&r2_log, 60, Duration::from_secs(60)), "agent r2 never logged 60 ticks");
    let _children = Leftovers(pids_of(&run, &["sim", "agent-r1", "agent-r2"]));
    kill_pid(common::pid_of(&run, "agent-r2"), Signal::SIGTERM);
    let finished = run.wait(&mut child);
    assert!(!finished.status.success(), "an agent that stopped early fails the run");
    let s = summary(&finished);
    let text = outcome(&s);
    assert!(
        text.starts_with("failed: agent-r2 stopped before the stop tick"),
        "{text}\n{}",
        finished.stderr
    );
    let tick = last_tick(&r2_log).expect("r2 logged rows");
    assert!(text.ends_with(&format!("at tick {tick}")), "{text}");
    assert_eq!(s["partial"], true);
    // r1 flew on to the end: only r2 is missing ticks.
    let missing = s["missing"].as_array().expect("missing");
    assert!(missing.iter().all(|m| m["robot"] == "r2"), "{missing:?}");
}

#[test]
fn a_launcher_killed_outright_takes_its_children_with_it() {
    let run = Run::new(&exp01_with(&[("ticks = 1000", "ticks = 1000000")]));
    let mut child = spawn_run(&run);
    let _guard = Leftovers(vec![child.id()]);
    assert!(
        wait_rows(&run.out().join("agent-r1.csv"), 50, Duration::from_secs(60)),
        "agent r1 never logged 50 ticks"
    );
    let pids = pids_of(&run, &["sim", "agent-r1", "agent-r2"]);
    let _children = Leftovers(pids.clone());
    kill_pid(child.id(), Signal::SIGKILL);
    let _ = child.wait();
    // The parent-death signal reaches them at once; allow for a busy machine.
    let orphans = common::wait_all_dead(&pids, Duration::from_secs(5));
    assert!(orphans.is_empty(), "children outlived a SIGKILLed launcher: {orphans:?}");
}
