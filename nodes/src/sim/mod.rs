//! `advswarm sim`: the world process. Owns the [`World`], publishes every robot's detections,
//! VIO and ground truth each tick, applies the robots' commands, and drives the clock.
//!
//! Lockstep: tick k's data go out once; the world advances only when every robot's `cmd` of k
//! has arrived. If one is missing for a second, tick k is sent again byte for byte (agents drop
//! the duplicate and repeat their answer), so a message lost while a subscription was still
//! being set up cannot stall the run. Realtime: ticks at `rate_hz` on the wall clock; each robot's
//! latest command is held, and one older than half a second is replaced by hover.
//!
//! With `[tello] virtual = true` each drone is a virtual Tello on UDP
//! ([`crate::tello::fleet`]): its rc comes over the SDK instead of `cmd`, its state strings
//! replace the `vio` key, and the world also flies before the first tick (the agents take off)
//! and after the last (they land).
//!
//! Files: this one sets the world up, waits for the agents, stops the run and writes the stats;
//! `publish` sends a tick's data (and resends it); `lockstep` and `realtime` are the two
//! schedules.

pub mod command;
mod lockstep;
mod publish;
mod realtime;

use crate::launch::NodeArgs;
use crate::perception::camera_out::SimCameras;
use crate::tello::fleet::VirtualFleet;
use crate::tello::video_out::Look;
use advswarm_bus::process::shutdown_signal;
use advswarm_bus::{self as bus, Inbound, Outlet};
use advswarm_experiment::rundir::{self, RunDir};
use advswarm_experiment::runlog::RowWriter;
use advswarm_experiment::stats::DropCounts;
use advswarm_experiment::stats::{Percentiles, SimStats, VirtualTelloStats};
use advswarm_experiment::{ClockKind, Experiment};
use advswarm_protocol::{Clock, ClockMode, Header, Key, RobotId, Selector, SwarmName, Topic};
use advswarm_sim::{DroneSpec, World};
use advswarm_tello::virtual_drone::VirtualTelloConfig;
use anyhow::Context;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// How long the simulator waits for every agent to come up.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(30);
/// Lockstep: resend tick k when a command is missing for this long.
const RESEND_AFTER: Duration = Duration::from_secs(1);
/// Realtime: how long before a tick's due time the timer sleep ends and the spin begins.
const SPIN_MARGIN: Duration = Duration::from_micros(1500);
/// Realtime: a command older than this is replaced by hover.
const COMMAND_TIMEOUT: Duration = Duration::from_millis(500);

/// Virtual Tellos: after the stop tick, how long the world keeps flying for the agents to land.
const LANDING_GRACE: Duration = Duration::from_secs(15);

/// Realtime: the graph in force is published again this often.
const TOPOLOGY_REPEAT: Duration = Duration::from_secs(1);

/// Which outlet a message of the current tick went out on (for resending it).
#[derive(Debug, Clone, Copy)]
enum Slot {
    Clock,
    Topology,
    Detections(usize),
    Camera(usize),
    Vio(usize),
}

struct RobotOutlets {
    detections: Outlet,
    camera: Outlet,
    vio: Outlet,
    truth: Outlet,
}

struct Sim {
    /// The run's nonce, in every header sent; commands of another run are refused.
    run: u64,
    exp: Experiment,
    swarm: SwarmName,
    ids: Vec<RobotId>,
    world: World,
    clock: Outlet,
    topology: Outlet,
    robots: Vec<RobotOutlets>,
    truth_log: RowWriter,
    drops: DropCounts,
    resends: u64,
    /// The encoded messages of the current tick, for resending.
    sent: Vec<(Slot, advswarm_bus::Payload)>,
    /// Realtime: when the topology was last published (it is repeated every
    /// [`TOPOLOGY_REPEAT`] for processes that join or reconnect late).
    topology_sent: Option<Instant>,
    /// Wall time of the tick loop, s.
    loop_s: f64,
    /// Realtime: how late each tick started against its schedule, µs.
    lateness_us: Vec<f64>,
    /// Realtime: ticks that started more than a period late (the schedule was re-anchored).
    skipped_ticks: u64,
    /// `[tello] virtual = true`: the drones answer the SDK over UDP; their rc replaces `cmd`
    /// and their state strings replace the `vio` key.
    fleet: Option<VirtualFleet>,
    /// `[perception] source = "detector"`: each robot's camera is rendered and published on
    /// `<robot>/camera` instead of the oracle's boxes on `<robot>/detections`.
    cameras: Option<SimCameras>,
    /// Time spent rendering, s.
    render_s: f64,
}

/// Runs the simulator until the last tick, a signal, or an error.
pub async fn run(args: &NodeArgs) -> anyhow::Result<()> {
    let exp = args.experiment()?;
    let swarm = exp.swarm().clone();
    let ids: Vec<RobotId> = exp.robot_ids().to_vec();
    let (world, fleet) = build_world(args, &exp).await?;
    // Drones flown over the SDK stream their own video (virtual ones render it in the fleet);
    // only without them does the simulator publish frames on `<robot>/camera` itself.
    let cameras = if exp.perception.uses_detector() && exp.tello.is_none() {
        Some(SimCameras::new(&exp.perception, &world, args.seed(&exp))?)
    } else {
        None
    };
    let session =
        bus::open(&args.session_spec(&exp, advswarm_experiment::role::Role::Sim)?).await?;
    let robots = declare_robot_outlets(&session, &swarm, &ids).await?;
    let (tx, mut rx) = mpsc::unbounded_channel::<Inbound<()>>();
    let _cmds = bus::subscribe(
        &session,
        Selector::every_robot(swarm.clone(), Topic::Cmd)?.to_key_expr(),
        (),
        tx,
    )
    .await?;
    let mut sim = Sim {
        run: args.run_id,
        clock: Outlet::declare(&session, Key::clock(swarm.clone()).to_key_expr()).await?,
        topology: Outlet::declare(&session, Key::topology(swarm.clone()).to_key_expr()).await?,
        truth_log: RowWriter::create(&RunDir::new(&args.out).truth_csv())?,
        drops: DropCounts::default(),
        resends: 0,
        sent: Vec::new(),
        topology_sent: None,
        loop_s: 0.0,
        lateness_us: Vec::new(),
        skipped_ticks: 0,
        fleet,
        cameras,
        render_s: 0.0,
        robots,
        world,
        swarm: swarm.clone(),
        ids,
        exp,
    };

    let timekeeper =
        advswarm_bus::process::declare_timekeeper(&session, &swarm, args.run_id).await?;
    let mut signal = std::pin::pin!(shutdown_signal());
    let result = tokio::select! {
        r = sim.wait_and_run(&session, &mut rx) => r,
        _ = &mut signal => { tracing::info!("sim: signal, stopping"); Ok(()) }
    };
    sim.stop(timekeeper).await;
    let stats = sim.stats();
    let written = rundir::write_json(&RunDir::new(&args.out).sim_stats(), &stats);
    let result = crate::launch::and_stats(advswarm_experiment::role::SIM, result, written);
    if let Err(e) = session.close().await {
        tracing::warn!("closing the Zenoh session: {e}");
    }
    result
}

/// The world with the experiment's drones, and with `[tello] virtual = true` the virtual
/// Tellos flying them (bound to their SDK addresses, the drones on the ground, motors off).
async fn build_world(
    args: &NodeArgs,
    exp: &Experiment,
) -> anyhow::Result<(World, Option<VirtualFleet>)> {
    let virtual_tellos = exp.tello.as_ref().filter(|t| t.virtual_drones).cloned();
    // Virtual Tellos start on the ground with their motors off, as real ones do.
    let ground = |mut p: [f64; 3]| {
        if virtual_tellos.is_some() {
            p[2] = 0.0;
        }
        p
    };
    let drones: Vec<DroneSpec> = exp
        .robots
        .iter()
        .map(|r| DroneSpec { name: r.name.clone(), position: ground(r.position), yaw: r.yaw })
        .collect();
    let mut world = World::new(&exp.world, &drones, args.seed(exp)).context("world")?;
    let fleet = match &virtual_tellos {
        Some(t) => {
            let addresses = (0..exp.robots.len())
                .map(|i| args.tello_address(exp, i))
                .collect::<anyhow::Result<Vec<_>>>()?;
            for i in 0..drones.len() {
                world.set_motors(i, false);
            }
            let cfg = VirtualTelloConfig { rc: exp.world.dynamics.rc, ..Default::default() };
            let yaws: Vec<f64> = exp.robots.iter().map(|r| r.yaw).collect();
            let look = Look::of(&world, exp.perception.render.clone());
            let seed = args.seed(exp);
            Some(VirtualFleet::bind(&addresses, &yaws, &cfg, t.state_hz, look, seed).await?)
        }
        None => None,
    };
    Ok((world, fleet))
}

/// Declares every robot's outlets (detections, camera, VIO, truth), in the order of `ids`.
async fn declare_robot_outlets(
    session: &zenoh::Session,
    swarm: &SwarmName,
    ids: &[RobotId],
) -> anyhow::Result<Vec<RobotOutlets>> {
    let key = |robot: &RobotId, topic: Topic| {
        Key::per_robot(swarm.clone(), robot.clone(), topic)
            .map(|k| k.to_key_expr())
            .map_err(anyhow::Error::from)
    };
    let mut robots = Vec::new();
    for id in ids {
        robots.push(RobotOutlets {
            detections: Outlet::declare(session, key(id, Topic::Detections)?).await?,
            camera: Outlet::declare(session, key(id, Topic::Camera)?).await?,
            vio: Outlet::declare(session, key(id, Topic::Vio)?).await?,
            truth: Outlet::declare(session, key(id, Topic::Truth)?).await?,
        });
    }
    Ok(robots)
}

impl Sim {
    /// Waits for every agent (and the attacker) to come up, flying the world meanwhile, then
    /// runs the tick loop of the experiment's clock, timing it into `loop_s`.
    async fn wait_and_run(
        &mut self,
        session: &zenoh::Session,
        rx: &mut mpsc::UnboundedReceiver<Inbound<()>>,
    ) -> anyhow::Result<()> {
        // Every agent (and the attacker) declares its token once it can hear tick 0.
        let mut waiting: Vec<String> = self.ids.iter().map(|id| id.as_str().to_owned()).collect();
        if !self.exp.attack_targets().is_empty() {
            waiting.push(advswarm_experiment::ATTACKER_NAME.to_owned());
        }
        // Agents flying virtual Tellos take off before they declare their tokens: the world
        // must fly meanwhile.
        let swarm = self.swarm.clone();
        let waited = tokio::select! {
            r = advswarm_bus::process::wait_for_tokens(session, &swarm, self.run, &waiting, STARTUP_TIMEOUT) => r,
            r = self.fly_untimed() => r.map(|()| Ok(()))?,
        };
        waited.map_err(|missing| anyhow::anyhow!("agents never came up: {missing:?}"))?;
        let started = Instant::now();
        let r = match self.exp.experiment.clock {
            ClockKind::Lockstep => self.lockstep(rx).await,
            ClockKind::Realtime => self.realtime(rx).await,
        };
        self.loop_s = started.elapsed().as_secs_f64();
        r
    }

    /// Tells the agents to stop, whatever ended the run, and with virtual Tellos keeps the
    /// world flying until they have landed (at most [`LANDING_GRACE`]).
    async fn stop(&mut self, timekeeper: zenoh::liveliness::LivelinessToken) {
        // Tell the agents to stop, whatever happened; a few times, duplicates are harmless.
        let k = self.exp.experiment.ticks;
        for _ in 0..3 {
            let stop = self.clock_msg(k, self.world.time(), true);
            if let Err(e) = self.clock.send(&stop).await {
                tracing::warn!("sim: cannot publish the stop tick: {e}");
            }
            tokio::time::sleep(Duration::from_millis(30)).await;
        }
        // An agent obeys a stop before the plan's last tick once the clock's source is gone.
        drop(timekeeper);
        // The agents land their drones on the stop tick: keep the world flying until they are
        // down.
        if self.fleet.is_some() {
            let landing = async {
                while !self.fleet.as_ref().is_none_or(VirtualFleet::all_grounded) {
                    if let Err(e) = self.fly_step().await {
                        tracing::warn!("sim: while landing: {e}");
                        return;
                    }
                }
            };
            if tokio::time::timeout(LANDING_GRACE, landing).await.is_err() {
                tracing::warn!("sim: drones still flying {LANDING_GRACE:?} after the stop tick");
            }
        }
    }

    /// The run's `sim.stats.json`: drops, resends, the loop's speed and lateness, and the
    /// virtual Tellos' state at exit.
    fn stats(&mut self) -> SimStats {
        let ticks = self.exp.experiment.ticks as f64;
        SimStats {
            dropped: self.drops.clone(),
            resends: self.resends,
            loop_s: self.loop_s,
            ticks_per_s: if self.loop_s > 0.0 { ticks / self.loop_s } else { 0.0 },
            tick_lateness_us: Percentiles::of(&mut self.lateness_us),
            late_ticks_reanchored: self.skipped_ticks,
            perception: self.exp.perception.source.as_str().to_owned(),
            render_s: self.render_s,
            virtual_tellos: self.fleet.as_ref().map(|f| VirtualTelloStats {
                stats: f.stats.clone(),
                addresses: f.addresses().iter().map(ToString::to_string).collect(),
                grounded_at_exit: f.all_grounded(),
                phases_at_exit: f.tellos().iter().map(|t| format!("{:?}", t.phase())).collect(),
                battery_at_exit: f.tellos().iter().map(|t| t.battery()).collect(),
                video: f.video_stats(),
            }),
            peak_rss_mib: advswarm_bus::process::peak_rss_mib(),
        }
    }
}

impl Sim {
    fn header(&self, i: usize, k: u64, t: f64) -> Header {
        Header::new(self.swarm.clone(), self.ids[i].clone(), k, (t * 1e9).round() as u64)
            .in_run(self.run)
    }

    fn clock_msg(&self, k: u64, t: f64, stop: bool) -> Clock {
        let mode = match self.exp.experiment.clock {
            ClockKind::Lockstep => ClockMode::Lockstep,
            ClockKind::Realtime => ClockMode::Realtime,
        };
        // T_s of this tick: the jittered clock's draw in lockstep.
        let dt =
            if self.is_lockstep() { self.exp.lockstep_clock().dt_s(k) } else { self.exp.tick_s() };
        let robot = self.ids[0].clone();
        Clock {
            header: Header::new(self.swarm.clone(), robot, k, (t * 1e9).round() as u64)
                .in_run(self.run),
            tick: k,
            t_s: t,
            dt_s: dt,
            mode,
            stop,
            topology_tick: self.exp.schedule().at(k).map(|s| s.from_tick),
        }
    }

    fn is_lockstep(&self) -> bool {
        self.exp.experiment.clock == ClockKind::Lockstep
    }

    /// Decodes and checks a command ([`command::accept_command`]); returns (robot index,
    /// tick, rc).
    fn parse_cmd(&mut self, inbound: &Inbound<()>) -> Option<(usize, u64, [i8; 4])> {
        command::accept_command(inbound, self.run, &self.ids, &mut self.drops)
            .map(|(i, cmd)| (i, cmd.header.tick, cmd.rc))
    }
}
