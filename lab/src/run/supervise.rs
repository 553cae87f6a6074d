//! The launcher's watch over a running experiment: what it hears of the simulator's clock
//! ([`RunWatch`], this run's only), progress on the terminal, and how supervision ends ([`Ended`]):
//! the stop tick, a failed process (lockstep ends at once; realtime records it and flies on), or
//! a signal to the launcher.

use super::lab;
use super::process::Child;
use super::verdict::{self, Verdict};
use crate::progress::Progress;
use advswarm_bus::Inbound;
use advswarm_experiment::outcome::{Cause, Failure};
use advswarm_experiment::role::Role;
use advswarm_experiment::rundir::RunDir;
use advswarm_experiment::{ClockKind, Experiment};
use advswarm_protocol::Clock;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// After the simulator is done, how long agents get to see the stop tick and exit.
pub(super) const AGENT_EXIT_GRACE: Duration = Duration::from_secs(10);

/// What the launcher heard of the simulator's clock.
#[derive(Debug, Default)]
pub(super) struct RunWatch {
    /// This run's nonce: another run's clock on the same router is not this run's.
    pub run: u64,
    /// The last tick published (not the stop tick).
    pub tick: Option<u64>,
    /// Whether the stop tick was published.
    pub stopped: bool,
}

impl RunWatch {
    /// Takes in one clock sample; returns it unless it is the stop or does not decode.
    pub fn hear(&mut self, payload: &[u8]) -> Option<Clock> {
        let c = advswarm_protocol::decode::<Clock>(payload).ok()?;
        if c.header.run != self.run {
            return None;
        }
        if c.stop {
            self.stopped = true;
            return None;
        }
        self.tick = Some(self.tick.map_or(c.tick, |t| t.max(c.tick)));
        Some(c)
    }
}

/// Why supervision ended.
pub(super) enum Ended {
    /// The simulator exited on its own and every agent after it (or was given up on).
    Done,
    /// A failure ended the run before that (lockstep, or the simulator itself).
    Failed,
    /// A signal to the launcher.
    Interrupted(&'static str),
}

/// The launcher's watch over a running experiment.
pub(super) struct Supervisor<'a> {
    pub exp: &'a Experiment,
    pub run: &'a RunDir,
    pub watch: &'a mut RunWatch,
    pub verdict: &'a mut Verdict,
    pub verbose: bool,
    /// The ticks' bar (or plain lines) while supervising, when `verbose`.
    pub progress: Option<Progress>,
    /// Realtime: how far each crash or pause of `[[faults]]` has gone (begun, ended).
    pub agent_faults: Vec<(bool, bool)>,
    /// The tokens of the agents the launcher does not build in.
    pub outsiders: &'a mut super::outside::Outsiders,
}

impl Supervisor<'_> {
    /// Waits for the run to finish, printing progress. Lockstep: any process that fails ends
    /// the run. Realtime: an agent or the attacker that dies (or stops early) is reported and
    /// recorded as a failure, and the others go on; the simulator ends the run.
    pub async fn supervise(
        &mut self,
        children: &mut [Child],
        clock_rx: &mut mpsc::UnboundedReceiver<Inbound<()>>,
        mut lab: Option<&mut lab::LabRun>,
    ) -> anyhow::Result<Ended> {
        let exp = self.exp;
        let ticks = exp.experiment.ticks;
        if self.verbose {
            self.progress = Some(Progress::new(ticks, "ticks"));
        }
        let mut signal = std::pin::pin!(launcher_signal());
        let mut sim_done_at: Option<Instant> = None;
        let lockstep = exp.experiment.clock == ClockKind::Lockstep;
        loop {
            tokio::select! {
                msg = clock_rx.recv() => {
                    if let Some(m) = msg
                        && let Some(c) = self.watch.hear(&m.payload.to_bytes())
                    {
                        if !lockstep {
                            self.agent_faults(children, c.tick);
                        }
                        if let Some(l) = lab.as_deref_mut() {
                            // The real links follow σ(t); faults are injected on the run's clock.
                            l.follow(exp, c.tick, c.t_s)?;
                            if l.faults(c.t_s)? {
                                write_processes(self.run, children, Some(l))?;
                            }
                        }
                        if let Some(p) = self.progress.as_mut()
                            && let Some(line) = p.set(c.tick + 1, || format!("t = {:.2} s", c.t_s))
                        {
                            eprintln!("  tick {}/{ticks} ({line})", c.tick + 1);
                        }
                    }
                }
                name = &mut signal => return Ok(Ended::Interrupted(name)),
                _ = tokio::time::sleep(Duration::from_millis(100)) => {}
            }
            for child in children.iter_mut() {
                if child.reported {
                    continue;
                }
                let Some(status) = child.poll()? else { continue };
                child.reported = true;
                // The stop tick may be waiting in the channel: an agent that exits on it must
                // not be judged before the launcher has heard it.
                while let Ok(m) = clock_rx.try_recv() {
                    self.watch.hear(&m.payload.to_bytes());
                }
                let owner = child.role == Role::clock_owner(self.exp);
                if owner && status.success() {
                    sim_done_at = Some(Instant::now());
                } else if self.on_exit(child, status) && (lockstep || owner) {
                    return Ok(Ended::Failed);
                }
            }
            let departed = self.outsiders.departed();
            if !departed.is_empty() {
                // The stop tick goes out before an agent leaves on it.
                while let Ok(m) = clock_rx.try_recv() {
                    self.watch.hear(&m.payload.to_bytes());
                }
            }
            for i in departed.into_iter().filter(|_| !self.watch.stopped) {
                let robot = exp.robot_id(i).as_str();
                let name = advswarm_experiment::role::agent_process(robot);
                let tick =
                    verdict::tick_of(self.run, exp, &Role::Agent(exp.robot_id(i).clone()), None);
                self.say(&format!("{robot}'s external agent left the run (its token went away)"));
                self.verdict.add(Failure::new(name, tick, Cause::Left));
                if lockstep {
                    return Ok(Ended::Failed);
                }
            }
            if let Some(l) = lab.as_deref_mut()
                && let Some((role, status, report)) = l.unexpected_death()
            {
                self.say(&report);
                // A lab router that exits at all, even with status 0, was not asked to.
                let cause = verdict::exit_cause(status)
                    .unwrap_or(Cause::StoppedEarly { expected_ticks: ticks });
                self.verdict.add(Failure::new(role.name(), self.watch.tick, cause));
                if lockstep {
                    return Ok(Ended::Failed);
                }
            }
            let running: Vec<&Child> = children
                .iter()
                .filter(|c| matches!(c.role, Role::Agent(_)) && c.running())
                .collect();
            if let Some(at) = sim_done_at {
                if running.is_empty() {
                    return Ok(Ended::Done);
                }
                if at.elapsed() > AGENT_EXIT_GRACE {
                    let grace_s = AGENT_EXIT_GRACE.as_secs();
                    for c in running {
                        let tick = child_tick(self.run, exp, c, self.watch.tick);
                        self.say(&format!(
                            "{} did not stop {grace_s} s after the simulator finished",
                            c.name
                        ));
                        self.verdict.add(Failure::new(
                            c.name.clone(),
                            tick,
                            Cause::DidNotStop { grace_s },
                        ));
                    }
                    return Ok(Ended::Done);
                }
            }
        }
    }

    /// Realtime `[[faults]]` on agents' processes, on the run's clock (tick `tick` heard): a
    /// crash is SIGKILL, a pause SIGSTOP at its start and SIGCONT at its end.
    fn agent_faults(&mut self, children: &mut [Child], tick: u64) {
        use advswarm_experiment::faults::Cut;
        let plan = self.exp.fault_plan();
        self.agent_faults.resize(plan.faults.len(), (false, false));
        for (i, (f, r)) in plan.on_agents().enumerate() {
            let robot = self.exp.robot_id(r);
            let Some(child) = children.iter_mut().find(|c| c.robots.contains(robot)) else {
                continue;
            };
            let (begun, ended) = self.agent_faults[i];
            let line = if !begun && tick >= f.from_tick {
                self.agent_faults[i].0 = true;
                match f.cut {
                    Cut::Crash(_) => {
                        child.kill_now();
                        format!("tick {tick}: {}: killed {} (a planned crash)", f.name, child.name)
                    }
                    _ => {
                        child.pause(true);
                        format!("tick {tick}: {}: stopped {} (SIGSTOP)", f.name, child.name)
                    }
                }
            } else if begun && !ended && tick >= f.until_tick && matches!(f.cut, Cut::Pause(_)) {
                self.agent_faults[i].1 = true;
                child.pause(false);
                format!("tick {tick}: {}: continued {} (SIGCONT)", f.name, child.name)
            } else {
                continue;
            };
            self.say(&line);
        }
    }

    /// Prints a line above the ticks' bar, or on stderr.
    fn say(&self, text: &str) {
        match &self.progress {
            Some(p) => p.line(text),
            None => eprintln!("{text}"),
        }
    }

    /// A child other than a finished simulator exited: records a failure if it died (a
    /// signal or a non-zero status) or left before the stop tick; returns whether it failed.
    fn on_exit(&mut self, child: &Child, status: std::process::ExitStatus) -> bool {
        let tick = child_tick(self.run, self.exp, child, self.watch.tick);
        // A planned crash (`[[faults]]`): killed by the launcher in realtime, gone at its tick
        // of its own accord in lockstep.
        let crashed = |r: &advswarm_protocol::RobotId| {
            self.exp.robot_index(r.as_str()).and_then(|i| self.exp.fault_plan().crash_tick(i))
        };
        if child.killed_on_purpose() {
            return false;
        }
        if status.success()
            && !child.robots.is_empty()
            && child
                .robots
                .iter()
                .all(|r| crashed(r).is_some_and(|c| tick.map_or(0, |t| t + 1) >= c))
        {
            return false;
        }
        let cause = match verdict::exit_cause(status) {
            Some(cause) => {
                self.say(&child.death_report(status));
                cause
            }
            // Status 0 is a failure only before the end: an agent or the attacker leaves on
            // the stop tick, and one that left earlier stopped doing its part.
            None if self.watch.stopped
                || verdict::reached_end(
                    tick,
                    self.exp.experiment.ticks,
                    self.exp.end_slack_ticks(),
                ) =>
            {
                return false;
            }
            None => {
                self.say(&format!("{} stopped before the stop tick", child.name));
                Cause::StoppedEarly { expected_ticks: self.exp.experiment.ticks }
            }
        };
        self.verdict.add(Failure::new(child.name.clone(), tick, cause));
        true
    }
}

/// The last tick a child logged: for a host of several agents the least of its robots' (the
/// one furthest behind).
fn child_tick(run: &RunDir, exp: &Experiment, child: &Child, clock: Option<u64>) -> Option<u64> {
    match child.robots.as_slice() {
        [_, _, ..] => child
            .robots
            .iter()
            .map(|r| verdict::last_tick(&run.agent_csv(r.as_str())))
            .collect::<Option<Vec<u64>>>()?
            .into_iter()
            .min(),
        _ => verdict::tick_of(run, exp, &child.role, clock),
    }
}

/// Resolves on SIGINT, SIGTERM or SIGHUP to the launcher, with the signal's name.
pub(crate) async fn launcher_signal() -> &'static str {
    use tokio::signal::unix::{SignalKind, signal};
    match (
        signal(SignalKind::interrupt()),
        signal(SignalKind::terminate()),
        signal(SignalKind::hangup()),
    ) {
        (Ok(mut int), Ok(mut term), Ok(mut hup)) => tokio::select! {
            _ = int.recv() => "SIGINT",
            _ = term.recv() => "SIGTERM",
            _ = hup.recv() => "SIGHUP",
        },
        // Without handlers a signal kills the launcher, and the children die with it
        // (their parent-death signal); the run still ends on its own.
        _ => std::future::pending().await,
    }
}

/// Writes `processes.json`: every process running for the run, the lab's too. Written once the
/// children are spawned, and again when the lab restarts a router, so that whoever watches the
/// run (or makes sure none of it is left) knows the new router's pid rather than the dead one's.
pub(super) fn write_processes(
    run: &RunDir,
    children: &[Child],
    lab: Option<&lab::LabRun>,
) -> anyhow::Result<()> {
    let mut pids: Vec<_> = children.iter().map(Child::status).collect();
    if let Some(l) = lab {
        pids.extend(l.children.iter().map(Child::status));
    }
    advswarm_experiment::rundir::write_json(&run.processes_json(), &pids)
}
