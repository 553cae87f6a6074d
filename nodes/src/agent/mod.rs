//! `advswarm agent`: one robot's process. It reads its detections (or camera frames) and VIO,
//! its neighbours' states and the swarm's clock and graph over Zenoh, runs the agent crate's
//! [`Pipeline`] once per tick, publishes `state`, `telemetry` and `cmd`, and appends one log row
//! per tick. The same process flies a Tello.
//!
//! Split by role (as mini-redis splits connection / frame / command):
//! - `inputs`: each sample decoded once into an `inputs::AgentInput`, with its checks;
//! - `lockstep` and `realtime`: the two schedules, deciding *when* a tick runs and with
//!   which neighbour states ([`links`]: the graph in force, neighbours' states, liveliness);
//! - `perception`: the detector on this robot's camera frames;
//! - `outputs`: a tick's report into messages and a row, published, resent on request;
//! - `drive`: where the command goes, the simulator over the bus or a Tello over the SDK.
//!
//! Every input that cannot be used — undecodable, another schema version, an unknown robot, a
//! header that does not match its key, a stale or duplicate tick — is dropped and counted, never
//! fatal; the counts go to `agent-<robot>.stats.json` at exit.

mod detector_stage;
mod detector_thread;
mod drive;
mod heartbeat;
pub mod host;
mod inputs;
pub mod links;
mod lockstep;
mod medium;
mod outputs;
mod overload;
mod perception;
mod preflight;
mod realtime;
mod stop;
pub mod watch;

use crate::launch::NodeArgs;
use crate::window::StopRule;
use advswarm_agent::localization::BoxObservation;
use advswarm_agent::pipeline::{
    NeighbourState, Odometry, Pipeline, PipelineConfig, TickInput, attitude_from_wxyz,
};
use advswarm_bus::BusContext;
use advswarm_bus::process::shutdown_signal;
use advswarm_bus::{self as bus, Inbound};
use advswarm_experiment::config;
use advswarm_experiment::rundir::RunDir;
use advswarm_experiment::stats::DropReason;
use advswarm_experiment::{ClockKind, Experiment};
use advswarm_protocol::{Detections, Key, RobotId, Selector, Topic, Vio};
use anyhow::Context;
use drive::{BusDrive, Drive, TelloDrive};
use inputs::{AgentInput, Inputs, Judged, Tag};
use links::Links;
use lockstep::Lockstep;
use nalgebra::{Vector2, Vector3};
use outputs::{Outputs, TickContext};
use overload::Overload;
use perception::Perception;
use realtime::Realtime;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// The schedule in force (one per process: the variants' sizes do not matter).
#[allow(clippy::large_enum_variant)]
enum Pacing {
    Lockstep(Lockstep),
    Realtime(Realtime),
}

/// One robot's agent: its pipeline, its links and inputs, its outputs, and what flies it.
struct Agent<D: Drive> {
    exp: Experiment,
    index: usize,
    me: RobotId,
    pipeline: Pipeline,
    /// The tick's boxes in the pipeline's terms (reused).
    boxes: Vec<BoxObservation>,
    inputs: Inputs,
    links: Links,
    schedule: Pacing,
    outputs: Outputs,
    drive: D,
    /// `[perception] source = "detector"`: the ONNX detector on this robot's camera frames.
    perception: Option<Perception>,
    /// For subscribing to a neighbour's state when a published graph first names it.
    comm: zenoh::Session,
    /// The main session, for the simulator's `truth` when the medium needs it.
    session: zenoh::Session,
    tx: mpsc::UnboundedSender<Inbound<Tag>>,
    state_subs: Vec<zenoh::pubsub::Subscriber<()>>,
    stop: bool,
    /// When a stop of the clock is obeyed.
    stop_rule: StopRule,
    /// Realtime: whether the process stood still.
    heartbeat: Option<heartbeat::Heartbeat>,
    /// Why the drive ended the flight, if it did.
    landed_because: Option<String>,
    /// Lockstep: how far the loop is behind the world (`[agent] overload_s_per_box`).
    overload: Overload,
    /// The last tick's report, held through the ticks an overloaded loop spends catching up.
    last_report: Option<advswarm_agent::pipeline::TickReport>,
    /// With `[coordination] resilient`: W-MSR's accounting.
    resilient: Option<advswarm_experiment::stats::ResilientStats>,
    /// The attack monitors and, with `[defence]`, the neighbours they accuse.
    watch: watch::Watch,
}

/// The pipeline's configuration for robot `index` of `exp`.
fn pipeline_config(exp: &Experiment, index: usize) -> PipelineConfig {
    PipelineConfig {
        estimator: exp.estimator.clone(),
        coordination: exp.coordination.clone(),
        start: if exp.agent.hold_until_fix {
            advswarm_agent::initiation::TrackStart::HoldUntilFix
        } else {
            advswarm_agent::initiation::TrackStart::Prior
        },
        nominal_dt: exp.experiment.dt_s,
        offsets: exp.robots.iter().map(|r| Vector2::from(r.offset)).collect(),
        index,
    }
}

/// Everything of an agent but its drive, set up before the drive starts (a Tello takes off then).
struct Parts {
    exp: Experiment,
    index: usize,
    me: RobotId,
    session: zenoh::Session,
    comm: zenoh::Session,
    separate_comm: bool,
    rx: mpsc::UnboundedReceiver<Inbound<Tag>>,
    tx: mpsc::UnboundedSender<Inbound<Tag>>,
    subs: Vec<zenoh::pubsub::Subscriber<()>>,
    perception: Option<Perception>,
    outputs: Outputs,
    /// Whether the sessions are this agent's own, to close at its end (a host's shared ones
    /// are closed by the host).
    own_sessions: bool,
}

/// Runs the agent process until the simulator's stop tick, a signal, or an error.
pub async fn run(args: &NodeArgs, robot: &str) -> anyhow::Result<()> {
    run_on(args, robot, None).await
}

/// Runs robot `robot`'s agent on its own sessions, or on a host's `shared` ones.
async fn run_on(
    args: &NodeArgs,
    robot: &str,
    shared: Option<&host::RobotSessions>,
) -> anyhow::Result<()> {
    let exp = args.experiment()?;
    let index = exp
        .robot_index(robot)
        .with_context(|| format!("robot {robot:?} is not in {}", args.config.display()))?;
    let mut parts = Parts::open(args, exp, index, shared).await?;
    match parts.exp.tello.clone() {
        Some(cfg) => {
            let perception = parts.perception.as_mut();
            let started =
                TelloDrive::start(args, &parts.session, &parts.exp, index, &cfg, perception)
                    .await?;
            match started {
                Some(drive) => fly(args, parts, drive).await,
                // No-go: the drone never left the ground, and this agent's part is done.
                None => Ok(()),
            }
        }
        None => {
            let drive = BusDrive::declare(&parts.session, &parts.exp, index).await?;
            fly(args, parts, drive).await
        }
    }
}

impl Parts {
    /// Opens the sessions (or takes a host's), subscribes to every input and declares the
    /// outputs.
    async fn open(
        args: &NodeArgs,
        exp: Experiment,
        index: usize,
        shared: Option<&host::RobotSessions>,
    ) -> anyhow::Result<Self> {
        let me = exp.robot_id(index).clone();
        let swarm = exp.swarm().clone();
        let role = advswarm_experiment::role::Role::Agent(me.clone());
        let (session, comm, separate_comm) = match shared {
            Some(s) => (s.main.clone(), s.comm().clone(), s.comm.is_some()),
            None => {
                let session = bus::open(&args.session_spec(&exp, role.clone())?).await?;
                // Robot-to-robot traffic (states, liveliness) on the communication network when
                // it is a separate one; otherwise on the same session.
                match args.comm_spec(&exp, role)? {
                    Some(spec) => (session, bus::open(&spec).await?, true),
                    None => (session.clone(), session, false),
                }
            }
        };
        let (tx, rx) = mpsc::unbounded_channel::<Inbound<Tag>>();
        // With the detector, the agent makes its own detections from the camera; it reads them
        // back from the bus only when the attacker sits between (a target's
        // `detections_attacked`).
        let perception = Perception::start(&exp, index, &session, &tx).await?;
        let own = |topic| Key::per_robot(swarm.clone(), me.clone(), topic).map(|k| k.to_key_expr());
        let mut subs = Vec::new();
        if !perception.as_ref().is_some_and(Perception::feeds_directly) {
            let key = own(exp.detections_topic(index))?;
            subs.push(bus::subscribe(&session, key, Tag::Detections, tx.clone()).await?);
        }
        subs.push(bus::subscribe(&session, own(Topic::Vio)?, Tag::Vio, tx.clone()).await?);
        let clock = Key::clock(swarm.clone()).to_key_expr();
        subs.push(bus::subscribe(&session, clock, Tag::Clock, tx.clone()).await?);
        let topology = Key::topology(swarm.clone()).to_key_expr();
        subs.push(bus::subscribe(&session, topology, Tag::Topology, tx.clone()).await?);
        let alive = Selector::alive_in_run(swarm.clone(), args.run_id).to_key_expr();
        subs.push(bus::subscribe_liveliness(&comm, alive, Tag::Alive, tx.clone()).await?);
        if separate_comm {
            // The clock's source is on the main network only.
            let keeper =
                RobotId::new(advswarm_experiment::TIMEKEEPER_NAME).map_err(anyhow::Error::from)?;
            let key = Key::alive(swarm.clone(), keeper, args.run_id).to_key_expr();
            subs.push(bus::subscribe_liveliness(&session, key, Tag::Alive, tx.clone()).await?);
        }
        let realtime = exp.experiment.clock == ClockKind::Realtime;
        let log = RunDir::new(&args.out).agent_csv(me.as_str());
        let mut outputs =
            Outputs::declare(swarm, me.clone(), args.run_id, &comm, &session, &log, realtime)
                .await?;
        if let Some(c) = exp.attack.as_ref().and_then(|a| a.compromised.as_ref())
            && c.robot == me.as_str()
        {
            let seed = args.seed(&exp);
            outputs.compromise = Some(
                advswarm_attacker::Compromise::new(c, seed, index as u64)
                    .context("attack.compromised")?,
            );
            tracing::warn!("{me} is compromised: its published state lies ({:?})", c.lie);
        }
        Ok(Self {
            exp,
            index,
            me,
            session,
            comm,
            separate_comm,
            rx,
            tx,
            subs,
            perception,
            outputs,
            own_sessions: shared.is_none(),
        })
    }
}

/// Declares the tokens, runs the loop to the end, lands and writes the stats.
async fn fly<D: Drive>(args: &NodeArgs, parts: Parts, drive: D) -> anyhow::Result<()> {
    let Parts {
        exp,
        index,
        me,
        session,
        comm,
        separate_comm,
        mut rx,
        tx,
        subs: _subs,
        perception,
        outputs,
        own_sessions,
    } = parts;
    let swarm = exp.swarm().clone();
    let schedule = schedule_of(&exp)?;
    let mut agent = Agent {
        pipeline: Pipeline::new(&pipeline_config(&exp, index)).context("agent pipeline")?,
        boxes: Vec::new(),
        inputs: Inputs::new(&exp, index, me.clone(), args.run_id, exp.tello.is_some()),
        links: Links::new(&exp, index)?,
        schedule,
        outputs,
        drive,
        perception,
        comm: comm.clone(),
        session: session.clone(),
        tx,
        state_subs: Vec::new(),
        stop: false,
        stop_rule: StopRule::default(),
        heartbeat: match exp.experiment.clock {
            ClockKind::Realtime => Some(heartbeat::Heartbeat::start().context("heartbeat thread")?),
            ClockKind::Lockstep => None,
        },
        landed_because: None,
        overload: Overload::new(exp.agent.overload_s_per_box),
        last_report: None,
        resilient: exp
            .coordination
            .resilient
            .map(|r| advswarm_experiment::stats::ResilientStats::plan(&exp, r.f())),
        watch: watch::Watch::new(&exp, index)?,
        index,
        me: me.clone(),
        exp,
    };
    // Only the robots σ(t) ever makes neighbours: with N robots on a sparse graph, a wildcard on
    // every state would cost N² deliveries per tick instead of N·degree. A published graph that
    // names another robot subscribes to it then (lockstep recovers through the resend).
    for j in agent.exp.ever_neighbours(index) {
        agent.subscribe_state(j).await?;
    }
    if agent.links.medium.as_ref().is_some_and(|m| m.needs_positions()) {
        agent.subscribe_truth(index).await?;
    }
    // The token goes up after the subscriptions, so the simulator starts only when this agent
    // can hear tick 0.
    let alive = Key::alive(swarm.clone(), me.clone(), args.run_id).to_key_expr();
    // On a separate communication network the neighbours watch the token there. Our state
    // subscriptions went out before it, so a neighbour that sees it has them too (Zenoh keeps
    // declarations in order along a route); once we see every neighbour's, the paths both ways
    // are set up, and only then does the main token tell the simulator to start — otherwise
    // tick 0's states could cross two routers before the subscriptions did and be lost.
    let comm_token = if separate_comm {
        Some(agent.declare_comm_token(&comm, &alive, &swarm, args.run_id).await?)
    } else {
        None
    };
    let token =
        session.liveliness().declare_token(alive).await.bus_context(|| "liveliness token")?;

    let result = agent.run_loop(&mut rx).await;
    drop(token);
    drop(comm_token);
    let result = agent.land(result).await;
    let written = agent.write_stats(&args.out);
    let result = crate::launch::and_stats(
        &advswarm_experiment::role::agent_process(me.as_str()),
        result,
        written,
    );
    if own_sessions {
        if let Err(e) = session.close().await {
            tracing::warn!("closing the Zenoh session: {e}");
        }
        if separate_comm && let Err(e) = comm.close().await {
            tracing::warn!("closing the communication-network session: {e}");
        }
    }
    result
}

/// The schedule of the experiment's clock (realtime's with its detections grace).
fn schedule_of(exp: &Experiment) -> anyhow::Result<Pacing> {
    Ok(match exp.experiment.clock {
        ClockKind::Lockstep => Pacing::Lockstep(Lockstep::default()),
        ClockKind::Realtime => {
            let grace = config::duration("agent.detections_grace_s", exp.agent.detections_grace_s)?;
            Pacing::Realtime(Realtime::new(grace))
        }
    })
}

impl<D: Drive> Agent<D> {
    /// On a separate communication network: declares the `alive` token there, then waits (30 s
    /// at most, a warning past it) until every robot σ(t) ever makes a neighbour shows its own.
    async fn declare_comm_token(
        &self,
        comm: &zenoh::Session,
        alive: &zenoh::key_expr::KeyExpr<'static>,
        swarm: &advswarm_protocol::SwarmName,
        run: u64,
    ) -> anyhow::Result<zenoh::liveliness::LivelinessToken> {
        let token = comm
            .liveliness()
            .declare_token(alive.clone())
            .await
            .bus_context(|| "liveliness token (comm)")?;
        let neighbours: Vec<String> = self
            .exp
            .ever_neighbours(self.index)
            .into_iter()
            .map(|j| self.exp.robots[j].name.clone())
            .collect();
        let wait = Duration::from_secs(30);
        if let Err(missing) =
            advswarm_bus::process::wait_for_tokens(comm, swarm, run, &neighbours, wait).await
        {
            tracing::warn!("neighbours not visible on the communication network: {missing:?}");
        }
        Ok(token)
    }

    /// Lands after the loop ended with `result` (a second signal while landing cuts the
    /// motors); a run the watchdog landed is an error naming why.
    async fn land(&mut self, result: anyhow::Result<()>) -> anyhow::Result<()> {
        let why = match (&self.landed_because, &result) {
            (Some(w), _) => w.clone(),
            (None, Ok(())) => "the run is over".to_owned(),
            (None, Err(e)) => format!("{e:#}"),
        };
        self.drive.finish(&why, shutdown_signal()).await;
        match (result, self.landed_because.clone()) {
            (Ok(()), Some(why)) => Err(anyhow::anyhow!("landed by the watchdog: {why}")),
            (r, _) => r,
        }
    }

    /// The schedule's next tick.
    fn next(&self) -> u64 {
        match &self.schedule {
            Pacing::Lockstep(l) => l.next,
            Pacing::Realtime(r) => r.next,
        }
    }

    fn lockstep(&self) -> bool {
        matches!(self.schedule, Pacing::Lockstep(_))
    }

    /// Handles inputs until the stop tick, a signal, the drive's end, a stall or an error.
    async fn run_loop(
        &mut self,
        rx: &mut mpsc::UnboundedReceiver<Inbound<Tag>>,
    ) -> anyhow::Result<()> {
        let stall = config::duration("agent.stall_timeout_s", self.exp.agent.stall_timeout_s)?;
        let mut last_progress = Instant::now();
        let mut signal = std::pin::pin!(shutdown_signal());
        loop {
            let inbound = tokio::select! {
                msg = rx.recv() => msg,
                _ = &mut signal => { tracing::info!("{}: signal, stopping", self.me); return Ok(()); }
                _ = tokio::time::sleep(self.wake_in()) => None,
            };
            self.after_standstill();
            self.run_overdue_tick().await?;
            if let Some(inbound) = inbound {
                let before = self.outputs.ticks_done;
                if let Some(judged) = self.inputs.judge(inbound, &self.exp, self.next()) {
                    self.handle(judged).await?;
                }
                if self.outputs.ticks_done != before {
                    last_progress = Instant::now();
                }
            }
            if let Some(why) = self.drive.idle() {
                tracing::warn!("{}: {why}: landing", self.me);
                self.landed_because = Some(why);
                self.stop = true;
            }
            if self.stop {
                return Ok(());
            }
            if self.lockstep() && last_progress.elapsed() > stall {
                anyhow::bail!(
                    "{}: no progress for {:.0} s at tick {} ({})",
                    self.me,
                    stall.as_secs_f64(),
                    self.next(),
                    self.waiting_for()
                );
            }
        }
    }

    /// One judged input, to the schedule in force.
    async fn handle(&mut self, judged: Judged) -> anyhow::Result<()> {
        let Judged { input, key } = judged;
        match input {
            AgentInput::Detections(d) => self.on_detections(d, &key).await,
            AgentInput::Camera(frame) => {
                let Some(p) = self.perception.as_mut() else { return Ok(()) };
                match p.on_frame(&frame).await? {
                    Some(d) => self.on_detections(d, &key).await,
                    None => Ok(()),
                }
            }
            AgentInput::Vio(v) => match self.schedule {
                Pacing::Lockstep(_) => self.lockstep_vio(v, &key).await,
                Pacing::Realtime(_) => self.realtime_vio(v, &key).await,
            },
            AgentInput::State { from, state } => {
                self.watch.on_state(from, &state);
                let position = [state.position[0], state.position[1]];
                // A neighbour still on its prior x̂_0 = 0 would pull the team toward the landmark.
                let usable = (state.localized != Some(false)).then_some(position);
                let (lockstep, next) = (self.lockstep(), self.next());
                match self.links.on_state(from, state.header.tick, usable, lockstep, next) {
                    Err(reason) => self.inputs.drops.count(reason, &key),
                    Ok(()) => {
                        if let Pacing::Realtime(r) = &mut self.schedule {
                            r.observe_latency(state.header.stamp_ns);
                        }
                    }
                }
                if lockstep { self.run_ready_ticks().await } else { Ok(()) }
            }
            AgentInput::Clock(c) if c.stop => {
                self.on_stop(&key);
                Ok(())
            }
            AgentInput::Clock(c) => {
                self.drive.clock(c.tick, c.header.stamp_ns);
                if self.lockstep() { self.lockstep_clock(&c).await } else { Ok(()) }
            }
            AgentInput::Timekeeper { up } => {
                self.on_timekeeper(up);
                Ok(())
            }
            AgentInput::Topology(t) => {
                match self.links.on_topology(&t) {
                    Ok(new) => {
                        for j in new {
                            self.subscribe_state(j).await?;
                        }
                    }
                    Err(reason) => self.inputs.drops.count(reason, &key),
                }
                if self.lockstep() { self.run_ready_ticks().await } else { Ok(()) }
            }
            AgentInput::Alive { robot, up } => {
                self.links.on_alive(robot, up);
                Ok(())
            }
            AgentInput::Truth { robot, tick, position } => {
                let lockstep = self.lockstep();
                if let Some(m) = &mut self.links.medium {
                    m.on_truth(robot, tick, position, lockstep);
                }
                if lockstep { self.run_ready_ticks().await } else { Ok(()) }
            }
        }
    }

    /// One frame's boxes, from the bus or from this agent's own detector.
    async fn on_detections(&mut self, d: Detections, key: &str) -> anyhow::Result<()> {
        match self.schedule {
            Pacing::Lockstep(_) => self.lockstep_detections(d, key).await,
            Pacing::Realtime(_) => self.realtime_detections(d, key).await,
        }
    }

    /// Runs tick k (the detections' tick) through the pipeline and publishes it.
    async fn run_tick(
        &mut self,
        d: &Detections,
        v: &Vio,
        neighbours: &[NeighbourState],
        stale: u32,
        topology_tick: Option<u64>,
    ) -> anyhow::Result<()> {
        let k = d.header.tick;
        let t = d.header.stamp_ns as f64 * 1e-9;
        self.boxes.clear();
        // Boxes in the calibrated camera's pixels: a Tello streams 960×720, the paper
        // calibrated at 640×480 (the same sensor read out smaller).
        let calibration = (self.exp.estimator.camera.width, self.exp.estimator.camera.height);
        match advswarm_agent::camera::to_calibration((d.image_width, d.image_height), calibration) {
            Some([sx, sy]) => self.boxes.extend(d.boxes.iter().map(|b| BoxObservation {
                class: i64::from(b.class),
                conf: b.conf,
                xywh: [b.xywh[0] * sx, b.xywh[1] * sy, b.xywh[2] * sx, b.xywh[3] * sy],
            })),
            None => {
                let key = format!("{}/detections", self.me.as_str());
                self.inputs.drops.count(DropReason::ImageSize, &key);
            }
        }
        let odometry = Odometry {
            attitude: attitude_from_wxyz(&v.attitude),
            velocity: Vector3::from(v.velocity),
            height: v.height,
        };
        // `[defence]`: an accused neighbour is left out (a_ij = 0).
        let trusted = self.watch.trusted(neighbours, t);
        let neighbours = trusted.as_deref().unwrap_or(neighbours);
        let input = TickInput { k, t, boxes: &self.boxes, odometry: &odometry, neighbours };
        let report = match self.pipeline.tick(&input) {
            Ok(report) => report,
            Err(e) => {
                // Behind the stamp checks this cannot happen; if it does, the input is what is
                // refused, not the process: the filter keeps its state and the next tick runs.
                tracing::warn!("{}: tick {k} refused: {e:#}", self.me);
                self.inputs.drops.count(DropReason::EstimatorTime, "tick");
                return Ok(());
            }
        };
        self.overload.processed(d.boxes.len());
        if let Some(r) = &mut self.resilient {
            r.tick(report.trimmed);
        }
        let changes = self.watch.tick(&report, &self.boxes, &odometry.attitude);
        self.outputs
            .say_alarms(k, d.header.stamp_ns, &changes, &self.watch, self.exp.robot_ids())
            .await?;
        let context = TickContext {
            stamp_ns: d.header.stamp_ns,
            stale,
            topology_tick,
            busy: false,
            heard: self.heard(),
            skew_ns: self.exp.fault_plan().skew_ns(k, self.index),
        };
        self.publish_tick(&report, context).await?;
        self.last_report = Some(report);
        Ok(())
    }

    /// Tick k of an overloaded loop, still busy with an earlier frame: the last tick's
    /// estimate and command again, under k's header, and nothing processed.
    async fn run_busy_tick(
        &mut self,
        d: &Detections,
        topology_tick: Option<u64>,
    ) -> anyhow::Result<()> {
        let Some(mut report) = self.last_report else {
            anyhow::bail!("tick {}: busy before any tick was processed", d.header.tick)
        };
        report.k = d.header.tick;
        report.t = d.header.stamp_ns as f64 * 1e-9;
        report.candidates = d.boxes.len();
        report.step.accepted = None;
        report.step.nis = None;
        report.step.rejections = Default::default();
        report.timings = Default::default();
        let context = TickContext {
            stamp_ns: d.header.stamp_ns,
            stale: 0,
            topology_tick,
            busy: true,
            heard: self.heard(),
            skew_ns: self.exp.fault_plan().skew_ns(d.header.tick, self.index),
        };
        self.publish_tick(&report, context).await
    }

    /// Publishes a tick's report and moves the schedule past it.
    async fn publish_tick(
        &mut self,
        report: &advswarm_agent::pipeline::TickReport,
        context: TickContext,
    ) -> anyhow::Result<()> {
        if let Some(why) = self.outputs.publish(&mut self.drive, report, context).await? {
            tracing::warn!("{}: {why}: landing", self.me);
            self.landed_because = Some(why);
            self.stop = true;
        }
        let next = report.k + 1;
        match &mut self.schedule {
            Pacing::Lockstep(l) => l.next = next,
            Pacing::Realtime(r) => r.next = next,
        }
        Ok(())
    }

    /// The neighbours whose state the tick received, by name, for the log.
    fn heard(&self) -> Vec<advswarm_experiment::runlog::Heard> {
        let name = |j: usize| self.exp.robots[j].name.clone();
        let heard = self.links.heard.iter();
        heard
            .map(|&(j, age_ticks)| advswarm_experiment::runlog::Heard { robot: name(j), age_ticks })
            .collect()
    }

    /// Subscribes to robot j's state (once).
    async fn subscribe_state(&mut self, j: usize) -> anyhow::Result<()> {
        if j == self.index || self.links.subscribed[j] {
            return Ok(());
        }
        let key =
            Key::per_robot(self.exp.swarm().clone(), self.exp.robot_id(j).clone(), Topic::State)?;
        let sub =
            bus::subscribe(&self.comm, key.to_key_expr(), Tag::State, self.tx.clone()).await?;
        self.state_subs.push(sub);
        self.links.subscribed[j] = true;
        if self.links.medium.as_ref().is_some_and(|m| m.needs_positions()) {
            self.subscribe_truth(j).await?;
        }
        Ok(())
    }

    /// The medium's range law: robot j's true positions (the simulator's `truth`).
    async fn subscribe_truth(&mut self, j: usize) -> anyhow::Result<()> {
        let robot = self.exp.robot_id(j).clone();
        let key = Key::per_robot(self.exp.swarm().clone(), robot, Topic::Truth)?;
        let sub =
            bus::subscribe(&self.session, key.to_key_expr(), Tag::Truth, self.tx.clone()).await?;
        self.state_subs.push(sub);
        Ok(())
    }

    fn write_stats(&mut self, out: &std::path::Path) -> anyhow::Result<()> {
        let (latency, boxless) = match &mut self.schedule {
            Pacing::Realtime(r) => {
                let samples = r.latency_us.len();
                let p = advswarm_experiment::stats::Percentiles::of(&mut r.latency_us).map(|p| {
                    advswarm_experiment::stats::Percentiles { samples: Some(samples), ..p }
                });
                (p, r.boxless_ticks)
            }
            Pacing::Lockstep(_) => (None, 0),
        };
        let stats = advswarm_experiment::stats::AgentStats {
            peak_rss_mib: advswarm_bus::process::peak_rss_mib(),
            neighbour_latency_us: latency,
            robot: self.me.as_str().to_owned(),
            ticks: self.outputs.ticks_done,
            dropped: self.inputs.drops.clone(),
            dropped_total: self.inputs.drops.total(),
            boxes_rejected: *self.pipeline.estimator().total_rejections(),
            neighbours_stale: self.links.stats.slow + self.links.stats.gone,
            resilient: self.resilient.clone(),
            links: advswarm_experiment::stats::LinkStats {
                medium: self.links.medium.as_ref().map(|m| m.stats.clone()),
                ..self.links.stats.clone()
            },
            ticks_without_detections: boxless,
            busy_ticks: self.overload.busy_ticks,
            tello: self.drive.stats(),
            landed_because: self.landed_because.clone(),
            perception: self.perception.as_ref().map(Perception::stats),
            monitors: Some(self.watch.stats()),
            stood_still: match &self.schedule {
                Pacing::Realtime(r) => r.stood_still.clone(),
                Pacing::Lockstep(_) => Vec::new(),
            },
        };
        advswarm_experiment::rundir::write_json(
            &RunDir::new(out).agent_stats(self.me.as_str()),
            &stats,
        )
    }
}

#[cfg(test)]
mod tests {
    use advswarm_agent::camera::to_calibration;

    #[test]
    fn boxes_of_a_tello_stream_are_scaled_to_the_calibration_and_crops_refused() {
        // 960×720 → 640×480: two thirds on both axes; the calibration's own size and "unsaid"
        // (0 × 0, the simulator's oracle) are left as they are.
        assert_eq!(to_calibration((960, 720), (640, 480)), Some([2.0 / 3.0, 2.0 / 3.0]));
        assert_eq!(to_calibration((640, 480), (640, 480)), Some([1.0, 1.0]));
        assert_eq!(to_calibration((0, 0), (640, 480)), Some([1.0, 1.0]));
        assert_eq!(to_calibration((1280, 720), (640, 480)), None);
    }
}
