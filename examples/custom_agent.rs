//! A robot agent written against the library crates' public API only, with a consensus law of
//! its own, that takes the place of the built-in agent (`advswarm agent`) for one robot of a
//! lockstep run. It reuses the agent crate's estimator, track initiator, tilt, tilt limit,
//! altitude loop and Tello rc mapping, and replaces eq. ctrl_pr with a saturated consensus:
//!
//! ```text
//! u_i = −k_p Σ_j a_ij sat_c((p̂_i − p*_i) − (p̂_j − p*_j)) − k_v (v̂_i − v_ref) + v̇_ref
//! sat_c(e) = e · min(1, c / ‖e‖)        (each disagreement saturated radially at c = 0.3 m)
//! ```
//!
//! k_p = `[coordination] gains.alpha`, k_v = `gains.gamma`; v_ref, v̇_ref the paper's reference.
//! It converges (p̈_i = u_i, undirected connected graph, p̃ = p − p*, ṽ = v − v_ref): sat_c is the
//! gradient of the convex Huber potential H_c (‖e‖²/2 inside c, c‖e‖ − c²/2 outside), so
//! V = k_p Σ_{i<j} a_ij H_c(p̃_i − p̃_j) + ½ Σ_i ‖ṽ_i‖² has V̇ = −k_v Σ_i ‖ṽ_i‖² ≤ 0; by LaSalle
//! the motion ends where ṽ ≡ 0 and Σ_j a_ij sat_c(p̃_i − p̃_j) = 0 for all i, where along any
//! direction d the robot with the largest d·p̃_i has its neighbours level with it (each term has
//! the sign of d·(p̃_i − p̃_j)), and by connectivity everyone is: p̃_i = p̃_j, the formation. Near
//! it the law is eq. ctrl_pr; far from it a neighbour pulls with at most k_p·c (0.22 m/s² with
//! the paper's gains), inside the 10° tilt limit (1.73 m/s²), which so does not break the
//! argument. Beside a built-in robot (linear law) the pair's relative motion has the convex
//! potential k_p(‖e‖²/2 + H_c(e))/2 and converges the same way.
//!
//! The schedule is the built-in agent's lockstep one (nodes/src/agent/lockstep.rs, links.rs):
//! tick k runs once its detections, VIO and clock (naming the graph in force) and every
//! neighbour's state of k − 1 are in; it publishes `state` then `cmd`, again byte for byte when
//! the simulator repeats the tick, and exits 0 on the stop clock. It writes no file: the
//! launcher logs the robot from its messages (`agent-<robot>.csv`).
//!
//! ```text
//! cargo build --example custom_agent
//! advswarm run configs/agents/exp01-rust-agent.toml     # robot r2 flown by this program
//! ```
//!
//! The launcher starts it as `custom_agent --robot R --config PATH --seed N --run-id N --out DIR
//! --connect EP [--connect EP ...] [--credentials DIR]`.

use advswarm_agent::camera::{PinholeCamera, to_calibration};
use advswarm_agent::coordination::{AltitudePid, ConsensusGains, tilt_from_acceleration};
use advswarm_agent::estimator::{Estimator, StepInput};
use advswarm_agent::initiation::{Initiator, TrackStart};
use advswarm_agent::localization::BoxObservation;
use advswarm_agent::pipeline::{CoordinationConfig, attitude_from_wxyz};
use advswarm_bus::security::{Identity, file_wants_tls, serialize_zenoh_for_tls};
use advswarm_bus::{self as bus, BusContext, Inbound, Outlet, Payload, SessionMode, SessionSpec};
use advswarm_experiment::{ClockKind, Experiment, role::Role};
use advswarm_protocol::{
    Clock, Command, Covariance6, Detection, Detections, Header, Key, Message, State, Topic,
    Topology, Vio, decode,
};
use anyhow::{Context, bail, ensure};
use clap::Parser;
use nalgebra::{Vector2, Vector3};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;
use tokio::sync::mpsc;
use tracing_subscriber::EnvFilter;

/// c of sat_c: the disagreement, m, beyond which a neighbour's pull stops growing.
const SAT_RADIUS_M: f64 = 0.3;
/// Inputs more ticks than this ahead of the next tick are dropped (as the built-in agent does).
const FUTURE_WINDOW: u64 = 64;

/// The command line the launcher gives an agent program.
#[derive(Debug, Parser)]
#[command(about = "A robot agent with a saturated consensus law (lockstep runs)")]
struct Args {
    /// The robot this agent flies (a name from the experiment's [[robots]]).
    #[arg(long)]
    robot: String,
    /// The experiment file (TOML) every process of the run reads.
    #[arg(long)]
    config: PathBuf,
    /// Seed, overriding `experiment.seed` (a jittered clock's stamps depend on it).
    #[arg(long)]
    seed: Option<u64>,
    /// The run's nonce: every header sent carries it; inputs of other runs are dropped.
    #[arg(long, default_value_t = 0)]
    run_id: u64,
    /// The run's directory (the launcher writes this robot's log there, from its messages).
    #[arg(long)]
    out: PathBuf,
    /// Zenoh endpoint to connect to (repeatable); none: `network.connect`.
    #[arg(long)]
    connect: Vec<String>,
    /// With `[security]`: the credentials directory (else `security.credentials`).
    #[arg(long)]
    credentials: Option<PathBuf>,
}

/// Which subscription a sample came from.
#[derive(Debug, Clone, Copy)]
enum Tag {
    Detections,
    Vio,
    Clock,
    Topology,
    State,
}

/// sat_c(e) = e · min(1, c / ‖e‖).
fn sat(e: Vector2<f64>, c: f64) -> Vector2<f64> {
    let norm = e.norm();
    if norm > c { e * (c / norm) } else { e }
}

/// The law, u_i = −k_p Σ_j a_ij sat_c(p̃_i − p̃_j) − k_v ṽ_i + v̇_ref, over this tick's
/// `neighbours` (a_ij, p̂_j, p*_j) in robot order; `None` when an input made it non-finite.
fn saturated_consensus(
    gains: &ConsensusGains,
    (position, offset, velocity_error): (Vector2<f64>, Vector2<f64>, Vector2<f64>),
    neighbours: &[(f64, Vector2<f64>, Vector2<f64>)],
    rate: Vector2<f64>,
) -> Option<Vector2<f64>> {
    let own = position - offset;
    let pull = neighbours
        .iter()
        .fold(Vector2::zeros(), |sum, (a, p, o)| sum + sat(own - (p - o), SAT_RADIUS_M) * *a);
    let u = -gains.alpha * pull - gains.gamma * velocity_error + rate;
    u.iter().all(|c| c.is_finite()).then_some(u)
}

/// What the lockstep schedule holds between inputs (nodes/src/agent/{lockstep,links}.rs).
#[derive(Default)]
struct Inbox {
    /// The next tick to run.
    next: u64,
    detections: BTreeMap<u64, Detections>,
    vio: BTreeMap<u64, Vio>,
    /// Per tick, the first tick of the published graph its clock names (None: σ(t) configured).
    clocks: BTreeMap<u64, Option<u64>>,
    /// This robot's row a_i· of each published graph, in config robot order, by first tick.
    graphs: BTreeMap<u64, Vec<f64>>,
    /// Neighbours' x-y positions by (tick, robot); None: not localized yet, left out.
    states: BTreeMap<(u64, usize), Option<[f64; 2]>>,
}

/// One robot's agent: the reused estimation and mapping pieces, the schedule, the outputs.
struct Agent {
    exp: Experiment,
    me: usize,
    run: u64,
    offsets: Vec<Vector2<f64>>,
    camera: PinholeCamera,
    estimator: Estimator,
    initiator: Initiator,
    altitude: AltitudePid,
    /// Gains, reference, tilt limit and rc mapping.
    coordination: CoordinationConfig,
    last_t: Option<f64>,
    inbox: Inbox,
    state_out: Outlet,
    cmd_out: Outlet,
    /// The last tick run with its encoded state, and the state before it, for resends.
    last_sent: Option<(u64, Payload)>,
    prev_state: Option<Payload>,
    dropped: u64,
}

impl Agent {
    async fn new(
        exp: Experiment,
        me: usize,
        run: u64,
        bus: &zenoh::Session,
    ) -> anyhow::Result<Self> {
        let id = exp.robot_id(me);
        let key =
            |topic| Key::per_robot(exp.swarm().clone(), id.clone(), topic).map(|k| k.to_key_expr());
        let c = exp.coordination.clone();
        c.validate().context("[coordination]")?;
        let start =
            if exp.agent.hold_until_fix { TrackStart::HoldUntilFix } else { TrackStart::Prior };
        Ok(Self {
            offsets: exp.robots.iter().map(|r| Vector2::from(r.offset)).collect(),
            camera: PinholeCamera::new(&exp.estimator.camera).context("[estimator.camera]")?,
            estimator: Estimator::new(&exp.estimator).context("[estimator]")?,
            initiator: Initiator::new(start),
            altitude: AltitudePid::new(c.altitude).context("[coordination] altitude")?,
            coordination: c,
            last_t: None,
            inbox: Inbox::default(),
            state_out: Outlet::declare(bus, key(Topic::State)?).await?,
            cmd_out: Outlet::declare(bus, key(Topic::Cmd)?).await?,
            last_sent: None,
            prev_state: None,
            dropped: 0,
            exp,
            me,
            run,
        })
    }

    /// Handles inputs until the stop clock or a signal (Ok), or until no tick has run for
    /// `agent.stall_timeout_s` (an error naming the tick).
    async fn run(&mut self, rx: &mut mpsc::UnboundedReceiver<Inbound<Tag>>) -> anyhow::Result<()> {
        let stall = self.exp.agent.stall_timeout_s;
        let stall = advswarm_experiment::config::duration("agent.stall_timeout_s", stall)?;
        let mut signal = std::pin::pin!(bus::process::shutdown_signal());
        let (mut progress, mut done) = (Instant::now(), 0);
        loop {
            let inbound = tokio::select! {
                m = rx.recv() => m.context("the subscriptions closed")?,
                () = &mut signal => return Ok(()),
                () = tokio::time::sleep_until((progress + stall).into()) => {
                    bail!("no tick for {stall:?}, waiting at tick {}", self.inbox.next)
                }
            };
            if self.handle(inbound).await? {
                let (ticks, dropped) = (self.inbox.next, self.dropped);
                tracing::info!("stop clock: {ticks} ticks run, {dropped} inputs dropped");
                return Ok(());
            }
            if self.inbox.next != done {
                (progress, done) = (Instant::now(), self.inbox.next);
            }
        }
    }

    /// Decodes a sample of this run (another schema fails to decode) whose header names the
    /// robot its key names, and, when `ticked`, whose stamp is its tick's and whose tick is at
    /// most [`FUTURE_WINDOW`] ahead; anything else is dropped and counted.
    fn accept<M: Message>(&mut self, m: &Inbound<Tag>, ticked: bool) -> Option<M> {
        let msg = decode::<M>(&m.payload.to_bytes()).ok();
        let ok = msg.as_ref().is_some_and(|msg| {
            let h = msg.header();
            let key_robot = Key::parse(&m.key).ok().and_then(|k| k.robot().cloned());
            h.run == self.run
                && key_robot.is_none_or(|r| r == h.robot)
                && (!ticked || self.current(h))
        });
        self.dropped += u64::from(!ok);
        msg.filter(|_| ok)
    }

    /// A lockstep header's stamp is its tick's, and the tick at most [`FUTURE_WINDOW`] ahead.
    fn current(&self, h: &Header) -> bool {
        h.stamp_ns == self.exp.lockstep_stamp_ns(h.tick)
            && h.tick <= self.inbox.next + FUTURE_WINDOW
    }

    /// One input, then every tick it completes; true on the stop clock.
    async fn handle(&mut self, m: Inbound<Tag>) -> anyhow::Result<bool> {
        let next = self.inbox.next;
        match m.tag {
            Tag::Clock => {
                let Some(c) = self.accept::<Clock>(&m, false) else { return Ok(false) };
                if c.stop {
                    return Ok(true); // never refused for its tick or stamp
                }
                if c.tick >= next && self.current(&c.header) {
                    self.inbox.clocks.insert(c.tick, c.topology_tick);
                }
            }
            Tag::Topology => {
                let Some(t) = self.accept::<Topology>(&m, false) else { return Ok(false) };
                match self.row_of(&t) {
                    Some(row) if t.header.tick <= next + FUTURE_WINDOW => {
                        self.inbox.graphs.insert(t.header.tick, row);
                    }
                    _ => self.dropped += 1,
                }
            }
            Tag::Detections => {
                let Some(d) = self.accept::<Detections>(&m, true) else { return Ok(false) };
                let k = d.header.tick;
                if k >= next {
                    self.inbox.detections.entry(k).or_insert(d);
                } else if self.last_sent.as_ref().is_some_and(|(last, _)| *last == k) {
                    self.resend().await?; // the simulator repeats the tick just run
                }
            }
            Tag::Vio => {
                let Some(v) = self.accept::<Vio>(&m, true) else { return Ok(false) };
                if v.header.tick >= next {
                    self.inbox.vio.entry(v.header.tick).or_insert(v);
                }
            }
            Tag::State => {
                let Some(s) = self.accept::<State>(&m, true) else { return Ok(false) };
                let (k, p) = (s.header.tick, [s.position[0], s.position[1]]);
                match self.exp.robot_index(s.header.robot.as_str()) {
                    Some(j) if j != self.me && p.iter().all(|v| v.is_finite()) && k + 1 >= next => {
                        // A neighbour still on its prior x̂_0 = 0 would pull the team off.
                        let usable = (s.localized != Some(false)).then_some(p);
                        self.inbox.states.entry((k, j)).or_insert(usable);
                    }
                    _ => self.dropped += 1,
                }
            }
        }
        self.run_ready_ticks().await?;
        Ok(false)
    }

    /// This robot's row of a published graph in config robot order; None when its robots are
    /// not the experiment's or a weight is negative or not finite (the diagonal is ignored).
    fn row_of(&self, t: &Topology) -> Option<Vec<f64>> {
        let ids = self.exp.robot_ids();
        let ok = t.len() == ids.len() && t.adjacency.iter().all(|w| w.is_finite() && *w >= 0.0);
        let i = t.index_of(&ids[self.me]).filter(|_| ok)?;
        let weight = |(j, id)| Some(if j == self.me { 0.0 } else { t.weight(i, t.index_of(id)?)? });
        ids.iter().enumerate().map(weight).collect()
    }

    /// This robot's row of the graph the clock of k names (published, or the configured σ(t)),
    /// once that clock and graph are in.
    fn weights_at(&self, k: u64) -> Option<Vec<f64>> {
        match self.inbox.clocks.get(&k)? {
            Some(from) => self.inbox.graphs.get(from).cloned(),
            None => {
                let graph = &self.exp.schedule().at(k)?.graph;
                Some((0..self.exp.robots.len()).map(|j| graph.weight(self.me, j)).collect())
            }
        }
    }

    /// Runs every tick whose inputs are complete, in order.
    async fn run_ready_ticks(&mut self) -> anyhow::Result<()> {
        loop {
            let (b, k) = (&self.inbox, self.inbox.next);
            let Some(row) = self.weights_at(k) else { return Ok(()) };
            if !b.detections.contains_key(&k) || !b.vio.contains_key(&k) {
                return Ok(());
            }
            let mut neighbours = Vec::new();
            for (j, &a) in row.iter().enumerate().filter(|&(_, &a)| a > 0.0 && k > 0) {
                match b.states.get(&(k - 1, j)) {
                    None => return Ok(()), // neighbour j's state of k − 1 is not in yet
                    Some(p) => neighbours.extend(p.map(|p| (a, Vector2::from(p), self.offsets[j]))),
                }
            }
            let b = &mut self.inbox;
            let (Some(d), Some(v)) = (b.detections.remove(&k), b.vio.remove(&k)) else {
                return Ok(());
            };
            self.tick(&d, &v, &neighbours).await?;
            let b = &mut self.inbox;
            b.next = k + 1;
            b.states = b.states.split_off(&(k, 0));
            b.clocks = b.clocks.split_off(&(k + 1));
            if let Some(Some(from)) = b.clocks.get(&(k + 1)) {
                b.graphs = b.graphs.split_off(from);
            }
        }
    }

    /// Tick k: estimator → initiator → the saturated law → tilt → limit → altitude → rc; then
    /// `state` and `cmd`.
    async fn tick(
        &mut self,
        d: &Detections,
        v: &Vio,
        neighbours: &[(f64, Vector2<f64>, Vector2<f64>)],
    ) -> anyhow::Result<()> {
        let (k, t) = (d.header.tick, d.header.stamp_ns as f64 * 1e-9);
        // Boxes in the calibration's pixels (the oracle's 0 × 0 are); another aspect: none.
        let calibration = (self.exp.estimator.camera.width, self.exp.estimator.camera.height);
        let scale = to_calibration((d.image_width, d.image_height), calibration);
        let boxes: Vec<BoxObservation> = scale.map_or_else(Vec::new, |[sx, sy]| {
            let scaled = |b: &Detection| BoxObservation {
                class: i64::from(b.class),
                conf: b.conf,
                xywh: [b.xywh[0] * sx, b.xywh[1] * sy, b.xywh[2] * sx, b.xywh[3] * sy],
            };
            d.boxes.iter().map(scaled).collect()
        });
        let c = &self.coordination;
        let nominal = self.exp.experiment.dt_s;
        let dt = self.last_t.map_or(nominal, |p| t - p);
        let attitude = attitude_from_wxyz(&v.attitude);
        let v_ref = c.reference.velocity(k);
        let v_ref3 = Vector3::new(v_ref.x, v_ref.y, 0.0);
        let input = StepInput {
            t,
            r_wc: self.camera.r_wc(&attitude),
            velocity: Some(Vector3::from(v.velocity) - v_ref3), // the filter estimates ṽ
            boxes: &boxes,
        };
        let step = self.estimator.step(&input).with_context(|| format!("tick {k}: estimator"))?;
        self.initiator.observe(step.accepted.is_some());
        let (x, p) = (step.state.x, step.state.p);
        let own = (x.xy(), self.offsets[self.me], Vector2::new(x[3], x[4]));
        let u = match c.reference.rate(k, if dt > 0.0 { dt } else { nominal }) {
            // Hover until the first fix: x̂ is still x̂_0 = 0, metres from the truth.
            Ok(rate) if self.initiator.confirmed() => {
                saturated_consensus(&c.gains, own, neighbours, rate).unwrap_or_default()
            }
            _ => Vector2::zeros(),
        };
        let yaw = attitude.euler_angles().2;
        let (tilt, _) = c.saturation.apply(&tilt_from_acceleration(&u, yaw).unwrap_or_default());
        let climb = self.altitude.update(v.height.unwrap_or(x[2]), dt).vertical_speed_m_s;
        let rc = c.rc.from_tilt(&tilt, climb, 0.0).command;
        self.last_t = Some(t);

        let id = self.exp.robot_id(self.me);
        let header = Header::new(self.exp.swarm().clone(), id.clone(), k, d.header.stamp_ns);
        let header = header.in_run(self.run);
        let velocity = [x[3] + v_ref.x, x[4] + v_ref.y, x[5]];
        let state = State {
            header: header.clone(),
            position: [x[0], x[1], x[2]],
            velocity,
            covariance: Covariance6(std::array::from_fn(|n| p[(n / 6, n % 6)])),
            position_measured: step.accepted.is_some(),
            obs_ratio: step.obs_ratio,
            localized: self.initiator.claim(),
            accuses: Vec::new(),
        };
        let rc_wire = [rc.roll, rc.pitch, rc.throttle, rc.yaw];
        let tilt_wire = [tilt.pitch, tilt.roll];
        let cmd =
            Command { header, tilt: tilt_wire, vertical_speed: climb, yaw_rate: 0.0, rc: rc_wire };
        // State before cmd: the simulator advances on the cmds, and by then every neighbour must
        // be able to have this tick's state.
        self.state_out.send(&state).await?;
        self.cmd_out.send(&cmd).await?;
        self.prev_state = self.last_sent.take().map(|(_, s)| s);
        self.last_sent = Some((k, self.state_out.last()));
        Ok(())
    }

    /// The simulator repeated the last tick: the state before it, the last state and the last
    /// cmd again, the same bytes.
    async fn resend(&self) -> anyhow::Result<()> {
        if let Some(prev) = &self.prev_state {
            self.state_out.send_bytes(prev.clone()).await?;
        }
        self.state_out.send_bytes(self.state_out.last()).await?;
        self.cmd_out.send_bytes(self.cmd_out.last()).await
    }
}

async fn run(args: Args) -> anyhow::Result<()> {
    let exp = Experiment::load(&args.config)?;
    let seed = args.seed.unwrap_or(exp.experiment.seed);
    let exp = exp.with_seed(seed);
    let me = exp
        .robot_index(&args.robot)
        .with_context(|| format!("robot {:?} is not in {}", args.robot, args.config.display()))?;
    ensure!(
        exp.experiment.clock == ClockKind::Lockstep
            && !exp.perception.uses_detector()
            && (exp.tello.is_none() && exp.network.comm.is_none())
            && (exp.link_plan().is_none() && exp.faults.is_empty()),
        "custom_agent flies lockstep runs on oracle boxes, without [tello], [network.comm], \
         [network.links] or [[faults]]"
    );
    let (id, swarm) = (exp.robot_id(me).clone(), exp.swarm().clone());
    let mode = exp.security.mode;
    let identity = if mode.is_secure() {
        let dir = args.credentials.or_else(|| exp.security.credentials.as_ref().map(PathBuf::from));
        let dir = dir.context("[security] is on: give --credentials DIR")?;
        Some(Identity { mode, dir, role: Role::Agent(id.clone()), swarm: swarm.as_str().into() })
    } else {
        None
    };
    let spec = SessionSpec {
        connect: if args.connect.is_empty() { exp.network.connect.clone() } else { args.connect },
        mode: Some(SessionMode::Client),
        lease_ms: exp.network.lease_ms,
        identity,
        shared_memory: Some(exp.network.shared_memory),
        ..SessionSpec::default()
    };
    let session = bus::open(&spec).await?;
    let out = args.out.display();
    tracing::info!("{id}: saturated consensus (c = {SAT_RADIUS_M} m), run {}, {out}", args.run_id);

    // Every subscription first, then the token: the simulator starts tick 0 once every agent's
    // token is up, and by then this agent can hear it.
    let (tx, mut rx) = mpsc::unbounded_channel();
    let per_robot =
        |robot, topic| Key::per_robot(swarm.clone(), exp.robot_id(robot).clone(), topic);
    let mut keys = vec![
        (Key::clock(swarm.clone()), Tag::Clock),
        (Key::topology(swarm.clone()), Tag::Topology),
        (per_robot(me, Topic::Vio)?, Tag::Vio),
        (per_robot(me, exp.detections_topic(me))?, Tag::Detections),
    ];
    for j in (0..exp.robots.len()).filter(|&j| j != me) {
        keys.push((per_robot(j, Topic::State)?, Tag::State));
    }
    let mut subs = Vec::new();
    for (key, tag) in keys {
        subs.push(bus::subscribe(&session, key.to_key_expr(), tag, tx.clone()).await?);
    }
    let mut agent = Agent::new(exp, me, args.run_id, &session).await?;
    let alive = Key::alive(swarm, id, args.run_id).to_key_expr();
    let token = session.liveliness().declare_token(alive).await.bus_context(|| "liveliness")?;

    let result = agent.run(&mut rx).await;
    drop((token, subs));
    if let Err(e) = session.close().await {
        tracing::warn!("closing the Zenoh session: {e}");
    }
    result
}

fn main() -> anyhow::Result<()> {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into());
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).init();
    let args = Args::parse();
    if file_wants_tls(&args.config) {
        // SAFETY: no other thread has started yet (tracing's subscriber and clap start none).
        unsafe { serialize_zenoh_for_tls() };
    }
    tokio::runtime::Builder::new_multi_thread().enable_all().build()?.block_on(run(args))
}
