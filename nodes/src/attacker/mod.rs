//! `advswarm attacker`: the tamper node. Sits between the simulator and each target robot's
//! agent: subscribes to the target's raw `detections`, applies the configured attack models
//! ([`Tamper`]), republishes on `<robot>/detections_attacked` (the key that agent reads) and
//! logs what it did on `attack/<robot>/log` and in `attack-<robot>.csv`.
//!
//! Rules, per input message:
//! - undecodable, another schema, or a header naming another robot than the key: dropped and
//!   counted (the simulator's resend brings the real frame again);
//! - lockstep: exactly one output per input tick. A tick seen again (the simulator resends when
//!   a command is late) gets the same output bytes again, not a new draw, so the run stays
//!   deterministic; an older tick is dropped and counted. A lost message is sent as an empty
//!   frame (lockstep needs one message per tick) and a delay is logged, not waited for;
//! - realtime: a lost message is not sent; a delayed one is sent after its delay.
//!
//! Camera path, when `[attack.image]` has a model ([`ImageTamper`]): the attacker also
//! subscribes to each target's `camera`, decodes the image (raw RGB8, or JPEG through the image
//! crate), applies the image models of the frame's tick with the frame's oracle boxes as the
//! target's location, re-encodes in the input's encoding (JPEG at quality 90) and publishes on
//! `<robot>/camera_attacked`, logging each tick in `image-attack-<robot>.csv` ([`ImageAttackRow`]).
//! The lockstep rules are the detections path's (one output per input tick, a resent tick gets
//! the same bytes, an older tick is dropped and counted). A frame the models leave unchanged
//! (none active, no target found), a frame without an image, and a frame whose image cannot be
//! decoded (or re-encoded) are passed on as they came, byte for byte: lockstep needs a frame
//! per tick, and the agent waits for it. Rejections are counted in `attacker.stats.json` and
//! logged in the CSV. A perturbation file of another size than the frames ends the run with an
//! error naming the file: the experiment would otherwise not be the one configured. The
//! latency and loss models act on detections only; camera frames are answered at once.
//!
//! Files: this one sets up the targets and runs the loop; `detections` is the detection-level
//! path, `camera` the image-level path and its log rows.

mod camera;
mod detections;

pub use advswarm_experiment::runlog::ImageAttackRow;

use crate::launch::NodeArgs;
use crate::window::{ClockAnchor, ClockRefusal, StopRule};
use advswarm_attacker::{AttackConfig, ImageTamper, Tamper};
use advswarm_bus::process::shutdown_signal;
use advswarm_bus::{self as bus, BusContext, Inbound, Outlet, decode_counted};
use advswarm_experiment::rundir::{self, RunDir};
use advswarm_experiment::runlog::RowWriter;
use advswarm_experiment::stats::DropCounts;
use advswarm_experiment::stats::DropReason;
use advswarm_experiment::stats::{AttackerCameraStats, AttackerStats, Percentiles};
use advswarm_experiment::{ATTACKER_NAME, ClockKind, Experiment};
use advswarm_protocol::{CameraFrame, Detections, Key, RobotId, Topic};
use anyhow::Context;
use camera::{CameraPath, CameraStats, camera_one};
use detections::{Target, tamper_one};
use tokio::sync::mpsc;

/// The tick and stamp windows of the attacker's inputs (`node::window`), checked before a frame
/// can take its tick's answer: in lockstep a frame whose stamp is not its tick's, or whose tick
/// is far past the clock, would otherwise be answered in place of the real one.
struct Window<'a> {
    exp: &'a Experiment,
    lockstep: bool,
    clock: ClockAnchor,
}

impl Window<'_> {
    fn judge(&self, header: &advswarm_protocol::Header) -> Result<(), DropReason> {
        use crate::window::{FUTURE_WINDOW, REALTIME_AHEAD};
        let (tick, stamp) = (header.tick, header.stamp_ns);
        if self.lockstep {
            if stamp != self.exp.lockstep_stamp_ns(tick) {
                return Err(DropReason::BadStamp);
            }
            if !self.clock.admits_tick(tick, FUTURE_WINDOW) {
                return Err(DropReason::FutureTick);
            }
        } else {
            // Realtime, a drone's frames included: its link stamps them on the run's clock
            // (tello::link), as the simulator stamps its own.
            if !self.clock.admits_tick(tick, REALTIME_AHEAD) {
                return Err(DropReason::FutureTick);
            }
            if !self.clock.admits_stamp(tick, stamp) {
                return Err(DropReason::BadStamp);
            }
        }
        Ok(())
    }
}

/// Which subscription a sample came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Input {
    Detections,
    Camera,
}

/// Runs the attacker until the simulator's stop tick or a signal.
pub async fn run(args: &NodeArgs) -> anyhow::Result<()> {
    let exp = args.experiment()?;
    let cfg = exp.attack.clone().context("the experiment has no [attack] section")?;
    let swarm = exp.swarm().clone();
    let seed = args.seed(&exp);
    let lockstep = exp.experiment.clock == ClockKind::Lockstep;
    let session =
        bus::open(&args.session_spec(&exp, advswarm_experiment::role::Role::Attacker)?).await?;
    let me = RobotId::new(ATTACKER_NAME).map_err(anyhow::Error::from)?;
    let run_dir = RunDir::new(&args.out);

    let (tx, mut rx) = mpsc::unbounded_channel::<Inbound<(usize, Input)>>();
    let mut targets = Vec::new();
    let mut subs = Vec::new();
    let setup = TargetSetup { session: &session, exp: &exp, cfg: &cfg, seed, run_dir: &run_dir };
    for (slot, i) in exp.attack_targets().into_iter().enumerate() {
        targets.push(setup.declare(slot, i, &tx, &mut subs).await?);
    }
    let clock_key = Key::clock(swarm.clone()).to_key_expr();
    let (ctx, mut clock_rx) = mpsc::unbounded_channel::<Inbound<()>>();
    let _clock = bus::subscribe(&session, clock_key, (), ctx.clone()).await?;
    // The clock's source: a stop before the plan's last tick is obeyed once it has gone.
    let keeper = RobotId::new(advswarm_experiment::TIMEKEEPER_NAME).map_err(anyhow::Error::from)?;
    let keeper = Key::alive(swarm.clone(), keeper, args.run_id).to_key_expr();
    let _keeper = bus::subscribe_liveliness(&session, keeper, (), ctx).await?;
    drop(tx);
    let token = session
        .liveliness()
        .declare_token(Key::alive(swarm.clone(), me.clone(), args.run_id).to_key_expr())
        .await
        .bus_context(|| "liveliness token")?;

    let mut attacker = Attacker {
        args,
        session: &session,
        me: &me,
        lockstep,
        targets,
        drops: DropCounts::default(),
        window: Window {
            exp: &exp,
            lockstep,
            clock: ClockAnchor::new(exp.tick_s(), exp.experiment.ticks),
        },
        stop_rule: StopRule::default(),
        camera_stats: CameraStats::default(),
        cost_us: Vec::new(),
    };
    let mut signal = std::pin::pin!(shutdown_signal());
    let result: anyhow::Result<()> = loop {
        tokio::select! {
            msg = rx.recv() => {
                let Some(msg) = msg else { break Ok(()) };
                if let Err(e) = attacker.on_message(msg).await {
                    break Err(e);
                }
            }
            msg = clock_rx.recv() => {
                if attacker.hears_stop(msg) {
                    break Ok(());
                }
            }
            _ = &mut signal => break Ok(()),
        }
    };
    drop(token);
    let Attacker { drops, mut camera_stats, mut cost_us, .. } = attacker;
    let camera = cfg.has_image_models().then(|| AttackerCameraStats {
        per_frame_us: Percentiles::of(&mut camera_stats.cost_us),
        frames: std::mem::take(&mut camera_stats.frames),
        rejected: std::mem::take(&mut camera_stats.rejected),
        no_target: camera_stats.no_target,
    });
    let stats = AttackerStats {
        dropped: drops,
        messages: cost_us.len() as u64,
        per_message_us: Percentiles::of(&mut cost_us),
        peak_rss_mib: advswarm_bus::process::peak_rss_mib(),
        camera,
    };
    let written = rundir::write_json(&run_dir.attacker_stats(), &stats);
    let result = crate::launch::and_stats(advswarm_experiment::role::ATTACKER, result, written);
    drop(subs);
    if let Err(e) = session.close().await {
        tracing::warn!("closing the Zenoh session: {e}");
    }
    result
}

/// What declaring one target needs: the session, the experiment and its attack, the seed and
/// the run directory its CSV logs go into.
struct TargetSetup<'a> {
    session: &'a zenoh::Session,
    exp: &'a Experiment,
    cfg: &'a AttackConfig,
    seed: u64,
    run_dir: &'a RunDir,
}

impl TargetSetup<'_> {
    /// Declares the attack on robot `i` (the `slot`-th target): its tamper models, the
    /// subscriptions (tagged with `slot`, pushed onto `subs`) feeding `tx`, its publishers and
    /// its CSV logs, and the camera path when the attack has image models.
    async fn declare(
        &self,
        slot: usize,
        i: usize,
        tx: &mpsc::UnboundedSender<Inbound<(usize, Input)>>,
        subs: &mut Vec<zenoh::pubsub::Subscriber<()>>,
    ) -> anyhow::Result<Target> {
        let TargetSetup { session, exp, cfg, seed, run_dir } = *self;
        let swarm = exp.swarm();
        let robot = exp.robot_id(i).clone();
        let tamper = Tamper::new(cfg, exp.experiment.ticks, seed, i as u64).context("attack")?;
        let key =
            |topic| Key::per_robot(swarm.clone(), robot.clone(), topic).map(|k| k.to_key_expr());
        subs.push(
            bus::subscribe(session, key(Topic::Detections)?, (slot, Input::Detections), tx.clone())
                .await?,
        );
        let camera = if cfg.has_image_models() {
            let tamper = ImageTamper::new(cfg, exp.experiment.ticks, seed, i as u64)
                .with_context(|| format!("attack on {robot}'s camera"))?;
            subs.push(
                bus::subscribe(session, key(Topic::Camera)?, (slot, Input::Camera), tx.clone())
                    .await?,
            );
            // The topic the target's agent reads (`camera_attacked` for an image attack's target).
            let out_key = key(exp.camera_topic(i))?;
            Some(CameraPath {
                tamper,
                out: Outlet::declare(session, out_key.clone()).await?,
                out_key,
                rows: RowWriter::create(&run_dir.image_attack_csv(robot.as_str()))?,
                answered: Default::default(),
            })
        } else {
            None
        };
        let out_key = key(Topic::DetectionsAttacked)?;
        Ok(Target {
            camera,
            out: Outlet::declare(session, out_key.clone()).await?,
            out_key,
            log: Outlet::declare(
                session,
                Key::attack_log(swarm.clone(), robot.clone()).to_key_expr(),
            )
            .await?,
            rows: RowWriter::create(&run_dir.attack_csv(robot.as_str()))?,
            answered: Default::default(),
            tamper,
            robot,
        })
    }
}

/// The receive loop's state: the targets, the input windows, and what it counts for
/// `attacker.stats.json`.
struct Attacker<'a> {
    args: &'a NodeArgs,
    session: &'a zenoh::Session,
    me: &'a RobotId,
    lockstep: bool,
    targets: Vec<Target>,
    drops: DropCounts,
    window: Window<'a>,
    /// When the clock's stop is obeyed.
    stop_rule: StopRule,
    camera_stats: CameraStats,
    /// Decode → tamper → encode → publish, per message, µs (the pass-through cost).
    cost_us: Vec<f64>,
}

impl Attacker<'_> {
    /// Handles one input message, a target's camera frame or its detections; an error ends
    /// the run.
    async fn on_message(&mut self, msg: Inbound<(usize, Input)>) -> anyhow::Result<()> {
        let Inbound { tag: (slot, input), key, payload, .. } = msg;
        let started = std::time::Instant::now();
        if input == Input::Camera {
            return self.on_camera(slot, &key, payload, started).await;
        }
        let drops = &mut self.drops;
        let Some(d) = decode_counted::<Detections>(&payload.to_bytes(), &key, drops) else {
            return Ok(());
        };
        if bus::same_run(&d.header, self.args.run_id, &key, drops).is_none() {
            return Ok(());
        }
        let target = &mut self.targets[slot];
        if d.header.robot != target.robot {
            drops.count(DropReason::WrongRobot, &key);
            return Ok(());
        }
        if let Err(reason) = self.window.judge(&d.header) {
            drops.count(reason, &key);
            return Ok(());
        }
        tamper_one(target, d, self.lockstep, self.session, self.me, drops).await?;
        if self.cost_us.len() < 1_000_000 {
            self.cost_us.push(started.elapsed().as_secs_f64() * 1e6);
        }
        Ok(())
    }

    /// Handles one camera frame of the `slot`-th target (received at `started`), under the
    /// same checks as its detections.
    async fn on_camera(
        &mut self,
        slot: usize,
        key: &str,
        payload: bus::Payload,
        started: std::time::Instant,
    ) -> anyhow::Result<()> {
        let drops = &mut self.drops;
        let Some(f) = bus::decode_counted_shared::<CameraFrame>(&payload, key, drops) else {
            return Ok(());
        };
        if bus::same_run(&f.header, self.args.run_id, key, drops).is_none() {
            return Ok(());
        }
        let target = &mut self.targets[slot];
        if f.header.robot != target.robot {
            drops.count(DropReason::WrongRobot, key);
            return Ok(());
        }
        if let Err(reason) = self.window.judge(&f.header) {
            drops.count(reason, key);
            return Ok(());
        }
        let robot = target.robot.clone();
        let Some(cam) = target.camera.as_mut() else { return Ok(()) };
        let stats = &mut self.camera_stats;
        camera_one(cam, &robot, f, payload, self.lockstep, drops, stats).await?;
        if stats.cost_us.len() < 1_000_000 {
            stats.cost_us.push(started.elapsed().as_secs_f64() * 1e6);
        }
        Ok(())
    }

    /// Hears one message of the run's clock, or a change of its source's token: true when a
    /// stop is to be obeyed (at the plan's last tick, or once the source has gone); else the
    /// clock anchors the input windows.
    fn hears_stop(&mut self, msg: Option<Inbound<()>>) -> bool {
        let Some(m) = msg else { return false };
        if Key::parse(&m.key).is_ok_and(|k| k.robot().is_some()) {
            // Only the timekeeper's token comes on this channel besides the clock.
            return self.stop_rule.on_source(m.kind == zenoh::sample::SampleKind::Put);
        }
        let Ok(c) = advswarm_protocol::decode::<advswarm_protocol::Clock>(&m.payload.to_bytes())
        else {
            self.drops.count(DropReason::Undecodable, &m.key);
            return false;
        };
        if c.header.run != self.args.run_id {
            self.drops.count(DropReason::OtherRun, &m.key);
            return false;
        }
        let ticks = self.window.exp.experiment.ticks;
        if c.stop {
            let reached = self.window.clock.newest.map(|(k, _)| k);
            if self.stop_rule.on_stop(reached, ticks) {
                return true;
            }
            self.drops.count(DropReason::EarlyStop, &m.key);
            return false;
        }
        let heard = if self.lockstep {
            if c.tick >= ticks || c.header.stamp_ns != self.window.exp.lockstep_stamp_ns(c.tick) {
                Err(ClockRefusal::BadStamp)
            } else {
                self.window.clock.advance(c.tick, c.header.stamp_ns);
                Ok(())
            }
        } else {
            self.window.clock.hear(c.tick, c.header.stamp_ns, std::time::Instant::now())
        };
        match heard {
            Ok(()) => {}
            Err(ClockRefusal::FutureTick) => self.drops.count(DropReason::FutureTick, &m.key),
            Err(ClockRefusal::BadStamp) => self.drops.count(DropReason::BadStamp, &m.key),
        }
        false
    }
}
