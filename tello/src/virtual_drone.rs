//! A virtual Tello EDU: the SDK's command handling and flight phases as a state machine, with
//! no I/O. The runtime feeds it the datagrams that reach a drone's command port and, once per
//! world step, asks it for that drone's rc and motor state ([`VirtualTello::control`]); it sends
//! the replies and the state string ([`VirtualTello::state_string`]) where this says.
//!
//! Behaviour, as a Tello EDU with SDK 3.0 (shared/reference/tello-sdk.md):
//! - nothing but `command` is obeyed before `command` (the answer is `error Not in SDK mode`);
//! - `takeoff` starts the motors and climbs to `takeoff_height_m`; `land` descends and stops
//!   them; their `ok` comes when the manoeuvre is over (seconds later), as on the real drone;
//! - `emergency` stops the motors at once; `stop` hovers;
//! - `rc a b c d` flies the world's dynamics (tilt, vertical speed, yaw rate); it has no reply;
//!   an rc older than `rc_timeout_s` is dropped for hover, which brakes to a stop;
//! - moves (`forward 50` …), `cw`/`ccw`, `go` and `flip` are flown by a position loop and
//!   answered `ok` when done;
//! - reads answer their value; settings answer `ok` and are kept (`port` moves the state and
//!   video ports);
//! - while flying, 15 s without any command makes it land by itself;
//! - a command it cannot parse gets `error <why>`, one it does not know `unknown command: …`.

use crate::{Command, CommandError, Fps, Query, SiState, TelloState};
use advswarm_agent::coordination::{TelloRcConfig, tilt_from_acceleration};
use nalgebra::{UnitQuaternion, Vector2, Vector3};

/// The virtual drone's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct VirtualTelloConfig {
    /// Height `takeoff` climbs to, m (a Tello EDU hovers at about 0.8 m).
    pub takeoff_height_m: f64,
    /// Shortest time `takeoff` takes, s (a real one spins up for a few seconds).
    pub takeoff_min_s: f64,
    /// Climb and descent speed of takeoff and land, m/s.
    pub vertical_speed_m_s: f64,
    /// Without any command for this long while flying, it lands by itself, s (the SDK: 15).
    pub auto_land_s: f64,
    /// An rc older than this is replaced by hover, s.
    pub rc_timeout_s: f64,
    /// Battery at power-on, percent.
    pub battery_pct: f64,
    /// Battery drain with the motors on, percent per second (about 13 minutes of flight).
    pub battery_drain_pct_s: f64,
    /// The rc scale factors of the world it flies in.
    pub rc: TelloRcConfig,
}

impl Default for VirtualTelloConfig {
    fn default() -> Self {
        Self {
            takeoff_height_m: 0.8,
            takeoff_min_s: 2.0,
            vertical_speed_m_s: 0.5,
            auto_land_s: 15.0,
            rc_timeout_s: 0.5,
            battery_pct: 100.0,
            battery_drain_pct_s: 0.13,
            rc: TelloRcConfig::default(),
        }
    }
}

/// What the drone is doing.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    /// Motors off, on the ground.
    Grounded,
    /// Climbing to the takeoff height since the given time.
    TakingOff {
        /// When `takeoff` came, s.
        since: f64,
    },
    /// Flying on rc.
    Flying,
    /// Flying to a target of a move or `go`, then to its heading.
    Manoeuvre {
        /// Position target in W, m.
        target: Vector3<f64>,
        /// Heading target, rad.
        yaw: f64,
        /// When it started, s; it gives up after 20 s.
        since: f64,
    },
    /// Descending; the motors stop on the ground.
    Landing,
}

/// The drone as the world sees it, for the state string and the position loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DroneView {
    /// Position in W, m (z is the height above the ground).
    pub position: Vector3<f64>,
    /// Velocity in W, m/s.
    pub velocity: Vector3<f64>,
    /// Yaw ψ in W, rad.
    pub yaw: f64,
    /// Tilt [Δθ, Δφ], rad (for `attitude?`).
    pub tilt: advswarm_agent::coordination::Tilt,
}

/// The answer to one datagram.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Handled {
    /// Send this text back to the sender now.
    Reply(String),
    /// The `ok` comes when the manoeuvre is over ([`Control::reply`]).
    Later,
    /// No reply (`rc`).
    Silent,
}

/// The SDK's `ok`.
fn ok() -> Handled {
    Handled::Reply("ok".into())
}

/// An `error <why>` reply.
fn error(why: &str) -> Handled {
    Handled::Reply(format!("error {why}"))
}

/// A datagram's command, or the reply a Tello gives to one it cannot take: not text, empty,
/// unknown, or out of range.
fn parse_datagram(datagram: &[u8]) -> Result<Command, Handled> {
    let Ok(text) = std::str::from_utf8(datagram) else {
        return Err(Handled::Reply("error Not text".into()));
    };
    text.parse::<Command>().map_err(|e| match e {
        CommandError::Unknown(w) => Handled::Reply(format!("unknown command: {w}")),
        CommandError::Empty => Handled::Reply("error Empty command".into()),
        e => Handled::Reply(format!("error {e}")),
    })
}

/// What one world step applies to the drone.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Control {
    /// Motors on.
    pub motors: bool,
    /// rc percent `[roll, pitch, throttle, yaw]` for `advswarm_sim::World::step`.
    pub rc: [i8; 4],
    /// A manoeuvre finished: this reply is owed to the controller.
    pub reply: Option<String>,
}

/// A Tello's video stream settings (SDK 3.0's `setresolution`, `setfps`, `setbitrate`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VideoMode {
    /// Picture size, pixels: 960×720 (`high`, the power-on default) or 640×480 (`low`).
    pub size: (u32, u32),
    /// Frames per second: 30 (`high`, the default), 15 (`middle`) or 5 (`low`).
    pub fps: u32,
    /// Bitrate, Mbit/s; 0 = automatic (the default).
    pub bitrate_mbit_s: u8,
}

impl Default for VideoMode {
    fn default() -> Self {
        Self { size: (960, 720), fps: 30, bitrate_mbit_s: 0 }
    }
}

/// One virtual Tello. See the module documentation.
#[derive(Debug, Clone)]
pub struct VirtualTello {
    cfg: VirtualTelloConfig,
    serial: String,
    start_yaw: f64,
    sdk_mode: bool,
    phase: Phase,
    rc: [i8; 4],
    rc_at: f64,
    last_command_at: f64,
    /// Port of the controller that state goes to, and video.
    state_port: u16,
    video_port: u16,
    streaming: bool,
    video: VideoMode,
    speed_cm_s: u8,
    battery: f64,
    motor_time: f64,
    takeoff_z: f64,
    ap: Option<String>,
    last_update: Option<f64>,
    /// Landings it made by itself (15 s without a command, an empty battery).
    pub auto_landings: u64,
}

impl VirtualTello {
    /// A grounded drone with serial `serial` that faces `start_yaw` (rad) at power-on.
    pub fn new(cfg: VirtualTelloConfig, serial: impl Into<String>, start_yaw: f64) -> Self {
        Self {
            battery: cfg.battery_pct,
            cfg,
            serial: serial.into(),
            start_yaw,
            sdk_mode: false,
            phase: Phase::Grounded,
            rc: [0; 4],
            rc_at: f64::NEG_INFINITY,
            last_command_at: 0.0,
            state_port: 8890,
            video_port: 11111,
            streaming: false,
            video: VideoMode::default(),
            speed_cm_s: 100,
            motor_time: 0.0,
            takeoff_z: 0.0,
            ap: None,
            last_update: None,
            auto_landings: 0,
        }
    }

    /// The current phase.
    pub fn phase(&self) -> &Phase {
        &self.phase
    }

    /// Whether `command` has been received (state packets flow only then).
    pub fn sdk_mode(&self) -> bool {
        self.sdk_mode
    }

    /// The ports set with `port` (state, video), 8890 and 11111 by default.
    pub fn ports(&self) -> (u16, u16) {
        (self.state_port, self.video_port)
    }

    /// Whether `streamon` is in force.
    pub fn streaming(&self) -> bool {
        self.streaming
    }

    /// The stream's resolution, frame rate and bitrate, as `setresolution`, `setfps` and
    /// `setbitrate` left them.
    pub fn video_mode(&self) -> VideoMode {
        self.video
    }

    /// Battery, percent.
    pub fn battery(&self) -> f64 {
        self.battery
    }

    /// Sets the battery, percent (clamped to [0, 100]): a drone of a fleet that is not charged
    /// like the others.
    pub fn set_battery(&mut self, pct: f64) {
        self.battery = if pct.is_nan() { 0.0 } else { pct.clamp(0.0, 100.0) };
    }

    /// Handles one datagram received at `now` (s).
    pub fn handle(&mut self, datagram: &[u8], now: f64, drone: &DroneView) -> Handled {
        let command = match parse_datagram(datagram) {
            Ok(c) => c,
            Err(reply) => return reply,
        };
        if command == Command::Sdk {
            self.sdk_mode = true;
            self.last_command_at = now;
            return ok();
        }
        if !self.sdk_mode {
            return Handled::Reply("error Not in SDK mode".into());
        }
        self.last_command_at = now;
        match command {
            Command::Sdk => ok(),
            Command::Rc(rc) => {
                self.rc = rc;
                self.rc_at = now;
                Handled::Silent
            }
            Command::Emergency => {
                self.phase = Phase::Grounded;
                self.rc = [0; 4];
                ok()
            }
            Command::Land => self.land(),
            Command::Stop => self.stop(),
            Command::Takeoff => self.take_off(now, drone),
            Command::MotorOn | Command::MotorOff => ok(),
            Command::StreamOn | Command::StreamOff => {
                self.streaming = command == Command::StreamOn;
                ok()
            }
            Command::Move(..) | Command::Rotate { .. } | Command::Go(..) | Command::Flip(_) => {
                self.manoeuvre(&command, now, drone)
            }
            Command::Speed(s) => {
                self.speed_cm_s = s;
                ok()
            }
            Command::Port(s, v) => {
                self.state_port = s;
                self.video_port = v;
                ok()
            }
            Command::Ap(ssid, _) => {
                self.ap = Some(ssid);
                ok()
            }
            Command::SetFps(fps) => {
                self.video.fps = match fps {
                    Fps::Low => 5,
                    Fps::Middle => 15,
                    Fps::High => 30,
                };
                ok()
            }
            Command::SetBitrate(b) => {
                self.video.bitrate_mbit_s = b;
                ok()
            }
            Command::SetResolution { high } => {
                self.video.size = if high { (960, 720) } else { (640, 480) };
                ok()
            }
            Command::Wifi(..) => ok(),
            Command::Read(q) => Handled::Reply(self.read(q, drone)),
        }
    }

    /// Whether the drone is between manoeuvres: taking off, moving or landing.
    fn busy(&self) -> bool {
        matches!(self.phase, Phase::TakingOff { .. } | Phase::Manoeuvre { .. } | Phase::Landing)
    }

    /// `land`: answered when down; an error on the ground.
    fn land(&mut self) -> Handled {
        match self.phase {
            Phase::Grounded => error("Not flying"),
            Phase::Landing => Handled::Later,
            _ => {
                self.phase = Phase::Landing;
                Handled::Later
            }
        }
    }

    /// `stop`: hovers, ending a manoeuvre (not a takeoff or a landing).
    fn stop(&mut self) -> Handled {
        self.rc = [0; 4];
        if self.busy() && !matches!(self.phase, Phase::Landing | Phase::TakingOff { .. }) {
            self.phase = Phase::Flying;
        }
        ok()
    }

    /// `takeoff` at `now`: answered when up; refused in the air or on a battery under 10 %.
    fn take_off(&mut self, now: f64, drone: &DroneView) -> Handled {
        match self.phase {
            Phase::Grounded if self.battery < 10.0 => error("No valid battery"),
            Phase::Grounded => {
                self.phase = Phase::TakingOff { since: now };
                self.takeoff_z = drone.position.z;
                Handled::Later
            }
            _ => error("Already flying"),
        }
    }

    /// A move, rotation, `go` or flip from where the drone is at `now`: answered when there;
    /// refused unless it is hovering.
    fn manoeuvre(&mut self, command: &Command, now: f64, drone: &DroneView) -> Handled {
        if !matches!(self.phase, Phase::Flying) {
            return error(if self.busy() { "Not joystick" } else { "Not flying" });
        }
        let (offset, dyaw) = manoeuvre_offset(command);
        let body = UnitQuaternion::from_euler_angles(0.0, 0.0, drone.yaw);
        self.phase = Phase::Manoeuvre {
            target: drone.position + body * offset,
            yaw: drone.yaw + dyaw,
            since: now,
        };
        Handled::Later
    }

    /// A read command's value, in the SDK's units and forms (integers where the SDK guide gives
    /// integers, which is also what djitellopy's `query_*` parse).
    fn read(&self, q: Query, drone: &DroneView) -> String {
        let attitude =
            UnitQuaternion::from_euler_angles(drone.tilt.roll, drone.tilt.pitch, drone.yaw);
        let sdk = self.sdk_state(drone, drone.velocity, attitude);
        let int = |v: f64| format!("{}", v.round() as i64);
        match q {
            Query::Speed => int(f64::from(self.speed_cm_s)),
            Query::Battery => int(self.battery),
            Query::Time => int(self.motor_time),
            Query::Wifi => "90".into(),
            Query::Sdk => "30".into(),
            Query::Serial => self.serial.clone(),
            Query::Hardware => "TELLO".into(),
            Query::WifiVersion => "20".into(),
            Query::Ap => self.ap.clone().unwrap_or_else(|| "error Not in AP mode".into()),
            Query::Ssid => format!("TELLO-{}", self.serial),
            Query::Height => int(sdk.h / 10.0),
            Query::Temperature => int((sdk.templ + sdk.temph) / 2.0),
            Query::Attitude => {
                format!("pitch:{};roll:{};yaw:{};", int(sdk.pitch), int(sdk.roll), int(sdk.yaw))
            }
            Query::Barometer => int(sdk.baro),
            Query::Tof => format!("{}mm", int(sdk.tof * 10.0)),
            Query::Acceleration => {
                format!("agx:{:.2};agy:{:.2};agz:{:.2};", sdk.ag[0], sdk.ag[1], sdk.ag[2])
            }
        }
    }

    /// Advances the phase to `now` and returns what the world applies until the next call.
    pub fn control(&mut self, now: f64, drone: &DroneView) -> Control {
        let dt = self.last_update.map_or(0.0, |t| (now - t).max(0.0));
        self.last_update = Some(now);
        if !matches!(self.phase, Phase::Grounded) {
            self.motor_time += dt;
            self.battery = (self.battery - self.cfg.battery_drain_pct_s * dt).max(0.0);
        }
        let airborne = matches!(self.phase, Phase::Flying | Phase::Manoeuvre { .. });
        if airborne && (now - self.last_command_at >= self.cfg.auto_land_s || self.battery < 5.0) {
            self.phase = Phase::Landing;
            self.auto_landings += 1;
        }
        let z = drone.position.z;
        let vmax = self.cfg.vertical_speed_m_s;
        let mut reply = None;
        let rc = match self.phase.clone() {
            Phase::Grounded => return Control { motors: false, rc: [0; 4], reply: None },
            Phase::TakingOff { since } => {
                let target = self.takeoff_z + self.cfg.takeoff_height_m;
                if (target - z).abs() < 0.05 && now - since >= self.cfg.takeoff_min_s {
                    self.phase = Phase::Flying;
                    self.rc_at = f64::NEG_INFINITY;
                    reply = Some("ok".to_owned());
                }
                self.hold(drone, None, (1.5 * (target - z)).clamp(-vmax, vmax), 0.0)
            }
            Phase::Landing => {
                if z <= 0.02 {
                    self.phase = Phase::Grounded;
                    return Control { motors: false, rc: [0; 4], reply: Some("ok".into()) };
                }
                self.hold(drone, None, -vmax, 0.0)
            }
            // Without a fresh rc it hovers the way a Tello's optical-flow loop does: braking to
            // a stop, not drifting on as eq. ol_sys__ would with zero tilt.
            Phase::Flying if now - self.rc_at <= self.cfg.rc_timeout_s => self.rc,
            Phase::Flying => self.hold(drone, None, 0.0, 0.0),
            Phase::Manoeuvre { target, yaw, since } => {
                let dyaw = wrap(yaw - drone.yaw);
                let e = target - drone.position;
                let done = e.norm() < 0.05 && drone.velocity.norm() < 0.1 && dyaw.abs() < 0.03;
                if done || now - since > 20.0 {
                    self.phase = Phase::Flying;
                    self.rc_at = f64::NEG_INFINITY;
                    reply = Some(if done { "ok" } else { "error Timeout" }.to_owned());
                }
                let speed = f64::from(self.speed_cm_s) * 0.01;
                self.hold(
                    drone,
                    Some(target),
                    (1.5 * e.z).clamp(-speed, speed),
                    (2.0 * dyaw).clamp(-1.5, 1.5),
                )
            }
        };
        Control { motors: true, rc, reply }
    }

    /// rc for a position loop: toward `target` (or stop moving horizontally when `None`),
    /// with vertical speed `vz` (m/s) and yaw rate `yaw_rate` (rad/s, FLU).
    fn hold(
        &self,
        drone: &DroneView,
        target: Option<Vector3<f64>>,
        vz: f64,
        yaw_rate: f64,
    ) -> [i8; 4] {
        let v = drone.velocity.xy();
        let e = target.map_or(Vector2::zeros(), |t| (t - drone.position).xy());
        let speed = f64::from(self.speed_cm_s) * 0.01;
        // Velocity command toward the target, then an acceleration that reaches it.
        let v_cmd = (1.2 * e).cap_magnitude(speed);
        let accel = 2.5 * (v_cmd - v);
        let Ok(tilt) = tilt_from_acceleration(&accel, drone.yaw) else { return [0; 4] };
        // The rc mapping takes a clockwise yaw rate.
        let c = self.cfg.rc.from_tilt(&tilt, vz, -yaw_rate.to_degrees()).command;
        [c.roll, c.pitch, c.throttle, c.yaw]
    }

    /// The state string for a drone at `view` whose VIO reads `velocity` and `attitude`.
    pub fn state_string(
        &self,
        view: &DroneView,
        velocity: Vector3<f64>,
        attitude: UnitQuaternion<f64>,
    ) -> String {
        self.sdk_state(view, velocity, attitude).to_string()
    }

    /// The state in the SDK's units and rounding.
    fn sdk_state(
        &self,
        view: &DroneView,
        velocity: Vector3<f64>,
        attitude: UnitQuaternion<f64>,
    ) -> TelloState {
        let z = view.position.z;
        // The specific force a level-ish drone feels, mostly +g along its body z.
        let specific_force =
            attitude.inverse() * Vector3::new(0.0, 0.0, advswarm_agent::coordination::GRAVITY);
        let heat = (self.motor_time / 60.0).min(30.0);
        let si = SiState {
            attitude,
            velocity,
            height_m: z - self.takeoff_z,
            tof_m: Some(z.max(0.1)),
            battery_pct: self.battery,
            temperature_c: [55.0 + heat, 58.0 + heat],
            baro_m: 100.0 + z,
            motor_time_s: self.motor_time,
            specific_force,
            mission_pad: None,
        };
        si.to_sdk(self.start_yaw)
    }
}

/// A manoeuvre command's offset in the body's FLU axes (m) and its yaw change (rad, FLU).
fn manoeuvre_offset(c: &Command) -> (Vector3<f64>, f64) {
    use crate::command::Direction as D;
    match c {
        Command::Move(d, cm) => {
            let m = f64::from(*cm) * 0.01;
            let v = match d {
                D::Up => Vector3::new(0.0, 0.0, m),
                D::Down => Vector3::new(0.0, 0.0, -m),
                D::Left => Vector3::new(0.0, m, 0.0),
                D::Right => Vector3::new(0.0, -m, 0.0),
                D::Forward => Vector3::new(m, 0.0, 0.0),
                D::Back => Vector3::new(-m, 0.0, 0.0),
            };
            (v, 0.0)
        }
        // `go x y z`: the SDK's x forward, y left, z up, cm.
        Command::Go([x, y, z], _) => {
            (Vector3::new(f64::from(*x), f64::from(*y), f64::from(*z)) * 0.01, 0.0)
        }
        Command::Rotate { clockwise, degrees } => {
            let a = f64::from(*degrees).to_radians();
            (Vector3::zeros(), if *clockwise { -a } else { a })
        }
        _ => (Vector3::zeros(), 0.0),
    }
}

fn wrap(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    (a + PI).rem_euclid(TAU) - PI
}

#[cfg(test)]
#[path = "virtual_drone_tests.rs"]
mod tests;
