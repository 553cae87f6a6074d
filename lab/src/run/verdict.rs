//! Whether each process of a run did its part: the [`Failure`]s the launcher records while it
//! watches (a death, an early exit) and the ones it reads from the logs afterwards (an agent
//! whose log stops short of the stop tick, a simulator that never reached it), joined into the
//! run's [`Outcome`].
//!
//! The tick a failure names is the last row of the process's own CSV log: what it really got
//! through, not where the run's clock was when the launcher noticed.

use advswarm_experiment::Experiment;
use advswarm_experiment::outcome::{Cause, Failure, Outcome};
use advswarm_experiment::role::Role;
use advswarm_experiment::rundir::RunDir;
use std::os::unix::process::ExitStatusExt;
use std::path::Path;
use std::process::ExitStatus;

/// The failures of one run, at most one per process (the first found: a death, not the
/// short log that follows from it).
#[derive(Debug, Default)]
pub struct Verdict {
    failures: Vec<Failure>,
}

impl Verdict {
    /// Records `failure` unless its process has failed already.
    pub fn add(&mut self, failure: Failure) {
        if !self.failures.iter().any(|f| f.process == failure.process) {
            self.failures.push(failure);
        }
    }

    /// Whether `process` has failed.
    #[cfg(test)] // the launcher reads the outcome; the tests ask per process
    pub fn has(&self, process: &str) -> bool {
        self.failures.iter().any(|f| f.process == process)
    }

    /// The outcome and every failure: failed (naming the first) if any process failed, else
    /// interrupted if a signal ended the run, else `otherwise`.
    pub fn outcome(self, interrupted: Option<&str>, otherwise: Outcome) -> (Outcome, Vec<Failure>) {
        let outcome = match (self.failures.first(), interrupted) {
            (Some(first), _) => Outcome::Failed(first.clone()),
            (None, Some(signal)) => Outcome::Interrupted { signal: signal.to_owned() },
            (None, None) => otherwise,
        };
        (outcome, self.failures)
    }
}

/// Why an exit status is a failure: the signal or the non-zero code; `None` for success.
pub fn exit_cause(status: ExitStatus) -> Option<Cause> {
    if status.success() {
        return None;
    }
    if let Some(n) = status.signal() {
        let signal = nix::sys::signal::Signal::try_from(n)
            .map_or_else(|_| format!("signal {n}"), |s| s.as_str().to_owned());
        return Some(Cause::Signal { signal });
    }
    // Neither a signal nor a code cannot happen on Unix; say so rather than invent one.
    Some(status.code().map_or_else(
        || Cause::Error { message: format!("ended with {status}") },
        |code| Cause::Exit { code },
    ))
}

/// The largest value in the `tick` column of a CSV log; `None` without the file, the column or
/// a row. A torn last row (a process killed mid-write) is skipped with every other bad row.
pub fn last_tick(path: &Path) -> Option<u64> {
    let mut reader = csv::ReaderBuilder::new().flexible(true).from_path(path).ok()?;
    let column = reader.headers().ok()?.iter().position(|h| h == "tick")?;
    reader.records().filter_map(|r| r.ok()?.get(column)?.parse::<u64>().ok()).max()
}

/// Every value of the `tick` column of a CSV log (empty without the file or the column).
fn logged_ticks(path: &Path) -> std::collections::BTreeSet<u64> {
    let Ok(mut reader) = csv::ReaderBuilder::new().flexible(true).from_path(path) else {
        return Default::default();
    };
    let Some(column) = reader.headers().ok().and_then(|h| h.iter().position(|h| h == "tick"))
    else {
        return Default::default();
    };
    reader.records().filter_map(|r| r.ok()?.get(column)?.parse::<u64>().ok()).collect()
}

/// Of a run whose processes all did their part: the robots that missed (did not log) more of
/// the plan's ticks than `[experiment] max_missed_fraction` allows, in one line; `None` when
/// none did. The ticks a `[[faults]]` entry silences are the plan's, not missed; nor are the
/// last ticks the stop may overtake ([`reached_end`]'s slack). When a robot's ticks are its
/// camera's frames (`Experiment::frame_ticks` > 1), the ticks between two frames are not
/// missed: only the ticks of a gap beyond that spacing are.
pub fn degraded(run: &RunDir, exp: &Experiment) -> Option<String> {
    let ticks = exp.experiment.ticks;
    let limit = exp.experiment.max_missed_fraction;
    let plan = exp.fault_plan();
    let slack = 1 + exp.end_slack_ticks().max(1);
    let allowed_gap = exp.frame_ticks().saturating_sub(1);
    let mut over = Vec::new();
    for (i, r) in exp.robots.iter().enumerate() {
        let end = plan.crash_tick(i).map_or(ticks, |c| c.min(ticks)).saturating_sub(slack);
        // The ticks accounted for: logged, or silenced by the plan.
        let mut seen = logged_ticks(&run.agent_csv(&r.name));
        let silent: Vec<u64> = (0..end).filter(|&k| plan.silent(k, i)).collect();
        seen.extend(&silent);
        let due = end - silent.len() as u64;
        let mut missed = 0;
        let mut next = 0; // the first tick not yet accounted for
        for &k in seen.range(..end).chain(std::iter::once(&end)) {
            missed += (k - next).saturating_sub(allowed_gap);
            next = k + 1;
        }
        if due > 0 && missed as f64 > limit * due as f64 {
            over.push(format!(
                "{} missed {missed} of {due} ticks ({:.1} %)",
                r.name,
                100.0 * missed as f64 / due as f64
            ));
        }
    }
    (!over.is_empty()).then(|| {
        format!("{}, more than [experiment] max_missed_fraction = {limit} allows", over.join(", "))
    })
}

/// The last tick `role` logged: the agent's own CSV, the simulator's truth, the attacker's
/// attack logs (all targets, either level); for a process that logs no ticks (a lab router),
/// the last tick of the run's `clock`.
pub fn tick_of(run: &RunDir, exp: &Experiment, role: &Role, clock: Option<u64>) -> Option<u64> {
    match role {
        // An agent of another program: the launcher's log of it while the run goes on.
        Role::Agent(robot) => last_tick(&run.agent_csv(robot.as_str()))
            .or_else(|| last_tick(&run.bus_csv(robot.as_str()))),
        Role::Sim => last_tick(&run.truth_csv()),
        Role::Attacker => exp
            .robots
            .iter()
            .flat_map(|r| [run.attack_csv(&r.name), run.image_attack_csv(&r.name)])
            .filter_map(|path| last_tick(&path))
            .max(),
        Role::Coordinator | Role::Observer | Role::Router(_) | Role::Proxy(_) => clock,
    }
}

/// Whether a log whose last tick is `last` reached the end of `ticks` ticks, within one tick
/// (a realtime agent may see the stop before the last tick's detections) and `slack` ticks
/// more (`Experiment::end_slack_ticks`: the frames in flight when a robot's ticks are its
/// camera's).
pub fn reached_end(last: Option<u64>, ticks: u64, slack: u64) -> bool {
    last.is_some_and(|k| k.saturating_add(1 + slack.max(1)) >= ticks)
}

/// The failures the logs show once every process has exited: an agent whose log stops short
/// of the stop tick, a simulator whose truth does (it logs every tick, so no tolerance).
pub fn from_logs(run: &RunDir, exp: &Experiment) -> Vec<Failure> {
    let ticks = exp.experiment.ticks;
    let stopped = Cause::StoppedEarly { expected_ticks: ticks };
    let mut out = Vec::new();
    // A flight has no simulator (its truth, if any, comes from outside).
    if Role::clock_owner(exp) == Role::Sim {
        let sim = last_tick(&run.truth_csv());
        if sim.is_none_or(|k| k.saturating_add(1) < ticks) {
            out.push(Failure::new(Role::Sim.name(), sim, stopped.clone()));
        }
    }
    for (i, r) in exp.robots.iter().enumerate() {
        let last = last_tick(&run.agent_csv(&r.name));
        // A planned crash (`[[faults]]`) ends the robot's log at its tick.
        let end = exp.fault_plan().crash_tick(i).map_or(ticks, |c| c.min(ticks));
        if end > 0 && !reached_end(last, end, exp.end_slack_ticks()) {
            out.push(Failure::new(
                advswarm_experiment::role::agent_process(&r.name),
                last,
                stopped.clone(),
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_robot_missing_more_than_the_fraction_of_its_ticks_degrades_the_run() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/paper/exp01.toml");
        let mut config = advswarm_experiment::ExperimentConfig::read(&root).unwrap();
        config.experiment.ticks = 200;
        let exp = Experiment::from_config(config.clone()).unwrap();
        let dir = tempfile::TempDir::new().unwrap();
        let run = RunDir::new(dir.path());
        let log = |robot: &str, ticks: &mut dyn Iterator<Item = u64>| {
            let rows: String = ticks.map(|k| format!("{robot},{k}\n")).collect();
            std::fs::write(run.agent_csv(robot), format!("robot,tick\n{rows}")).unwrap();
        };
        log("r1", &mut (0..200));
        log("r2", &mut (0..50).chain(60..200));
        // The stop may overtake the last two ticks: 198 are due; r2 lacks 10 of them.
        let said = degraded(&run, &exp).expect("degraded");
        assert_eq!(
            said,
            "r2 missed 10 of 198 ticks (5.1 %), more than [experiment] max_missed_fraction = 0.01 \
             allows"
        );
        // One tick short is within 1 %; ticks a planned pause silences are not missed.
        log("r2", &mut (0..200).filter(|&k| k != 7));
        assert_eq!(degraded(&run, &exp), None);
        let mut paused = config;
        paused.faults = toml::from_str::<toml::Table>(
            "f = [{ kind = \"pause\", robot = \"r2\", from_tick = 50, for_ticks = 10 }]",
        )
        .unwrap()["f"]
            .clone()
            .try_into()
            .unwrap();
        log("r2", &mut (0..50).chain(60..200));
        assert_eq!(degraded(&run, &Experiment::from_config(paused).unwrap()), None);
    }
    use std::os::unix::process::ExitStatusExt;

    #[test]
    fn exit_statuses_name_the_signal_or_the_code() {
        assert_eq!(exit_cause(ExitStatus::from_raw(0)), None);
        assert_eq!(
            exit_cause(ExitStatus::from_raw(9)),
            Some(Cause::Signal { signal: "SIGKILL".into() })
        );
        // A wait status of exit code 3 is 3 << 8.
        assert_eq!(exit_cause(ExitStatus::from_raw(3 << 8)), Some(Cause::Exit { code: 3 }));
    }

    #[test]
    fn the_last_tick_survives_a_torn_row_and_a_missing_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("agent-r1.csv");
        assert_eq!(last_tick(&path), None);
        std::fs::write(&path, "robot,tick,t\nr1,0,0.0\nr1,1,0.035\nr1,2,0.0").unwrap();
        assert_eq!(last_tick(&path), Some(2));
        std::fs::write(&path, "robot,tick,t\nr1,0,0.0\nr1,1,0.035\nr1,").unwrap();
        assert_eq!(last_tick(&path), Some(1));
        std::fs::write(&path, "robot,tick,t\n").unwrap();
        assert_eq!(last_tick(&path), None);
    }

    #[test]
    fn one_tick_short_is_the_end_two_are_not() {
        assert!(reached_end(Some(299), 300, 1) && reached_end(Some(298), 300, 1));
        assert!(!reached_end(Some(297), 300, 1) && !reached_end(None, 300, 1));
        assert!(reached_end(Some(0), 1, 1));
        // A slack of 50 ticks (a camera-paced robot on a 50 Hz clock): 51 short is the end.
        assert!(reached_end(Some(249), 300, 50) && !reached_end(Some(248), 300, 50));
    }

    #[test]
    fn the_first_failure_of_a_process_is_kept_and_named() {
        let mut v = Verdict::default();
        let killed =
            Failure::new("agent-r2", Some(252), Cause::Signal { signal: "SIGKILL".into() });
        v.add(killed.clone());
        v.add(Failure::new("agent-r2", Some(252), Cause::StoppedEarly { expected_ticks: 300 }));
        assert!(v.has("agent-r2") && !v.has("sim"));
        let (outcome, failures) = v.outcome(Some("SIGTERM"), Outcome::Completed);
        assert_eq!((outcome, failures), (Outcome::Failed(killed.clone()), vec![killed]));
        let (outcome, _) = Verdict::default().outcome(Some("SIGINT"), Outcome::Completed);
        assert_eq!(outcome, Outcome::Interrupted { signal: "SIGINT".into() });
    }
}
