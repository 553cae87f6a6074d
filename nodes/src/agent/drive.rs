//! Where a robot's command goes: one [`Drive`] trait with two backends, so that the rest of the
//! agent never asks which one it has (the crazyswarm2 backend boundary).
//!
//! - [`BusDrive`]: the simulator flies the robot; the command goes out on `<robot>/cmd`, and a
//!   lockstep tick that the simulator repeats gets the same bytes again.
//! - [`TelloDrive`]: a Tello (virtual or real) flies it over the SDK ([`TelloLink`]): the drone
//!   takes off when the drive starts, its state strings are the agent's VIO (at the drone's own
//!   pace, not once per tick), each tick's rc goes over UDP, the watchdog may end the flight, and
//!   the drone lands on every way out. The command still goes out on `<robot>/cmd` for whoever
//!   observes the run.

use super::perception::Perception;
use super::preflight;
use crate::launch::NodeArgs;
use crate::tello::link::{DroneAt, LinkOutlets, TelloLink};
use advswarm_bus::Outlet;
use advswarm_experiment::Experiment;
use advswarm_experiment::role::Role;
use advswarm_protocol::{Command, Key, State, Topic};
use advswarm_tello::video::Frame;
use anyhow::Context;
use std::time::Duration;

/// What the agent needs of whatever flies its robot.
pub(super) trait Drive {
    /// Whether odometry arrives at the drive's own pace (a Tello's state strings) rather than
    /// once per tick from the simulator: then a VIO sample is only the latest odometry for the
    /// next frame's tick, never a tick of its own.
    fn paces_odometry(&self) -> bool;

    /// The longest the agent may wait between inputs before looking after the drive again.
    fn idle_wake(&self) -> Duration;

    /// Sends one tick's command (after its state went out). `Some(reason)` ends the flight.
    async fn command(&mut self, cmd: &Command, state: &State) -> anyhow::Result<Option<String>>;

    /// Says the last command again (lockstep: the simulator repeated the tick).
    async fn resend(&self) -> anyhow::Result<()>;

    /// Between ticks. `Some(reason)` ends the flight.
    fn idle(&mut self) -> Option<String>;

    /// The run's clock is at `tick`, stamped `stamp_ns` (realtime): a drive that makes camera
    /// frames stamps them with it.
    fn clock(&mut self, _tick: u64, _stamp_ns: u64) {}

    /// The run is over (for `why`): bring the robot down. `interrupt` resolving meanwhile (a
    /// second signal) cuts the motors.
    async fn finish(&mut self, why: &str, interrupt: impl Future<Output = ()>);

    /// The drive's counters for the agent's stats file (`None`: nothing beyond the bus).
    fn stats(&self) -> Option<advswarm_experiment::stats::TelloStats>;
}

/// The simulator takes the command from `<robot>/cmd`.
pub(super) struct BusDrive {
    cmd: Outlet,
}

impl BusDrive {
    /// Declares `<robot>/cmd` on `session`.
    pub async fn declare(
        session: &zenoh::Session,
        exp: &Experiment,
        index: usize,
    ) -> anyhow::Result<Self> {
        let key = Key::per_robot(exp.swarm().clone(), exp.robot_id(index).clone(), Topic::Cmd)?;
        Ok(Self { cmd: Outlet::declare(session, key.to_key_expr()).await? })
    }
}

impl Drive for BusDrive {
    fn paces_odometry(&self) -> bool {
        false
    }

    fn idle_wake(&self) -> Duration {
        Duration::from_millis(500)
    }

    async fn command(&mut self, cmd: &Command, _state: &State) -> anyhow::Result<Option<String>> {
        self.cmd.send(cmd).await?;
        Ok(None)
    }

    async fn resend(&self) -> anyhow::Result<()> {
        self.cmd.send_bytes(self.cmd.last()).await
    }

    fn idle(&mut self) -> Option<String> {
        None
    }

    async fn finish(&mut self, _why: &str, _interrupt: impl Future<Output = ()>) {}

    fn stats(&self) -> Option<advswarm_experiment::stats::TelloStats> {
        None
    }
}

/// A Tello flies the robot over the SDK; the command also goes out on the bus.
pub(super) struct TelloDrive {
    bus: BusDrive,
    link: TelloLink,
    /// The run clock's period (`experiment.rate_hz`).
    tick_period: Duration,
}

impl TelloDrive {
    /// Connects to robot `index`'s drone, runs its preflight and, when the word is go, takes
    /// off (before the agent declares its token, so that the run starts with every drone in
    /// the air). In a flight the word is the coordinator's, given once every drone passed, so
    /// the team takes off together; with the simulator's virtual drones it is this drone's own
    /// preflight. `None`: no-go, the drone stays on the ground. A panic anywhere in the process
    /// from takeoff on lands the drone before the process dies.
    ///
    /// # Errors
    /// The drone cannot be reached, its own preflight failed (no coordinator), the coordinator
    /// never answered, or takeoff failed.
    pub async fn start(
        args: &NodeArgs,
        session: &zenoh::Session,
        exp: &Experiment,
        index: usize,
        cfg: &advswarm_experiment::tello::TelloSection,
        perception: Option<&mut Perception>,
    ) -> anyhow::Result<Option<Self>> {
        let (swarm, me) = (exp.swarm().clone(), exp.robot_id(index).clone());
        let outlet =
            |topic| Key::per_robot(swarm.clone(), me.clone(), topic).map(|k| k.to_key_expr());
        let outlets = LinkOutlets {
            vio: Outlet::declare(session, outlet(Topic::Vio)?).await?,
            camera: Outlet::declare(session, outlet(Topic::Camera)?).await?,
            run: args.run_id,
        };
        let bus = BusDrive::declare(session, exp, index).await?;
        let drone = args.tello_address(exp, index)?;
        let coordinated = Role::clock_owner(exp) == Role::Coordinator;
        let say = |checks| preflight::report(exp, index, args.run_id, drone.to_string(), checks);
        let at = DroneAt {
            address: drone,
            index,
            start_yaw: exp.robots[index].yaw,
            interface: exp.robots[index].interface.clone(),
        };
        let connected = TelloLink::connect(cfg, &at, swarm, me.clone(), outlets).await;
        let mut link = match connected {
            Ok(link) => link,
            Err(e) => {
                // The coordinator learns why this drone will not fly, and tells the others.
                if coordinated {
                    let checks = vec![crate::tello::preflight::unreachable(&drone.to_string(), &e)];
                    if let Err(w) =
                        preflight::await_word(session, exp, index, args.run_id, say(checks)).await
                    {
                        tracing::warn!("{w:#}");
                    }
                }
                return Err(e);
            }
        };
        let class = exp.estimator.localization.target_class;
        let mut sees = perception.map(|p| move |f: &Frame| p.sees(f, class));
        let landmark = sees.as_mut().map(|f| f as &mut dyn FnMut(&Frame) -> bool);
        let checks = crate::tello::preflight::check(&link, cfg, landmark).await;
        link.preflight = checks.clone();
        let report = say(checks);
        tracing::info!(
            "{}",
            advswarm_experiment::preflight::describe(me.as_str(), &report.drone, &report.checks)
        );
        if coordinated {
            let word = preflight::await_word(session, exp, index, args.run_id, report).await?;
            if !word.go {
                tracing::warn!("{me}: not taking off: {}", word.reason);
                return Ok(None);
            }
        } else {
            anyhow::ensure!(
                report.passed(),
                "preflight failed, not taking off:\n{}",
                advswarm_experiment::preflight::describe(
                    me.as_str(),
                    &report.drone,
                    &report.checks
                )
            );
        }
        link.takeoff(cfg).await.with_context(|| format!("{me}: takeoff"))?;
        let tello = link.tello().clone();
        let default_hook = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            tello.land_now();
            default_hook(info);
        }));
        let tick_period =
            advswarm_experiment::config::period("experiment.rate_hz", exp.experiment.rate_hz)?;
        Ok(Some(Self { bus, link, tick_period }))
    }
}

impl Drive for TelloDrive {
    fn paces_odometry(&self) -> bool {
        true
    }

    fn idle_wake(&self) -> Duration {
        // A drone in the air is looked after between ticks too (TelloLink::idle).
        Duration::from_millis(100)
    }

    async fn command(&mut self, cmd: &Command, state: &State) -> anyhow::Result<Option<String>> {
        self.bus.command(cmd, state).await?;
        self.link.set_rc_of(cmd.header.tick, cmd.rc);
        let p = &state.covariance.0;
        let std = p[0].max(p[7]).max(0.0).sqrt();
        Ok(self.link.check(std, state.position_measured))
    }

    async fn resend(&self) -> anyhow::Result<()> {
        self.bus.resend().await
    }

    fn idle(&mut self) -> Option<String> {
        self.link.idle()
    }

    fn clock(&mut self, tick: u64, stamp_ns: u64) {
        self.link.clock(tick, stamp_ns, self.tick_period);
    }

    async fn finish(&mut self, why: &str, interrupt: impl Future<Output = ()>) {
        self.link.land(why, interrupt).await;
    }

    fn stats(&self) -> Option<advswarm_experiment::stats::TelloStats> {
        Some(self.link.stats())
    }
}
