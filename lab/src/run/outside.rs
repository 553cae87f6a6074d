//! Agents that are not built in (`[[robots]] agent`): what `run.json` tells them to join, the
//! wait for them to come (their liveliness tokens) before the simulator starts, and the watch
//! over an external one, which no process of the launcher's runs: its token going away before
//! the stop tick is its death.

use super::process::{Child, CommonArgs};
use advswarm_bus::Inbound;
use advswarm_experiment::Experiment;
use advswarm_experiment::outcome::{Cause, Failure};
use advswarm_experiment::robots::AgentProgram;
use advswarm_experiment::role::{Role, agent_process};
use advswarm_experiment::stats::{JoinAgent, JoinInfo};
use advswarm_protocol::Key;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use zenoh::sample::SampleKind;

/// `run.json` → `join`: everything an agent of another program needs; `None` when every agent
/// is built in.
pub(super) fn join_info(exp: &Experiment, common: &CommonArgs) -> Option<JoinInfo> {
    let text = |s: &std::ffi::OsString| s.to_string_lossy().into_owned();
    // Whoever starts an external agent may be anywhere: every path absolute.
    let absolute = |p: &std::path::Path| std::path::absolute(p).unwrap_or_else(|_| p.to_owned());
    let common = &CommonArgs {
        config: absolute(&common.config),
        out: absolute(&common.out),
        credentials: common.credentials.as_deref().map(absolute),
        ..common.clone()
    };
    let agents: Vec<JoinAgent> = exp
        .outside_agents()
        .map(|(i, program)| {
            let robot = exp.robot_id(i);
            let credentials = common.credentials.as_ref().map(|dir| {
                let layout = advswarm_bus::security::layout::Layout::new(dir);
                layout.role_dir(&Role::Agent(robot.clone())).to_string_lossy().into_owned()
            });
            JoinAgent {
                robot: robot.as_str().to_owned(),
                program: program.describe(),
                token: Key::alive(exp.swarm().clone(), robot.clone(), common.run_id).to_string(),
                credentials,
                args: common.agent_args(robot).iter().map(text).collect(),
            }
        })
        .collect();
    if agents.is_empty() {
        return None;
    }
    Some(JoinInfo {
        swarm: exp.swarm().as_str().to_owned(),
        connect: common.connect.iter().map(|e| exp.security.mode.endpoint(e)).collect(),
        clock: exp.experiment.clock.as_str().to_owned(),
        tick_s: exp.tick_s(),
        ticks: exp.experiment.ticks,
        config: common.config.to_string_lossy().into_owned(),
        out: common.out.to_string_lossy().into_owned(),
        security: exp.security.mode.as_str().to_owned(),
        agents,
    })
}

/// The lines the launcher prints for each external agent: what to start, where.
pub(super) fn join_lines(join: &JoinInfo, exp: &Experiment, run_json: &std::path::Path) -> String {
    let wait = exp.agent.external_wait_s;
    let mut lines = Vec::new();
    for a in join.agents.iter().filter(|a| a.program == "external") {
        lines.push(format!(
            "waiting up to {wait} s for {}'s external agent (its token {}); start it with:\n  \
             <your agent> {}{}\n  (everything it needs is in {}, under \"join\")",
            a.robot,
            a.token,
            a.args.join(" "),
            a.credentials.as_ref().map_or(String::new(), |c| format!("\n  credentials: {c}")),
            run_json.display()
        ));
    }
    lines.join("\n")
}

/// The liveliness of every robot whose agent is not built in.
pub(super) struct Outsiders {
    /// Robot index and whether its agent is external, per tag.
    robots: Vec<(usize, bool)>,
    /// Whether each one's token is up.
    up: Vec<bool>,
    /// Whether each one ever joined (so that its token going is a departure).
    joined: Vec<bool>,
    rx: mpsc::UnboundedReceiver<Inbound<usize>>,
    /// The run whose tokens these are.
    run: u64,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
}

impl Outsiders {
    /// Subscribes to their tokens (history: those already declared come first).
    pub async fn watch(
        exp: &Experiment,
        session: &zenoh::Session,
        run: u64,
    ) -> anyhow::Result<Self> {
        let (tx, rx) = mpsc::unbounded_channel();
        let mut robots = Vec::new();
        let mut subscribers = Vec::new();
        for (n, (i, program)) in exp.outside_agents().enumerate() {
            let key = Key::alive(exp.swarm().clone(), exp.robot_id(i).clone(), run).to_key_expr();
            subscribers
                .push(advswarm_bus::subscribe_liveliness(session, key, n, tx.clone()).await?);
            robots.push((i, matches!(program, AgentProgram::External)));
        }
        let n = robots.len();
        Ok(Self {
            robots,
            up: vec![false; n],
            joined: vec![false; n],
            rx,
            run,
            _subscribers: subscribers,
        })
    }

    fn take(&mut self, m: Inbound<usize>) {
        let up = m.kind == SampleKind::Put;
        self.up[m.tag] = up;
        self.joined[m.tag] |= up;
    }

    /// Waits until every one's token is up, at most `[agent] external_wait_s`: `Ok(None)` when
    /// they all came, `Ok(Some(failure))` naming the first missing one (or a command agent that
    /// exited meanwhile), `Err(signal)` when `signal` (the launcher's) resolves first.
    pub async fn wait(
        &mut self,
        exp: &Experiment,
        children: &mut [Child],
        signal: impl Future<Output = &'static str>,
    ) -> Result<Option<Failure>, &'static str> {
        // Validated at load: in (0, 86400] s.
        let wait = Duration::try_from_secs_f64(exp.agent.external_wait_s).unwrap_or(Duration::MAX);
        let started = Instant::now();
        let mut signal = std::pin::pin!(signal);
        loop {
            while let Ok(m) = self.rx.try_recv() {
                self.take(m);
            }
            let missing: Vec<usize> = (0..self.robots.len()).filter(|&n| !self.up[n]).collect();
            let Some(&first) = missing.first() else { return Ok(None) };
            // A command agent that died before it joined: say so now, not after the wait.
            for child in children.iter_mut() {
                if let Ok(Some(status)) = child.poll()
                    && let Role::Agent(_) = child.role
                    && !child.reported
                {
                    child.reported = true;
                    eprintln!("{}", child.death_report(status));
                    let cause = super::verdict::exit_cause(status)
                        .unwrap_or(Cause::StoppedEarly { expected_ticks: exp.experiment.ticks });
                    return Ok(Some(Failure::new(child.name.clone(), None, cause)));
                }
            }
            if started.elapsed() >= wait {
                let (i, _) = self.robots[first];
                let robot = exp.robot_id(i);
                let key = Key::alive(exp.swarm().clone(), robot.clone(), self.run).to_string();
                let waited_ms = u64::try_from(wait.as_millis()).unwrap_or(u64::MAX);
                return Ok(Some(Failure::new(
                    agent_process(robot.as_str()),
                    None,
                    Cause::NeverJoined { key, waited_ms },
                )));
            }
            tokio::select! {
                name = &mut signal => return Err(name),
                m = self.rx.recv() => if let Some(m) = m { self.take(m) },
                () = tokio::time::sleep(Duration::from_millis(50)) => {}
            }
        }
    }

    /// The external agents whose tokens went away since the last call (robot indices): no
    /// process of the launcher's tells of their death otherwise.
    pub fn departed(&mut self) -> Vec<usize> {
        let mut gone = Vec::new();
        while let Ok(m) = self.rx.try_recv() {
            let n = m.tag;
            let was = self.joined[n];
            self.take(m);
            let (i, external) = self.robots[n];
            if external && was && !self.up[n] {
                gone.push(i);
            }
        }
        gone
    }
}
