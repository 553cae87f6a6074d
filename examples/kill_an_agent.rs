//! A multi-process integration test of the kind a user writes against the public API: three
//! robots fly Exp. 1's formation, robot r3's agent is killed with SIGKILL mid-run, and the test
//! asserts what the team should make of it — the run is a failure that names r3's agent and the
//! signal, the other two agents fly to the stop tick, and the report marks the metrics partial,
//! lacking r3's ticks from the one after its death to the end. Exits non-zero, saying why, if
//! not. The run is in realtime: in lockstep the world would wait for the dead robot's command.
//!
//! ```text
//! cargo run --example kill_an_agent
//! ```
//!
//! `scripts/test` runs it.

use advswarm_experiment::ClockKind;
use advswarm_experiment::outcome::{Cause, Outcome};
use advswarm_experiment::summary::MissingLog;
use advswarm_lab::runner::Runner;
use advswarm_testkit::faults::{self, Signal};
use advswarm_testkit::logs;
use advswarm_testkit::processes::{self, Leftovers};
use anyhow::{Context, ensure};
use std::time::Duration;

const TICKS: i64 = 400;
const KILL_AFTER_ROWS: usize = 120;

fn main() -> anyhow::Result<()> {
    advswarm_testkit::executable()?;
    let config = concat!(env!("CARGO_MANIFEST_DIR"), "/configs/paper/exp01.toml");
    let out = tempfile_dir()?;
    // A third robot beside the paper's two, on the complete graph.
    let third: toml::Table = toml::from_str(
        "name = \"r3\"\nposition = [1.3, -3.2, 0.7]\nyaw = 1.5707963267948966\noffset = [0.9, 0.0]",
    )?;
    let runner = Runner::from_file(config)?
        .set("experiment.ticks", TICKS)?
        .clock(ClockKind::Realtime)?
        .set("perception.source", "oracle")?
        .set("robots.2", third)?
        .set("topology.adjacency", toml::Value::try_from([[0, 1, 1], [1, 0, 1], [1, 1, 0]])?)?
        .out(out.path());
    let exp = runner.experiment()?;
    ensure!(exp.robots.len() == 3, "three robots: {:?}", exp.robots);

    let running = runner.spawn()?;
    let r3_log = running.dir().agent_csv("r3");
    ensure!(
        logs::wait_rows(&r3_log, KILL_AFTER_ROWS, Duration::from_secs(120)),
        "r3's agent logged no {KILL_AFTER_ROWS} rows in 2 min"
    );
    let pids: Vec<u32> = processes::of_run(running.dir())?.iter().map(|p| p.pid).collect();
    let _leftovers = Leftovers(pids.clone());
    faults::signal_process(running.dir(), "agent-r3", Signal::SIGKILL, Duration::from_secs(5))?;
    let finished = running.wait()?;

    // The run failed, and says who and how.
    let Outcome::Failed(failure) = finished.outcome() else {
        anyhow::bail!("a run with a killed agent is a failure, not {}", finished.outcome())
    };
    ensure!(failure.process == "agent-r3", "the failure names {}", failure.process);
    ensure!(
        failure.cause == Cause::Signal { signal: "SIGKILL".into() },
        "the cause is {}",
        failure.cause
    );
    ensure!(finished.failures().len() == 1, "one failure only: {:?}", finished.failures());
    // The other two flew on to the stop tick.
    for robot in ["r1", "r2"] {
        let rows = finished.log_of(robot)?;
        let last = rows.last().map(|r| r.tick).context("no rows")?;
        ensure!(
            last + 1 + exp.end_slack_ticks() >= TICKS as u64,
            "{robot} stopped at tick {last} of {TICKS}"
        );
    }
    // The metrics are partial, lacking r3's ticks from the one after its death to the end.
    let died_at = failure.tick.context("r3 died before its first tick")?;
    let summary = &finished.summary;
    ensure!(summary.partial, "the summary is not marked partial");
    let r3 = summary
        .missing
        .iter()
        .find(|m| m.robot == "r3" && m.log == MissingLog::Agent)
        .with_context(|| format!("r3's lost ticks are not named: {:?}", summary.missing))?;
    let lost = r3.ranges.last().context("no range")?;
    ensure!(
        r3.ranges[0][0] == died_at + 1 && lost[1] + 1 + exp.end_slack_ticks() >= TICKS as u64,
        "r3 lacks {:?}, not its ticks after {died_at}",
        r3.ranges
    );
    ensure!(died_at + 1 >= KILL_AFTER_ROWS as u64, "r3 died at tick {died_at}");
    ensure!(processes::wait_all_dead(&pids, Duration::from_secs(10)).is_empty(), "processes left");
    println!(
        "ok: agent-r3 killed at tick {died_at}; r1 and r2 flew {TICKS} ticks; the run failed: {}",
        finished.outcome()
    );
    Ok(())
}

/// A fresh directory under the system's temporary directory, removed when dropped.
fn tempfile_dir() -> anyhow::Result<tempfile::TempDir> {
    tempfile::Builder::new().prefix("advswarm-kill-").tempdir().context("no temporary directory")
}
