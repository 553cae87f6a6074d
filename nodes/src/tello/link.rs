//! An agent's link to its Tello: connects the driver, takes off, turns the state strings into
//! `<robot>/vio` (and, with `video = true`, the H.264 stream into `<robot>/camera`), flies the
//! rc the controller computes, and watches for what must end the flight.
//!
//! The rules (docs/hardware.md, "Safety behaviour"; the per-tick ones in `super::watchdog`):
//! - the agent ends (stop tick, error, first SIGINT/SIGTERM): `land`, acknowledged;
//! - a second SIGINT/SIGTERM while landing: `emergency` (motors off at once);
//! - a panic anywhere in the process, or the link dropped without landing: `land` sent
//!   synchronously from the panic hook or `Drop`;
//! - the estimate lost (no position accepted and its standard deviation above `lost_std_m` for
//!   `lost_land_s`), no state datagram for `state_timeout_s`, the battery at
//!   `battery_land_pct` or the temperature at `temperature_land_c`: `land`, and the agent stops
//!   with the reason; warnings first at `battery_warn_pct` and `temperature_warn_c`.

use super::TelloSection;
use advswarm_bus::Outlet;
use advswarm_protocol::{CameraFrame, Header, Image, ImageEncoding, RobotId, SwarmName, Vio};
use advswarm_tello::Command;
use advswarm_tello::driver::{DriverConfig, Tello};
use advswarm_tello::listener::{StateListener, StateSample};
use advswarm_tello::video::{self, VideoReceiver};
use advswarm_tello::watchdog::{Health, Verdict, Watchdog};
use anyhow::Context;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::time::{Duration, Instant};
use tokio::sync::watch;

/// Without a new rc for this long (no tick ran: no camera frames, a stalled agent), the link
/// stops repeating the last one and the drone hovers.
pub const CONTROL_STALE: Duration = Duration::from_millis(250);

/// The SDK's state and video ports.
const SDK_STATE_PORT: u16 = 8890;
const SDK_VIDEO_PORT: u16 = 11111;

/// One robot's live link to its drone.
pub struct TelloLink {
    tello: Tello,
    listener: StateListener,
    state: watch::Receiver<Option<StateSample>>,
    video: Option<VideoReceiver>,
    video_port: u16,
    /// Where the VIO goes once the drone is in the air, and its header.
    vio: Option<(Outlet, Header)>,
    tasks: Vec<tokio::task::JoinHandle<()>>,
    landed: bool,
    watchdog: Watchdog,
    started: Instant,
    /// When the controller last gave an rc, and whether the link has put the drone in hover
    /// since (no control for [`CONTROL_STALE`]).
    last_control: Instant,
    hovering: bool,
    /// The estimate's position standard deviation at the last tick, m.
    last_std_m: f64,
    /// What happened worth reporting (warnings, landing reasons), in order.
    pub events: Vec<String>,
    /// The run clock's newest tick, its stamp and when it came: they stamp the camera frames.
    clock: watch::Sender<Option<ClockAt>>,
    /// Frames published, and frames left out (no clock yet, or a second frame in one tick).
    frames: Arc<FrameCounts>,
    /// Per tick flown on a frame: its last datagram's arrival to its rc handed to the driver, µs.
    frame_to_rc_us: Vec<f64>,
    /// When `takeoff` was sent, UNIX ns.
    took_off_unix_ns: Option<u64>,
    /// The preflight's checks, for the stats.
    pub preflight: Vec<advswarm_protocol::PreflightCheck>,
}

/// A tick of the run's clock as heard: its number, its stamp (ns on the run's clock), when it
/// was heard and the clock's period.
#[derive(Debug, Clone, Copy)]
struct ClockAt {
    tick: u64,
    stamp_ns: u64,
    heard: Instant,
    period_ns: u64,
}

impl ClockAt {
    fn since_ns(&self) -> u64 {
        u64::try_from(self.heard.elapsed().as_nanos()).unwrap_or(u64::MAX)
    }

    /// Now on the run's clock: the tick's stamp plus the time since it was heard.
    fn now_ns(&self) -> u64 {
        self.stamp_ns.saturating_add(self.since_ns())
    }

    /// The clock's tick now: the one heard, carried on by its period (the agent hears the clock
    /// late while its loop is busy with a frame) — for at most [`CLOCK_CARRIED`]: a clock not
    /// heard for longer is gone (its coordinator died, the network split), and frames stamped
    /// on it would fly the drone on a run that has no clock. `None` then: the frames are left
    /// out, no tick runs, and the link hovers the drone after [`CONTROL_STALE`].
    fn tick_now(&self) -> Option<u64> {
        let since = self.since_ns();
        (since <= CLOCK_CARRIED_NS).then(|| self.tick.saturating_add(since / self.period_ns.max(1)))
    }
}

/// A run clock silent this long is lost: the drone lands.
pub const CLOCK_LOST: Duration = Duration::from_secs(2);

/// The longest the link carries the run's clock on without hearing it.
const CLOCK_CARRIED: Duration = Duration::from_millis(500);
const CLOCK_CARRIED_NS: u64 = CLOCK_CARRIED.as_nanos() as u64;

/// The link's camera frames: published, and left out because no clock tick was free for them;
/// and when the newest frames' last datagrams arrived, by tick, for the glass-to-rc latency.
#[derive(Debug, Default)]
struct FrameCounts {
    published: AtomicU64,
    unticked: AtomicU64,
    arrivals: std::sync::Mutex<std::collections::VecDeque<(u64, Instant)>>,
}

/// The lock's data even if a thread panicked while holding it (a few numbers: still good).
fn lock<T>(m: &std::sync::Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Frame arrivals kept for matching their ticks' commands (a second's worth at 60 fps).
const ARRIVALS_KEPT: usize = 64;

/// Which drone a link flies: its SDK address, its robot's index (its video port is the
/// config's plus the index), the heading it powered on at, and in direct mode the network
/// interface its Wi-Fi is on.
#[derive(Debug, Clone)]
pub struct DroneAt {
    /// The drone's command address, e.g. `192.168.10.1:8889`.
    pub address: SocketAddr,
    /// The robot's index in the config.
    pub index: usize,
    /// Yaw at power-on, rad (the state's attitude is relative to it).
    pub start_yaw: f64,
    /// `robots[i].interface`: the link's sockets bound to it.
    pub interface: Option<String>,
}

/// Where the link publishes.
pub struct LinkOutlets {
    /// `<robot>/vio`.
    pub vio: Outlet,
    /// `<robot>/camera`.
    pub camera: Outlet,
    /// The run's nonce, in every header published.
    pub run: u64,
}

impl TelloLink {
    /// Connects to the drone at `drone`, moves its state (and video) port to ours when they are
    /// not the SDK's and, with `video = true`, starts its stream — on the ground: the preflight
    /// ([`super::preflight`]) comes next, then [`Self::takeoff`].
    ///
    /// # Errors
    /// The drone does not answer, or refuses `port` or `streamon`.
    pub async fn connect(
        cfg: &TelloSection,
        at: &DroneAt,
        swarm: SwarmName,
        robot: RobotId,
        outlets: LinkOutlets,
    ) -> anyhow::Result<TelloLink> {
        let (drone, index, interface) = (at.address, at.index, at.interface.as_deref());
        let on = interface.map_or(String::new(), |i| format!(" on {i}"));
        // Several agents on one host cannot all have 8890: virtual drones get a free port each
        // and are told it with `port`. Bound to an interface, each may (direct mode).
        let state_port = if cfg.virtual_drones { 0 } else { cfg.state_port };
        let listener =
            StateListener::bind_on(SocketAddr::new([0, 0, 0, 0].into(), state_port), interface)
                .await
                .with_context(|| {
                    format!("{robot}: cannot bind the Tello state port {state_port}{on}")
                })?;
        let state_port = listener.local_addr().port();
        let mut driver = DriverConfig::new(drone);
        driver.interface = at.interface.clone();
        driver.reply_timeout = cfg.reply_timeout()?;
        driver.manoeuvre_timeout = cfg.manoeuvre_timeout()?;
        driver.retries = cfg.link.retries;
        driver.rc_interval = advswarm_experiment::config::period("tello.rc_hz", cfg.link.rc_hz)?;
        let tello =
            Tello::connect(driver).await.with_context(|| format!("{robot}: Tello at {drone}"))?;
        // The drone's state stream is told apart by its source address.
        let state = listener.register(drone.ip(), at.start_yaw);
        // One video port per drone, so that several streams can reach one host; virtual drones
        // get a free one, like their state port.
        let video_socket = if cfg.video.enabled {
            let port = if cfg.virtual_drones {
                0
            } else {
                cfg.video.port.saturating_add(u16::try_from(index).unwrap_or(u16::MAX))
            };
            let socket = advswarm_tello::socket::bind_udp(
                SocketAddr::new([0, 0, 0, 0].into(), port),
                interface,
            )
            .and_then(tokio::net::UdpSocket::from_std)
            .with_context(|| format!("{robot}: cannot bind the video port {port}{on}"))?;
            Some(socket)
        } else {
            None
        };
        let video_port = match &video_socket {
            Some(s) => s.local_addr()?.port(),
            None => SDK_VIDEO_PORT,
        };
        if state_port != SDK_STATE_PORT || (cfg.video.enabled && video_port != SDK_VIDEO_PORT) {
            tello
                .send(Command::Port(state_port, video_port))
                .await
                .with_context(|| format!("{robot}: moving the state port to {state_port}"))?;
        }
        let header = Header::new(swarm, robot.clone(), 0, 0).in_run(outlets.run);
        let mut link = TelloLink {
            tello,
            listener,
            state,
            video: None,
            video_port,
            vio: Some((outlets.vio, header.clone())),
            tasks: Vec::new(),
            landed: true,
            watchdog: Watchdog::new(&cfg.safety, Instant::now()),
            last_control: Instant::now(),
            hovering: false,
            last_std_m: f64::NAN,
            started: Instant::now(),
            events: Vec::new(),
            clock: watch::channel(None).0,
            frames: Arc::default(),
            frame_to_rc_us: Vec::new(),
            took_off_unix_ns: None,
            preflight: Vec::new(),
        };
        if let Some(socket) = video_socket {
            let receiver = video::spawn_receiver(socket, Some(drone.ip()));
            link.tasks.push(tokio::spawn(publish_frames(
                receiver.frames(),
                link.clock.subscribe(),
                link.frames.clone(),
                outlets.camera,
                header,
            )));
            link.video = Some(receiver);
            for c in cfg.video_commands() {
                let what = c.to_string();
                link.tello.send(c).await.with_context(|| format!("{robot}: {what}"))?;
            }
            link.tello
                .send(Command::StreamOn)
                .await
                .with_context(|| format!("{robot}: streamon"))?;
        }
        Ok(link)
    }

    /// Takes off (once the preflight passed and the coordinator said go), waits for the first
    /// state in the air and starts publishing the VIO.
    ///
    /// # Errors
    /// The drone refuses `takeoff`, or sends no state within `state_timeout_s`.
    pub async fn takeoff(&mut self, cfg: &TelloSection) -> anyhow::Result<()> {
        let drone = self.tello.drone();
        self.landed = false; // from here on, every way out lands
        self.took_off_unix_ns = Some(advswarm_bus::process::unix_ns());
        self.tello.send(Command::Takeoff).await.with_context(|| format!("{drone}: takeoff"))?;
        // The first state after takeoff, so the first tick has VIO.
        let wait = advswarm_experiment::config::duration(
            "tello.state_timeout_s",
            cfg.safety.state_timeout_s,
        )?;
        let mut first = self.state.clone();
        tokio::time::timeout(wait, first.wait_for(Option::is_some))
            .await
            .map_err(|_| anyhow::anyhow!("no state datagram from {drone} within {wait:?}"))?
            .map_err(|_| anyhow::anyhow!("{drone}: the state listener stopped"))?;
        if let Some((vio, header)) = self.vio.take() {
            self.tasks.push(tokio::spawn(publish_vio(self.state.clone(), vio, header)));
        }
        Ok(())
    }

    /// The drone's state samples as they come.
    pub fn state(&self) -> watch::Receiver<Option<StateSample>> {
        self.state.clone()
    }

    /// The port this host receives the drone's state on.
    pub fn state_port(&self) -> u16 {
        self.listener.local_addr().port()
    }

    /// The port this host receives the drone's video on.
    pub fn video_port(&self) -> u16 {
        self.video_port
    }

    /// The decoded frames as they come, with `video = true`.
    pub fn video_frames(&self) -> Option<watch::Receiver<Option<Arc<video::Frame>>>> {
        self.video.as_ref().map(VideoReceiver::frames)
    }

    /// The driver (for the panic hook: [`Tello::land_now`]).
    pub fn tello(&self) -> &Tello {
        &self.tello
    }

    /// Flies `rc` (roll, pitch, throttle, yaw percent) until the next call, for at most
    /// [`CONTROL_STALE`]; never blocks.
    pub fn set_rc(&mut self, rc: [i8; 4]) {
        self.tello.set_rc(rc);
        self.last_control = Instant::now();
        self.hovering = false;
    }

    /// Tick `tick`'s rc, as [`Self::set_rc`]; when the tick ran on one of this drone's frames,
    /// how long after the frame's last datagram arrived the rc was handed over is recorded.
    pub fn set_rc_of(&mut self, tick: u64, rc: [i8; 4]) {
        self.set_rc(rc);
        let arrived = lock(&self.frames.arrivals).iter().find(|(k, _)| *k == tick).map(|a| a.1);
        if let Some(at) = arrived
            && self.frame_to_rc_us.len() < 1_000_000
        {
            self.frame_to_rc_us.push(at.elapsed().as_secs_f64() * 1e6);
        }
    }

    /// Between ticks (the agent calls it at least every 100 ms): after [`CONTROL_STALE`]
    /// without a tick the drone is put in hover, and the watchdog keeps judging (the state
    /// stream, the battery, and the estimate, which no tick is correcting); a run clock not
    /// heard for [`CLOCK_LOST`] (its coordinator died, the network to it split) ends the
    /// flight. Returns why the flight must end, if it must.
    pub fn idle(&mut self) -> Option<String> {
        if self.landed || self.last_control.elapsed() < CONTROL_STALE {
            return None;
        }
        // Before the first tick (the run has not started) there is no control to miss and no
        // estimate to lose; the state stream and the battery still count.
        let ticked = !self.last_std_m.is_nan();
        if ticked && !self.hovering {
            self.hovering = true;
            self.tello.clear_rc();
            self.warn(format!("no control for {} ms: hovering", CONTROL_STALE.as_millis()));
        }
        let silent = self.clock.borrow().map(|c| c.heard.elapsed());
        if let Some(silent) = silent.filter(|s| *s >= CLOCK_LOST) {
            return Some(format!(
                "the run's clock has been silent for {:.1} s: its coordinator (or the network to \
                 it) is lost",
                silent.as_secs_f64()
            ));
        }
        if ticked { self.judge(self.last_std_m, false) } else { self.judge(0.0, true) }
    }

    /// The watchdog, once per tick: the estimate's position standard deviation (m) and whether
    /// a position was accepted. Returns why the flight must end, if it must.
    pub fn check(&mut self, position_std_m: f64, measured: bool) -> Option<String> {
        self.last_std_m = if position_std_m.is_nan() { f64::INFINITY } else { position_std_m };
        self.judge(position_std_m, measured)
    }

    fn judge(&mut self, position_std_m: f64, measured: bool) -> Option<String> {
        let health = self.state.borrow().as_ref().map(|s| Health {
            received: s.received,
            battery_pct: s.si.battery_pct,
            temperature_c: s.si.temperature_c[1],
        });
        match self.watchdog.check(Instant::now(), health.as_ref(), position_std_m, measured) {
            Verdict::Fly => None,
            Verdict::Warn(what) => {
                self.warn(what);
                None
            }
            Verdict::Land(why) => Some(why),
        }
    }

    fn warn(&mut self, what: String) {
        tracing::warn!("{}: {what}", self.tello.drone());
        self.events.push(format!("{:.1} s: {what}", self.started.elapsed().as_secs_f64()));
    }

    /// Lands, acknowledged; `emergency` instead if `interrupt` resolves first (a second
    /// signal). Records why.
    pub async fn land(&mut self, why: &str, interrupt: impl Future<Output = ()>) {
        if self.landed {
            return;
        }
        self.warn(format!("landing: {why}"));
        tokio::select! {
            r = self.tello.land() => match r {
                Ok(()) => self.landed = true,
                Err(e) => {
                    // Not acknowledged: say it again without waiting, then leave it to the
                    // drone (it lands by itself 15 s after the last command).
                    self.warn(format!("land not acknowledged: {e:#}"));
                    self.tello.land_now();
                }
            },
            () = interrupt => {
                self.warn("second interrupt: emergency".to_owned());
                self.tello.emergency_now();
                self.landed = true;
            }
        }
    }

    /// The run clock, ticking every `period`, moved to `tick`, stamped `stamp_ns`: frames
    /// decoded from now on are stamped on the run's clock.
    pub fn clock(&self, tick: u64, stamp_ns: u64, period: Duration) {
        let period_ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX);
        self.clock.send_if_modified(|c| {
            let newer = c.is_none_or(|c| tick > c.tick);
            if newer {
                *c = Some(ClockAt { tick, stamp_ns, heard: Instant::now(), period_ns });
            }
            newer
        });
    }

    /// Driver, state and video counters and the events, for the agent's stats file.
    pub fn stats(&self) -> advswarm_experiment::stats::TelloStats {
        // The agent crate's counters only serialize: they go into the file as JSON (an error,
        // which plain counters cannot give, as its text).
        fn json(v: impl serde::Serialize) -> serde_json::Value {
            serde_json::to_value(v).unwrap_or_else(|e| e.to_string().into())
        }
        advswarm_experiment::stats::TelloStats {
            drone: self.tello.drone().to_string(),
            driver: json(self.tello.stats()),
            state: json(self.listener.stats()),
            video: self.video.as_ref().map(|v| json(v.stats())),
            camera_frames: self.frames.published.load(Relaxed),
            camera_frames_unticked: self.frames.unticked.load(Relaxed),
            frame_to_rc_us: advswarm_experiment::stats::Percentiles::of(
                &mut self.frame_to_rc_us.clone(),
            ),
            events: self.events.clone(),
            landed: self.landed,
            took_off_unix_ns: self.took_off_unix_ns,
            preflight: self.preflight.clone(),
        }
    }
}

impl Drop for TelloLink {
    fn drop(&mut self) {
        if !self.landed {
            self.tello.land_now();
        }
        for t in &self.tasks {
            t.abort();
        }
    }
}

/// Publishes every new state sample as VIO: velocity and attitude in W, the range finder's
/// height; the tick is the sample's sequence number, the rest of the header `base`'s.
async fn publish_vio(
    mut state: watch::Receiver<Option<StateSample>>,
    mut out: Outlet,
    base: Header,
) {
    let robot = base.robot.clone();
    while state.changed().await.is_ok() {
        let Some(s) = state.borrow_and_update().clone() else { continue };
        let q = s.si.attitude;
        let vio = Vio {
            header: Header {
                tick: s.seq,
                stamp_ns: advswarm_bus::process::unix_ns(),
                ..base.clone()
            },
            velocity: s.si.velocity.into(),
            attitude: [q.w, q.i, q.j, q.k],
            velocity_var: None,
            height: Some(s.si.height()),
        };
        if let Err(e) = out.send(&vio).await {
            tracing::warn!("{robot}: publishing VIO: {e}");
        }
    }
}

/// Publishes the newest decoded frame as raw RGB; frames decoded while one was being sent are
/// skipped (latest wins). The tick is the run clock's when the frame was decoded — the tick
/// every robot's logs and the truth share, whatever each camera's frame rate — and the stamp the
/// time it was decoded, on the run's clock. Frames come in bursts (the network, the decoder): a
/// second frame within one tick takes the next, one ahead of the clock (the agents' windows
/// allow `REALTIME_AHEAD` = 2); a third, or a frame before the first tick, is left out (counted).
/// The rest of the header is `base`'s.
async fn publish_frames(
    mut frames: watch::Receiver<Option<Arc<video::Frame>>>,
    clock: watch::Receiver<Option<ClockAt>>,
    counts: Arc<FrameCounts>,
    mut out: Outlet,
    base: Header,
) {
    let robot = base.robot.clone();
    let mut last: Option<u64> = None;
    while frames.changed().await.is_ok() {
        let Some(f) = frames.borrow_and_update().clone() else { continue };
        let at = *clock.borrow();
        let tick = at.and_then(|c| {
            let now = c.tick_now()?;
            let next = last.map_or(now, |l| now.max(l + 1));
            (next <= now + 1).then_some(next)
        });
        let (Some(at), Some(tick)) = (at, tick) else {
            counts.unticked.fetch_add(1, Relaxed);
            continue;
        };
        last = Some(tick);
        counts.published.fetch_add(1, Relaxed);
        if let Some(arrived) = f.arrived {
            let mut arrivals = lock(&counts.arrivals);
            if arrivals.len() == ARRIVALS_KEPT {
                arrivals.pop_front();
            }
            arrivals.push_back((tick, arrived));
        }
        let frame = CameraFrame {
            header: Header { tick, stamp_ns: at.now_ns(), ..base.clone() },
            width: f.width,
            height: f.height,
            image: Some(Image { encoding: ImageEncoding::Rgb8, data: f.rgb.clone() }),
            oracle_boxes: Vec::new(),
        };
        if let Err(e) = out.send(&frame).await {
            tracing::warn!("{robot}: publishing a camera frame: {e}");
        }
    }
}

#[cfg(test)]
#[path = "link_tests.rs"]
mod tests;
