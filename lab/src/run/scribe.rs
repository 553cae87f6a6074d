//! The log of a robot whose agent is another program (`[[robots]] agent`): the launcher's
//! router hears everything such an agent publishes, and writes from its `state`, `telemetry`
//! and `cmd` the rows a built-in agent writes itself (`bus-<robot>.csv`, which becomes
//! `agent-<robot>.csv` unless the program left one of its own), so that the report, the
//! figures and the paper's tables cover the robot like any other. On the way it judges the
//! messages by the agent contract (docs/wire.md, "Writing an agent") and counts what breaks it
//! (`bus-<robot>.stats.json`).
//!
//! What only the agent knows is left empty: the box it took, its neighbours, its alarms. The
//! truth columns are filled from `truth.csv` as for every robot.

use advswarm_bus::Inbound;
use advswarm_experiment::rundir::RunDir;
use advswarm_experiment::runlog::{
    Association, Control, Estimate, Heard, LinkUse, LogRow, RowWriter, Uncertainty,
};
use advswarm_experiment::stats::{ContractStats, DropReason};
use advswarm_experiment::{ClockKind, Experiment};
use advswarm_protocol::{Clock, Command, Key, State, Telemetry, Topic};
use anyhow::Context;
use std::collections::BTreeMap;
use tokio::sync::mpsc;

/// What a message is for the scribe: the robot it is about (an index into its books) and its
/// topic; the clock is every robot's.
#[derive(Debug, Clone, Copy)]
enum Tag {
    Clock,
    Robot(usize, Topic),
}

/// The launcher's scribe: subscribed before any process starts, finished after every one has
/// exited.
pub(super) struct Scribe {
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    task: tokio::task::JoinHandle<anyhow::Result<Vec<Book>>>,
}

/// σ(t) and the team's names in order: whom each robot's lockstep ticks wait for.
type HeardPlan = (advswarm_experiment::topology::Schedule, Vec<String>);

/// One robot's rows and counts.
struct Book {
    robot: String,
    log: RowWriter,
    /// Ticks with a state (and maybe telemetry) waiting for their command.
    pending: BTreeMap<u64, (State, Option<Telemetry>)>,
    /// The newest tick logged, and its state and command (a resend must be the same).
    last: Option<(u64, State, Command)>,
    stats: ContractStats,
    lockstep: bool,
    /// Lockstep: the robot's index and the neighbours σ(t) gives it, by segment. A lockstep
    /// tick runs only once every neighbour's state of k − 1 is in (and the medium and faults,
    /// which could hold one back, are the built-in agents' alone), so these are what it heard.
    heard_plan: Option<(usize, std::sync::Arc<HeardPlan>)>,
}

impl Scribe {
    /// Subscribes to the `state`, `telemetry` and `cmd` of every robot whose agent is not
    /// built in, and to the clock; `None` when every agent is built in.
    pub async fn start(
        exp: &Experiment,
        run: &RunDir,
        session: &zenoh::Session,
        run_id: u64,
    ) -> anyhow::Result<Option<Self>> {
        let robots: Vec<usize> = exp.outside_agents().map(|(i, _)| i).collect();
        if robots.is_empty() {
            return Ok(None);
        }
        let (tx, rx) = mpsc::unbounded_channel();
        let swarm = exp.swarm().clone();
        let mut subscribers = Vec::new();
        let clock = Key::clock(swarm.clone()).to_key_expr();
        subscribers.push(advswarm_bus::subscribe(session, clock, Tag::Clock, tx.clone()).await?);
        let lockstep = exp.experiment.clock == ClockKind::Lockstep;
        let plan = std::sync::Arc::new((
            exp.schedule().clone(),
            exp.robot_ids().iter().map(|r| r.as_str().to_owned()).collect::<Vec<_>>(),
        ));
        let mut books = Vec::new();
        for (n, &i) in robots.iter().enumerate() {
            let robot = exp.robot_id(i).clone();
            for topic in [Topic::State, Topic::Telemetry, Topic::Cmd] {
                let key = Key::per_robot(swarm.clone(), robot.clone(), topic)?.to_key_expr();
                let tag = Tag::Robot(n, topic);
                subscribers.push(advswarm_bus::subscribe(session, key, tag, tx.clone()).await?);
            }
            books.push(Book {
                robot: robot.as_str().to_owned(),
                log: RowWriter::create(&run.bus_csv(robot.as_str()))?,
                pending: BTreeMap::new(),
                last: None,
                stats: ContractStats { robot: robot.as_str().to_owned(), ..Default::default() },
                lockstep,
                heard_plan: lockstep.then(|| (i, plan.clone())),
            });
        }
        let task = tokio::spawn(write(rx, books, run_id));
        Ok(Some(Self { _subscribers: subscribers, task }))
    }

    /// After every process has exited: stops listening, writes each robot's counts, makes its
    /// rows its log when its program left none, and returns one warning line per robot whose
    /// agent broke the contract.
    pub async fn finish(self, run: &RunDir) -> anyhow::Result<Vec<String>> {
        // Every process has exited: what they sent is at most in flight through the router.
        tokio::time::sleep(std::time::Duration::from_millis(200)).await;
        drop(self._subscribers);
        let books = self.task.await.context("the launcher's scribe")??;
        let mut warnings = Vec::new();
        for book in books {
            let stats = &book.stats;
            advswarm_experiment::rundir::write_json(&run.bus_stats(&book.robot), stats)?;
            let own = run.agent_csv(&book.robot);
            if !own.exists() {
                let bus = run.bus_csv(&book.robot);
                std::fs::rename(&bus, &own).with_context(|| {
                    format!("cannot move {} to {}", bus.display(), own.display())
                })?;
            }
            if stats.breaches_total() > 0 || stats.refused.total() > 0 {
                warnings.push(contract_line(stats, &run.bus_stats(&book.robot)));
            }
        }
        Ok(warnings)
    }
}

/// "warning: r2's agent broke the agent contract: …" with its counts.
fn contract_line(stats: &ContractStats, file: &std::path::Path) -> String {
    let mut parts: Vec<String> = stats.breaches.iter().map(|(k, n)| format!("{n} {k}")).collect();
    if stats.refused.total() > 0 {
        parts.push(format!("{} messages refused", stats.refused.total()));
    }
    format!(
        "warning: {}'s agent broke the agent contract (docs/wire.md, \"Writing an agent\"): {} \
         ({})",
        stats.robot,
        parts.join(", "),
        file.display()
    )
}

/// Takes in every message until the subscriptions end.
async fn write(
    mut rx: mpsc::UnboundedReceiver<Inbound<Tag>>,
    mut books: Vec<Book>,
    run: u64,
) -> anyhow::Result<Vec<Book>> {
    // Tick → (t_s, first tick of the graph, stamp): the clock says what an agent's state omits.
    let mut clocks: BTreeMap<u64, (f64, Option<u64>, u64)> = BTreeMap::new();
    while let Some(m) = rx.recv().await {
        let bytes = m.payload.to_bytes();
        match m.tag {
            Tag::Clock => {
                if let Ok(c) = advswarm_protocol::decode::<Clock>(&bytes)
                    && c.header.run == run
                    && !c.stop
                {
                    clocks.insert(c.tick, (c.t_s, c.topology_tick, c.header.stamp_ns));
                    // Enough for any state in flight; the map stays small in long runs.
                    while clocks.len() > 4096 {
                        clocks.pop_first();
                    }
                }
            }
            Tag::Robot(n, topic) => {
                let book = &mut books[n];
                book.take(topic, &bytes, &m.key, run, &clocks)?;
            }
        }
    }
    Ok(books)
}

impl Book {
    /// One message of this robot's: refused as a receiver would, judged, and logged when it
    /// completes a tick.
    fn take(
        &mut self,
        topic: Topic,
        bytes: &[u8],
        key: &str,
        run: u64,
        clocks: &BTreeMap<u64, (f64, Option<u64>, u64)>,
    ) -> anyhow::Result<()> {
        let drops = &mut self.stats.refused;
        match topic {
            Topic::State => {
                let Some(s) = advswarm_bus::decode_counted::<State>(bytes, key, drops) else {
                    return Ok(());
                };
                if self.accepts(&s.header, key, run) {
                    self.on_state(s, clocks);
                }
            }
            Topic::Telemetry => {
                let Some(t) = advswarm_bus::decode_counted::<Telemetry>(bytes, key, drops) else {
                    return Ok(());
                };
                if self.accepts(&t.header, key, run)
                    && let Some((_, slot)) = self.pending.get_mut(&t.header.tick)
                {
                    *slot = Some(t);
                }
            }
            Topic::Cmd => {
                let Some(c) = advswarm_bus::decode_counted::<Command>(bytes, key, drops) else {
                    return Ok(());
                };
                if self.accepts(&c.header, key, run) {
                    self.on_command(c, clocks)?;
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// The run and robot checks every receiver makes.
    fn accepts(&mut self, header: &advswarm_protocol::Header, key: &str, run: u64) -> bool {
        let drops = &mut self.stats.refused;
        if advswarm_bus::same_run(header, run, key, drops).is_none() {
            return false;
        }
        if header.robot.as_str() != self.robot {
            drops.count(DropReason::KeyMismatch, key);
            return false;
        }
        true
    }

    fn breach(&mut self, what: &str) {
        *self.stats.breaches.entry(what.to_owned()).or_default() += 1;
    }

    fn on_state(&mut self, s: State, clocks: &BTreeMap<u64, (f64, Option<u64>, u64)>) {
        let lockstep = self.lockstep;
        let k = s.header.tick;
        if let Some((last, state, _)) = &self.last
            && k <= *last
        {
            // A resend of a tick logged (lockstep: the simulator repeated one) must be the
            // same state; realtime stamps states on publishing, so there only the tick counts.
            if k == *last && lockstep && *state != s {
                self.breach("changed_resends");
            }
            return;
        }
        if !(s.position.iter().chain(&s.velocity).all(|v| v.is_finite())) {
            self.breach("non_finite_estimates");
        }
        if !covariance_ok(&s.covariance.0) {
            self.breach("bad_covariances");
        }
        if lockstep
            && let Some(&(_, _, stamp)) = clocks.get(&k)
            && s.header.stamp_ns != stamp
        {
            self.breach("bad_stamps");
        }
        self.pending.insert(k, (s, None));
    }

    fn on_command(
        &mut self,
        c: Command,
        clocks: &BTreeMap<u64, (f64, Option<u64>, u64)>,
    ) -> anyhow::Result<()> {
        let k = c.header.tick;
        if let Some((last, _, command)) = &self.last
            && k <= *last
        {
            if k == *last && *command != c {
                self.breach("changed_resends");
            }
            return Ok(());
        }
        let Some((state, telemetry)) = self.pending.remove(&k) else {
            self.breach("commands_without_state");
            return Ok(());
        };
        if c.rc.iter().any(|v| !(-100..=100).contains(v)) {
            self.breach("rc_out_of_range");
        }
        // States of older ticks that never got their command: the agent skipped those.
        let skipped = self.pending.range(..k).count() as u64;
        if skipped > 0 {
            *self.stats.breaches.entry("states_without_command".into()).or_default() += skipped;
        }
        self.pending = self.pending.split_off(&k);
        let clock = clocks.get(&k).copied();
        let mut row = row(&self.robot, &state, telemetry.as_ref(), &c, clock, self.lockstep);
        row.links.heard = self.heard(k);
        self.log.append(&row)?;
        self.stats.ticks += 1;
        self.last = Some((k, state, c));
        Ok(())
    }
}

impl Book {
    /// Lockstep: the neighbours whose states of k − 1 tick k waited for (none at k = 0);
    /// realtime: unknown, none.
    fn heard(&self, k: u64) -> Vec<Heard> {
        let Some((i, plan)) = &self.heard_plan else { return Vec::new() };
        let (schedule, names) = &**plan;
        let Some(segment) = schedule.at(k).filter(|_| k > 0) else { return Vec::new() };
        (0..names.len())
            .filter(|&j| j != *i && segment.graph.weight(*i, j) > 0.0)
            .map(|j| Heard { robot: names[j].clone(), age_ticks: 0 })
            .collect()
    }
}

/// Finite, symmetric (to a relative 1e-9) and with a non-negative diagonal.
fn covariance_ok(p: &[f64; 36]) -> bool {
    let finite = p.iter().all(|v| v.is_finite());
    let diagonal = (0..6).all(|i| p[i * 6 + i] >= 0.0);
    let symmetric = (0..6).all(|i| {
        (0..i).all(|j| {
            let (a, b) = (p[i * 6 + j], p[j * 6 + i]);
            (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
        })
    });
    finite && diagonal && symmetric
}

/// ‖P‖₂ and whether P is positive definite, when the agent sends no telemetry to say so.
fn norm_and_definite(p: &[f64; 36]) -> (f64, bool) {
    let m = nalgebra::Matrix6::from_row_slice(p);
    if !m.iter().all(|v| v.is_finite()) {
        return (f64::NAN, false);
    }
    let eigen = nalgebra::SymmetricEigen::new(m);
    let norm = eigen.eigenvalues.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    (norm, eigen.eigenvalues.iter().all(|v| *v > 0.0))
}

/// The log row of tick k from what the agent published (and the clock of k, when heard).
fn row(
    robot: &str,
    s: &State,
    telemetry: Option<&Telemetry>,
    c: &Command,
    clock: Option<(f64, Option<u64>, u64)>,
    lockstep: bool,
) -> LogRow {
    let p = &s.covariance.0;
    let (norm2, positive_definite) = match telemetry {
        Some(t) => (t.p_norm2, t.positive_definite),
        None => norm_and_definite(p),
    };
    // A built-in agent's `t` is its detections' stamp, which its state keeps in lockstep; in
    // realtime a state is stamped again on publishing, and the clock's time is the tick's.
    let stamp_s = s.header.stamp_ns as f64 * 1e-9;
    let t = if lockstep { stamp_s } else { clock.map_or(stamp_s, |(t, _, _)| t) };
    LogRow {
        robot: robot.to_owned(),
        tick: s.header.tick,
        t,
        estimate: Estimate {
            x: s.position[0],
            y: s.position[1],
            z: s.position[2],
            vx: s.velocity[0],
            vy: s.velocity[1],
            vz: s.velocity[2],
        },
        uncertainty: Uncertainty {
            x: p[0],
            y: p[7],
            z: p[14],
            vx: p[21],
            vy: p[28],
            vz: p[35],
            norm2,
            positive_definite,
            obs_ratio: s.obs_ratio,
        },
        association: Association {
            accepted: s.position_measured,
            accepted_box: telemetry.and_then(|t| t.accepted),
            candidates: telemetry.map_or(0, |t| t.candidates),
            rejected: telemetry.map_or(0, |t| t.rejected.total()),
            nis: telemetry.and_then(|t| t.nis),
        },
        command: Control {
            tilt_pitch: c.tilt[0],
            tilt_roll: c.tilt[1],
            vertical_speed: c.vertical_speed,
            rc_roll: c.rc[0],
            rc_pitch: c.rc[1],
            rc_throttle: c.rc[2],
            rc_yaw: c.rc[3],
        },
        links: LinkUse { topology_tick: clock.and_then(|(_, g, _)| g), ..LinkUse::default() },
        iter_us: telemetry.map_or(0.0, |t| t.timings_us.total),
        busy: false,
        lie: Default::default(),
        alarms: Vec::new(),
        truth: Default::default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_covariance_must_be_finite_symmetric_and_nonnegative_on_its_diagonal() {
        let mut p = [0.0; 36];
        for i in 0..6 {
            p[i * 6 + i] = 0.01;
        }
        p[1] = 0.002;
        p[6] = 0.002;
        assert!(covariance_ok(&p));
        let (norm, definite) = norm_and_definite(&p);
        assert!((norm - 0.012).abs() < 1e-12 && definite, "{norm}");
        let mut q = p;
        q[6] = 0.003;
        assert!(!covariance_ok(&q));
        q = p;
        q[14] = -1e-6;
        assert!(!covariance_ok(&q));
        q = p;
        q[35] = f64::NAN;
        assert!(!covariance_ok(&q) && !norm_and_definite(&q).1);
    }
}
