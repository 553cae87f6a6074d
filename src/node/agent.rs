//! `advswarm agent`: one robot's process. Reads its detections and VIO and its neighbours'
//! states over Zenoh, runs [`AgentCore`] once per tick, publishes `state`, `telemetry` and `cmd`,
//! and appends one log row per tick.
//!
//! Lockstep (DESIGN.md): tick k runs exactly once, when the detections and VIO of k and, from
//! every neighbour the topology gives at k, its state of k − 1 have arrived — so the result does
//! not depend on arrival order or scheduling. Realtime: each detections message runs a tick at
//! once with the latest VIO and the neighbours' latest states; a state older than
//! `agent.neighbour_timeout_s` is a broken link (a_ij = 0) and counted.
//!
//! With `[tello]` the agent flies its drone over the Tello SDK ([`crate::tello::link`]): it takes
//! off before declaring its token, its VIO comes from the drone's state strings (published on
//! `vio` by the link), its rc goes over UDP, and it lands on every way out.
//!
//! Every input that cannot be used — undecodable, another schema version, an unknown robot, a
//! header that does not match its key, a stale or duplicate tick — is dropped and counted, never
//! fatal; the counts go to `agent-<robot>.stats.json` at exit.

mod camera;

use super::agent_core::{AgentCore, TickOutput};
use super::links::Links;
use super::{NodeArgs, shutdown_signal};
use crate::bus::{self, DropCounts, Inbound, Outlet, decode_counted};
use crate::experiment::{ClockKind, Experiment};
use crate::runlog::RowWriter;
use crate::tello::link::{LinkOutlets, TelloLink};
use advswarm_protocol::{Clock, Detections, Key, RobotId, State, Topic, Topology, Vio};
use anyhow::Context;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// Lockstep: inputs more than this many ticks ahead are dropped ("future_tick"), so that a
/// sender of bogus ticks cannot make the buffers grow without bound.
const FUTURE_WINDOW: u64 = 64;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Input {
    Detections,
    /// A camera frame, for the detector stage (`[perception] source = "detector"`).
    Camera,
    Vio,
    State,
    Clock,
    Topology,
    /// A liveliness token appeared (payload `[1]`) or disappeared (`[0]`).
    Alive,
}

struct Agent {
    exp: Experiment,
    index: usize,
    me: RobotId,
    core: AgentCore,
    lockstep: bool,
    next: u64,
    detections: BTreeMap<u64, Detections>,
    vio: BTreeMap<u64, Vio>,
    latest_vio: Option<Vio>,
    /// Realtime: when the newest VIO arrived; a tick whose detections have not come within
    /// `agent.detections_grace_s` of it runs without boxes (a missed measurement), so a robot
    /// whose detector (or attacker) went silent keeps estimating on VIO alone.
    vio_arrived: Option<Instant>,
    links: Links,
    /// For subscribing to a neighbour's state when a published graph first names it.
    comm: zenoh::Session,
    tx: mpsc::UnboundedSender<Inbound<Input>>,
    state_subs: Vec<zenoh::pubsub::Subscriber<()>>,
    drops: DropCounts,
    log: RowWriter,
    state_out: Outlet,
    cmd_out: Outlet,
    telemetry_out: Outlet,
    /// Encoded state and cmd of the last tick, resent when the simulator repeats that tick.
    last_sent: Option<(u64, Vec<u8>, Vec<u8>)>,
    /// The state before that: a neighbour stuck one tick behind needs it, not the last one.
    prev_state: Option<Vec<u8>>,
    ticks_done: u64,
    stop: bool,
    /// Realtime: neighbour state latency, publish to receipt, µs.
    latency_us: Vec<f64>,
    /// Realtime: ticks run on VIO alone because the detections did not come in time.
    boxless_ticks: u64,
    /// `[tello]`: the drone this agent flies over the SDK (its state is our VIO, our rc its
    /// command); `None` when the simulator takes `cmd`.
    tello: Option<TelloLink>,
    /// Why the watchdog ended the flight, if it did.
    landed_because: Option<String>,
    /// `[perception] source = "detector"`: the ONNX detector on this robot's camera frames.
    perception: Option<camera::Perception>,
}

/// Runs the agent process until the simulator's stop tick, a signal, or an error.
pub async fn run(args: &NodeArgs, robot: &str) -> anyhow::Result<()> {
    let exp = Experiment::load(&args.config)?;
    let index = exp
        .robot_index(robot)
        .with_context(|| format!("robot {robot:?} is not in {}", args.config.display()))?;
    let me = exp.robot_id(index)?;
    let swarm = exp.swarm()?;
    let session = bus::open(&args.session_spec(&exp)).await?;
    // Robot-to-robot traffic (states, liveliness) on the communication network when it is a
    // separate one; otherwise on the same session.
    let comm_spec = args.comm_spec(&exp);
    let separate_comm = comm_spec.is_some();
    let comm = match comm_spec {
        Some(spec) => bus::open(&spec).await?,
        None => session.clone(),
    };

    let (tx, mut rx) = mpsc::unbounded_channel::<Inbound<Input>>();
    let base = format!("advswarm/{swarm}/{me}");
    // With the detector, the agent makes its own detections from the camera; it reads them back
    // from the bus only when the attacker sits between (a target's `detections_attacked`).
    let perception = camera::Perception::start(&exp, index, &session, &swarm, &me, &tx).await?;
    let det_key = bus::key(format!("{base}/{}", exp.detections_topic(index)))?;
    let _det_sub = match perception.as_ref().is_some_and(camera::Perception::feeds_directly) {
        true => None,
        false => Some(bus::subscribe(&session, det_key, Input::Detections, tx.clone()).await?),
    };
    let _subs = [
        bus::subscribe(&session, bus::key(format!("{base}/vio"))?, Input::Vio, tx.clone()).await?,
        bus::subscribe(
            &session,
            bus::key(format!("advswarm/{swarm}/clock"))?,
            Input::Clock,
            tx.clone(),
        )
        .await?,
    ];
    let _topology = bus::subscribe(
        &session,
        bus::key(format!("advswarm/{swarm}/topology"))?,
        Input::Topology,
        tx.clone(),
    )
    .await?;
    let _alive = bus::subscribe_liveliness(
        &comm,
        bus::key(format!("advswarm/{swarm}/*/alive"))?,
        Input::Alive,
        tx.clone(),
    )
    .await?;
    let outlet = |topic: Topic| {
        Key::per_robot(swarm.clone(), me.clone(), topic)
            .map(|k| k.to_key_expr())
            .map_err(|e| anyhow::anyhow!("{e}"))
    };
    let mut agent = Agent {
        core: AgentCore::new(&exp, index)?,
        lockstep: exp.experiment.clock == ClockKind::Lockstep,
        next: 0,
        detections: BTreeMap::new(),
        vio: BTreeMap::new(),
        latest_vio: None,
        vio_arrived: None,
        links: Links::new(&exp, index),
        comm: comm.clone(),
        tx,
        state_subs: Vec::new(),
        drops: DropCounts::default(),
        log: RowWriter::create(&crate::rundir::RunDir::new(&args.out).agent_csv(me.as_str()))?,
        state_out: Outlet::declare(&comm, outlet(Topic::State)?).await?,
        cmd_out: Outlet::declare(&session, outlet(Topic::Cmd)?).await?,
        telemetry_out: Outlet::declare(&session, outlet(Topic::Telemetry)?).await?,
        last_sent: None,
        prev_state: None,
        ticks_done: 0,
        stop: false,
        latency_us: Vec::new(),
        boxless_ticks: 0,
        tello: None,
        landed_because: None,
        perception,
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
    // A Tello takes off before the token goes up: the run starts with every drone in the air.
    if let Some(cfg) = agent.exp.tello.clone() {
        let drone = args.tello_address(&agent.exp, index)?;
        let outlets = LinkOutlets {
            vio: Outlet::declare(&session, outlet(Topic::Vio)?).await?,
            camera: Outlet::declare(&session, outlet(Topic::Camera)?).await?,
        };
        let yaw = agent.exp.robots[index].yaw;
        let link =
            TelloLink::start(&cfg, drone, index, yaw, swarm.clone(), me.clone(), outlets).await?;
        // A panic anywhere in this process lands the drone before the process dies.
        let tello = link.tello().clone();
        let default_hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            tello.land_now();
            default_hook(info);
        }));
        agent.tello = Some(link);
    }
    // The token goes up after the subscriptions, so the simulator starts only when this agent
    // can hear tick 0.
    let alive = bus::key(format!("{base}/alive"))?;
    // On a separate communication network the neighbours watch the token there. Our state
    // subscriptions went out before it, so a neighbour that sees it has them too (Zenoh keeps
    // declarations in order along a route); once we see every neighbour's, the paths both ways
    // are set up, and only then does the main token tell the simulator to start — otherwise
    // tick 0's states could cross two routers before the subscriptions did and be lost.
    let comm_token = if separate_comm {
        let token = comm
            .liveliness()
            .declare_token(alive.clone())
            .await
            .map_err(|e| anyhow::anyhow!("liveliness token (comm): {e}"))?;
        let neighbours: Vec<String> = agent
            .exp
            .ever_neighbours(index)
            .into_iter()
            .map(|j| agent.exp.robots[j].name.clone())
            .collect();
        if let Err(missing) =
            super::wait_for_tokens(&comm, &swarm, &neighbours, Duration::from_secs(30)).await
        {
            tracing::warn!("neighbours not visible on the communication network: {missing:?}");
        }
        Some(token)
    } else {
        None
    };
    let token = session
        .liveliness()
        .declare_token(alive)
        .await
        .map_err(|e| anyhow::anyhow!("liveliness token: {e}"))?;

    let stall = Duration::from_secs_f64(agent.exp.agent.stall_timeout_s);
    let mut last_progress = Instant::now();
    let mut signal = std::pin::pin!(shutdown_signal());
    let result = loop {
        let inbound = tokio::select! {
            msg = rx.recv() => msg,
            _ = &mut signal => { tracing::info!("{me}: signal, stopping"); break Ok(()); }
            _ = tokio::time::sleep(agent.wake_in()) => None,
        };
        if let Err(e) = agent.run_overdue_tick().await {
            break Err(e);
        }
        if let Some(inbound) = inbound {
            let before = agent.ticks_done;
            if let Err(e) = agent.handle(inbound).await {
                break Err(e);
            }
            if agent.ticks_done != before {
                last_progress = Instant::now();
            }
        }
        if let Some(link) = &mut agent.tello
            && let Some(why) = link.idle()
        {
            tracing::warn!("{me}: {why}: landing");
            agent.landed_because = Some(why);
            agent.stop = true;
        }
        if agent.stop {
            break Ok(());
        }
        if agent.lockstep && last_progress.elapsed() > stall {
            break Err(anyhow::anyhow!(
                "{me}: no progress for {:.0} s at tick {} ({})",
                stall.as_secs_f64(),
                agent.next,
                agent.waiting_for()
            ));
        }
    };
    drop(token);
    drop(comm_token);
    if let Some(link) = &mut agent.tello {
        let why = match (&agent.landed_because, &result) {
            (Some(w), _) => w.clone(),
            (None, Ok(())) => "the run is over".to_owned(),
            (None, Err(e)) => format!("{e:#}"),
        };
        // A second signal while landing cuts the motors.
        link.land(&why, shutdown_signal()).await;
    }
    let result = match (result, agent.landed_because.clone()) {
        (Ok(()), Some(why)) => Err(anyhow::anyhow!("{me}: landed by the watchdog: {why}")),
        (r, _) => r,
    };
    agent.write_stats(&args.out)?;
    if let Err(e) = session.close().await {
        tracing::warn!("closing the Zenoh session: {e}");
    }
    if separate_comm && let Err(e) = comm.close().await {
        tracing::warn!("closing the communication-network session: {e}");
    }
    result
}

impl Agent {
    /// One frame's boxes, from the bus or from this agent's own detector.
    async fn on_detections(&mut self, d: Detections, key: &str) -> anyhow::Result<()> {
        if d.header.robot != self.me {
            self.drops.count("wrong_robot", key);
            return Ok(());
        }
        let k = d.header.tick;
        if self.lockstep {
            if k > self.next + FUTURE_WINDOW {
                self.drops.count("future_tick", key);
            } else if k < self.next {
                self.drops.count("duplicate_tick", key);
                self.resend(k).await?;
            } else if self.detections.insert(k, d).is_some() {
                self.drops.count("duplicate_tick", key);
            }
            self.run_ready_ticks().await?;
        } else if k < self.next {
            self.drops.count("late", key);
        } else {
            if self.latest_vio.as_ref().is_some_and(|v| v.header.tick == k) {
                self.vio_arrived = None; // this tick's VIO is served
            }
            self.run_realtime_tick(d).await?;
        }
        Ok(())
    }

    async fn handle(&mut self, inbound: Inbound<Input>) -> anyhow::Result<()> {
        let Inbound { tag, key, payload } = inbound;
        match tag {
            Input::Detections => {
                let Some(d) = decode_counted::<Detections>(&payload, &key, &mut self.drops) else {
                    return Ok(());
                };
                self.on_detections(d, &key).await?;
            }
            Input::Camera => self.on_camera(&key, &payload).await?,
            Input::Vio => {
                let Some(v) = decode_counted::<Vio>(&payload, &key, &mut self.drops) else {
                    return Ok(());
                };
                if v.header.robot != self.me {
                    self.drops.count("wrong_robot", &key);
                    return Ok(());
                }
                if self.lockstep {
                    let k = v.header.tick;
                    if k > self.next + FUTURE_WINDOW {
                        self.drops.count("future_tick", &key);
                    } else if k < self.next || self.vio.insert(k, v).is_some() {
                        self.drops.count("duplicate_tick", &key);
                    }
                    self.run_ready_ticks().await?;
                } else if self.latest_vio.as_ref().is_some_and(|l| l.header.tick > v.header.tick) {
                    self.drops.count("late", &key);
                } else if self.tello.is_some() {
                    // A Tello's state comes at its own rate, not per camera frame: it is the
                    // latest VIO for the next frame's tick, never a tick of its own.
                    self.latest_vio = Some(v);
                } else {
                    // A previous VIO tick still waiting for its detections runs now, boxless.
                    self.run_overdue_tick_now().await?;
                    self.latest_vio = Some(v);
                    self.vio_arrived = Some(Instant::now());
                }
            }
            Input::State => self.on_state(&key, &payload).await?,
            Input::Clock => {
                if let Some(c) = decode_counted::<Clock>(&payload, &key, &mut self.drops) {
                    self.stop |= c.stop;
                    if self.lockstep && !c.stop {
                        if c.tick > self.next + FUTURE_WINDOW {
                            self.drops.count("future_tick", &key);
                        } else if c.tick >= self.next {
                            self.links.on_clock(c.tick, c.topology_tick);
                            self.run_ready_ticks().await?;
                        }
                    }
                }
            }
            Input::Topology => {
                let Some(t) = decode_counted::<Topology>(&payload, &key, &mut self.drops) else {
                    return Ok(());
                };
                if self.lockstep && t.header.tick > self.next + FUTURE_WINDOW {
                    // Bounded memory: no graph is published that far ahead of the clock.
                    self.drops.count("future_tick", &key);
                    return Ok(());
                }
                match self.links.on_topology(&t) {
                    Ok(new) => {
                        for j in new {
                            self.subscribe_state(j).await?;
                        }
                    }
                    Err(reason) => self.drops.count(reason, &key),
                }
                if self.lockstep {
                    self.run_ready_ticks().await?;
                }
            }
            Input::Alive => {
                let robot = Key::parse(&key).ok().and_then(|k| k.robot().cloned());
                if let Some(j) = robot.and_then(|r| self.exp.robot_index(r.as_str())) {
                    self.links.on_alive(j, payload.first() == Some(&1));
                }
            }
        }
        Ok(())
    }

    /// Subscribes to robot j's state (once).
    async fn subscribe_state(&mut self, j: usize) -> anyhow::Result<()> {
        if j == self.index || self.links.subscribed[j] {
            return Ok(());
        }
        let swarm = self.exp.swarm()?;
        let key = bus::key(format!("advswarm/{swarm}/{}/state", self.exp.robots[j].name))?;
        self.state_subs.push(bus::subscribe(&self.comm, key, Input::State, self.tx.clone()).await?);
        self.links.subscribed[j] = true;
        Ok(())
    }

    async fn on_state(&mut self, key: &str, payload: &[u8]) -> anyhow::Result<()> {
        let Some(s) = decode_counted::<State>(payload, key, &mut self.drops) else {
            return Ok(());
        };
        let Some(j) = self.exp.robot_index(s.header.robot.as_str()) else {
            self.drops.count("unknown_robot", key);
            return Ok(());
        };
        // The header must name the robot the key names: otherwise one robot could speak for another.
        if Key::parse(key).ok().and_then(|k| k.robot().cloned()) != Some(s.header.robot.clone()) {
            self.drops.count("key_mismatch", key);
            return Ok(());
        }
        if j == self.index {
            return Ok(()); // our own state, echoed by the subscription
        }
        let position = [s.position[0], s.position[1]];
        if !position.iter().all(|v| v.is_finite()) {
            self.drops.count("non_finite", key);
            return Ok(());
        }
        let k = s.header.tick;
        // A neighbour still on its prior x̂_0 = 0 would pull the team toward the landmark.
        let usable = (s.localized != Some(false)).then_some(position);
        match self.links.on_state(j, k, usable, self.lockstep, self.next, FUTURE_WINDOW) {
            Err(reason) => self.drops.count(reason, key),
            Ok(()) if !self.lockstep => {
                let now = super::unix_ns();
                if s.header.stamp_ns <= now && self.latency_us.len() < 1_000_000 {
                    self.latency_us.push((now - s.header.stamp_ns) as f64 * 1e-3);
                }
            }
            Ok(()) => {}
        }
        if self.lockstep {
            self.run_ready_ticks().await?;
        }
        Ok(())
    }

    /// Lockstep: runs every tick whose inputs are complete, in order.
    async fn run_ready_ticks(&mut self) -> anyhow::Result<()> {
        loop {
            let k = self.next;
            if !self.detections.contains_key(&k) || !self.vio.contains_key(&k) {
                return Ok(());
            }
            let Some((topology_tick, graph)) = self.links.lockstep_graph(k, &self.exp) else {
                return Ok(());
            };
            let Ok((states, unlocalized)) = self.links.lockstep_states(k, graph) else {
                return Ok(());
            };
            self.links.stats.unlocalized += unlocalized;
            let (Some(d), Some(v)) = (self.detections.remove(&k), self.vio.remove(&k)) else {
                return Ok(());
            };
            let t = d.header.stamp_ns as f64 * 1e-9;
            let mut out = self.core.tick(k, t, &d, &v, &states, 0)?;
            out.row.topology_tick = topology_tick;
            self.publish(k, out).await?;
            self.links.prune(k);
        }
    }

    /// How long the loop may sleep: until a pending VIO tick is overdue (realtime), else 0.5 s.
    fn wake_in(&self) -> Duration {
        // A drone in the air is looked after between ticks too (TelloLink::idle).
        let idle = Duration::from_millis(if self.tello.is_some() { 100 } else { 500 });
        match (self.lockstep, self.vio_arrived) {
            (false, Some(at)) => {
                let grace = Duration::from_secs_f64(self.exp.agent.detections_grace_s);
                (at + grace).saturating_duration_since(Instant::now()).min(idle)
            }
            _ => idle,
        }
    }

    /// Realtime: runs the pending VIO tick without boxes if its detections are overdue.
    async fn run_overdue_tick(&mut self) -> anyhow::Result<()> {
        let grace = Duration::from_secs_f64(self.exp.agent.detections_grace_s);
        if !self.lockstep && self.vio_arrived.is_some_and(|at| at.elapsed() >= grace) {
            self.run_overdue_tick_now().await?;
        }
        Ok(())
    }

    /// Realtime: runs the pending VIO tick (if its detections never came) without boxes.
    async fn run_overdue_tick_now(&mut self) -> anyhow::Result<()> {
        let Some(v) = self.latest_vio.clone() else { return Ok(()) };
        if self.vio_arrived.take().is_none() || v.header.tick < self.next {
            return Ok(());
        }
        self.boxless_ticks += 1;
        let d = Detections {
            header: v.header.clone(),
            image_width: 0,
            image_height: 0,
            boxes: Vec::new(),
        };
        self.run_realtime_tick(d).await
    }

    /// Realtime: one tick on the detections just received.
    async fn run_realtime_tick(&mut self, d: Detections) -> anyhow::Result<()> {
        let Some(v) = self.latest_vio.clone() else {
            self.drops.count("no_vio_yet", "vio");
            return Ok(());
        };
        let k = d.header.tick;
        let t = d.header.stamp_ns as f64 * 1e-9;
        let (topology_tick, states, unusable) = self.links.realtime_states(t);
        let mut out = self.core.tick(k, t, &d, &v, &states, unusable)?;
        out.row.topology_tick = topology_tick;
        self.publish(k, out).await
    }

    async fn publish(&mut self, k: u64, mut out: TickOutput) -> anyhow::Result<()> {
        if !self.lockstep {
            // Realtime: the state carries its publish time so neighbours can measure latency.
            out.state.header.stamp_ns = super::unix_ns();
        }
        // State before cmd: the simulator advances on the cmds, and by then every neighbour
        // must be able to have this tick's state.
        self.state_out.send(&out.state).await?;
        self.telemetry_out.send(&out.telemetry).await?;
        self.cmd_out.send(&out.command).await?;
        if let Some(link) = &mut self.tello {
            link.set_rc(out.command.rc);
            let p = &out.state.covariance.0;
            let std = p[0].max(p[7]).max(0.0).sqrt();
            if let Some(why) = link.check(std, out.state.position_measured) {
                tracing::warn!("{}: {why}: landing", self.me);
                self.landed_because = Some(why);
                self.stop = true;
            }
        }
        self.prev_state = self.last_sent.take().map(|(_, state, _)| state);
        self.last_sent =
            Some((k, self.state_out.last_bytes().to_vec(), self.cmd_out.last_bytes().to_vec()));
        self.log.append(&out.row)?;
        self.next = k + 1;
        self.ticks_done += 1;
        Ok(())
    }

    /// The simulator repeated tick k (it has not heard our cmd): say it again.
    async fn resend(&mut self, k: u64) -> anyhow::Result<()> {
        if let Some((tick, state, cmd)) = &self.last_sent
            && *tick == k
        {
            if let Some(prev) = &self.prev_state {
                self.state_out.send_bytes(prev.clone()).await?;
            }
            self.state_out.send_bytes(state.clone()).await?;
            self.cmd_out.send_bytes(cmd.clone()).await?;
        }
        Ok(())
    }

    fn waiting_for(&self) -> String {
        let k = self.next;
        let mut missing = Vec::new();
        if !self.detections.contains_key(&k) {
            missing.push(format!("{} of tick {k}", self.exp.detections_topic(self.index)));
        }
        if !self.vio.contains_key(&k) {
            missing.push(format!("vio of tick {k}"));
        }
        if let Some(m) = self.links.describe_missing(k) {
            missing.push(m);
        } else if let Some((_, graph)) = self.links.lockstep_graph(k, &self.exp)
            && let Err(j) = self.links.lockstep_states(k, graph)
        {
            missing.push(format!("state of {} for tick {}", self.exp.robots[j].name, k - 1));
        }
        if missing.is_empty() { "nothing missing".into() } else { missing.join(", ") }
    }

    fn write_stats(&mut self, out: &std::path::Path) -> anyhow::Result<()> {
        let samples = self.latency_us.len();
        let stats = crate::stats::AgentStats {
            peak_rss_mib: super::peak_rss_mib(),
            neighbour_latency_us: crate::stats::Percentiles::of(&mut self.latency_us)
                .map(|p| crate::stats::Percentiles { samples: Some(samples), ..p }),
            robot: self.me.as_str().to_owned(),
            ticks: self.ticks_done,
            dropped: self.drops.clone(),
            dropped_total: self.drops.total(),
            neighbours_stale: self.links.stats.slow + self.links.stats.gone,
            links: self.links.stats.clone(),
            ticks_without_detections: self.boxless_ticks,
            tello: self.tello.as_ref().map(TelloLink::stats),
            landed_because: self.landed_because.clone(),
            perception: self.perception.as_ref().map(camera::Perception::stats),
        };
        let path = crate::rundir::RunDir::new(out).agent_stats(self.me.as_str());
        crate::rundir::write_json(&path, &stats)
    }
}
