//! `[tello]`: fly through the Tello SDK over UDP — real Tello EDUs, or virtual ones that the
//! simulator answers as — instead of the simulator's command key.

use advswarm_agent::range::{Range, count};
use anyhow::{Context, ensure};
use serde::{Deserialize, Serialize};
use std::net::{SocketAddr, ToSocketAddrs};
use std::time::Duration;

/// The SDK's command port.
pub const COMMAND_PORT: u16 = 8889;

/// The `[tello]` section. Every field has a default; see configs/paper/exp01.toml.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TelloSection {
    /// true: the simulator runs one virtual Tello per robot and `advswarm run` gives each a
    /// loopback port; false: real drones at `robots[i].tello`.
    #[serde(rename = "virtual")]
    pub virtual_drones: bool,
    /// Virtual Tellos' state rate, Hz (a real EDU sends about 10).
    pub state_hz: f64,
    /// Where agents receive state, the SDK's 8890; 0 = a free port, which `port` tells the drone
    /// (needed for several agents on one host).
    pub state_port: u16,
    /// Real drones: video port of robot 0, the SDK's 11111; robot i gets `video_port + i`, told
    /// with `port`, so that several streams can reach one host (`video = true` only; virtual
    /// drones get a free port each).
    pub video_port: u16,
    /// `streamon` and decode the H.264 stream to `<robot>/camera`.
    pub video: bool,
    /// The stream's resolution (`setresolution`, SDK 3.0): `high` 960×720, the Tello's own, or
    /// `low` 640×480. The detector's boxes are scaled to `[estimator.camera]`'s calibration.
    pub video_resolution: VideoResolution,
    /// The stream's frame rate (`setfps`, SDK 3.0): `high` 30, `middle` 15, `low` 5 per second.
    pub video_fps: VideoFps,
    /// The stream's bitrate (`setbitrate`, SDK 3.0): 1 to 5 Mbit/s, 0 = the drone's choice.
    pub video_bitrate: u8,
    /// How long a reply may take, s.
    pub reply_timeout_s: f64,
    /// How long takeoff, land and moves may take, s.
    pub manoeuvre_timeout_s: f64,
    /// Resends of an unanswered command that is safe to repeat.
    pub retries: u32,
    /// Most rc datagrams per second.
    pub rc_hz: f64,
    /// Warn at this battery level, percent.
    pub battery_warn_pct: f64,
    /// Land at this battery level, percent.
    pub battery_land_pct: f64,
    /// Warn at this temperature (the state's `temph`), °C.
    pub temperature_warn_c: f64,
    /// Land at this temperature, °C.
    pub temperature_land_c: f64,
    /// Land when the estimate has been lost (no position measurement accepted and position
    /// standard deviation above `lost_std_m`) for this long, s.
    pub lost_land_s: f64,
    /// Position standard deviation that counts as lost, m.
    pub lost_std_m: f64,
    /// Land when no state datagram came for this long, s.
    pub state_timeout_s: f64,
    /// Preflight: a drone takes off only with more battery than this, percent (a flight that
    /// starts low lands on `battery_land_pct` before the experiment's end).
    pub battery_takeoff_pct: f64,
    /// Preflight: frames the detector looks at for the landmark (`video = true` with the
    /// detector), after the first one decoded.
    pub preflight_frames: u32,
    /// Preflight: the landmark must be found in more than this fraction of those frames.
    pub preflight_landmark_fraction: f64,
    /// Preflight: how long the state and the video may take to show what they must, s.
    pub preflight_timeout_s: f64,
    /// What the team does when one of its agents dies or loses its drone mid-flight:
    /// `land_all` (every drone lands) or `fly_on` (the rest go on without it).
    pub on_agent_lost: TeamRule,
}

/// `[tello] on_agent_lost`: one drone's loss, for the others.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TeamRule {
    /// Every drone lands (the default: a formation of one is no experiment, and what took one
    /// drone down may take the next).
    LandAll,
    /// The rest fly on; the lost one's neighbours drop it from the consensus (a_ij = 0 once its
    /// liveliness token is gone) and the run ends at its last tick as usual.
    FlyOn,
}

impl Default for TelloSection {
    fn default() -> Self {
        Self {
            virtual_drones: true,
            state_hz: 20.0,
            state_port: 8890,
            video_port: 11111,
            video: false,
            video_resolution: VideoResolution::High,
            video_fps: VideoFps::High,
            video_bitrate: 0,
            reply_timeout_s: 1.0,
            manoeuvre_timeout_s: 20.0,
            retries: 3,
            rc_hz: 20.0,
            battery_warn_pct: 20.0,
            battery_land_pct: 10.0,
            temperature_warn_c: 85.0,
            temperature_land_c: 90.0,
            lost_land_s: 5.0,
            lost_std_m: 1.0,
            state_timeout_s: 2.0,
            battery_takeoff_pct: 30.0,
            preflight_frames: 10,
            preflight_landmark_fraction: 0.5,
            preflight_timeout_s: 10.0,
            on_agent_lost: TeamRule::LandAll,
        }
    }
}

/// `[tello] video_resolution`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VideoResolution {
    /// 960×720, the power-on setting.
    High,
    /// 640×480.
    Low,
}

/// `[tello] video_fps`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VideoFps {
    /// 30 frames a second, the power-on setting.
    High,
    /// 15.
    Middle,
    /// 5.
    Low,
}

impl TelloSection {
    /// The SDK 3.0 commands that set the stream as configured, before `streamon`; none for the
    /// power-on settings, so that a drone without SDK 3.0 streams as it is.
    pub fn video_commands(&self) -> Vec<advswarm_agent::tello::Command> {
        use advswarm_agent::tello::{Command, Fps};
        let mut out = Vec::new();
        if self.video_resolution != VideoResolution::High {
            out.push(Command::SetResolution { high: false });
        }
        match self.video_fps {
            VideoFps::High => {}
            VideoFps::Middle => out.push(Command::SetFps(Fps::Middle)),
            VideoFps::Low => out.push(Command::SetFps(Fps::Low)),
        }
        if self.video_bitrate != 0 {
            out.push(Command::SetBitrate(self.video_bitrate));
        }
        out
    }
}

/// Most resends of one command (`tello.retries`): each waits a reply timeout.
pub const MAX_RETRIES: u32 = 100;

impl TelloSection {
    /// Checks the ranges; the error names the field (`tello.state_hz must be in [1, 200] Hz, got 0.0`):
    /// rates as the SDK can take them, timeouts in (0, a day] s, `lost_std_m` in (0, 1000] m,
    /// at most [`MAX_RETRIES`] retries, battery levels in [0, 100] %, temperatures in
    /// [−40, 150] °C, each warning level before its landing level.
    pub fn validate(&self) -> anyhow::Result<()> {
        Range::closed(1.0, 200.0).unit("Hz").check("tello.state_hz", self.state_hz)?;
        Range::closed(1.0, 100.0).unit("Hz").check("tello.rc_hz", self.rc_hz)?;
        ensure!(self.video_port != 0, "tello.video_port must not be 0");
        count("tello.video_bitrate", self.video_bitrate, 0, 5)?;
        for (what, v) in [
            ("reply_timeout_s", self.reply_timeout_s),
            ("manoeuvre_timeout_s", self.manoeuvre_timeout_s),
            ("lost_land_s", self.lost_land_s),
            ("state_timeout_s", self.state_timeout_s),
            ("preflight_timeout_s", self.preflight_timeout_s),
        ] {
            Range::duration().check(format!("tello.{what}"), v)?;
        }
        Range::left_open(0.0, 1000.0).unit("m").check("tello.lost_std_m", self.lost_std_m)?;
        count("tello.retries", self.retries, 0, MAX_RETRIES)?;
        for (what, v) in [
            ("battery_warn_pct", self.battery_warn_pct),
            ("battery_land_pct", self.battery_land_pct),
            ("battery_takeoff_pct", self.battery_takeoff_pct),
        ] {
            Range::closed(0.0, 100.0).unit("%").check(format!("tello.{what}"), v)?;
        }
        ensure!(
            self.battery_land_pct <= self.battery_warn_pct,
            "tello.battery_land_pct must not exceed battery_warn_pct"
        );
        ensure!(
            self.battery_land_pct <= self.battery_takeoff_pct,
            "tello.battery_takeoff_pct must not be below battery_land_pct (a drone would take \
             off only to land at once)"
        );
        count("tello.preflight_frames", self.preflight_frames, 1, 300)?;
        Range::closed(0.0, 1.0)
            .check("tello.preflight_landmark_fraction", self.preflight_landmark_fraction)?;
        for (what, v) in [
            ("temperature_warn_c", self.temperature_warn_c),
            ("temperature_land_c", self.temperature_land_c),
        ] {
            Range::closed(-40.0, 150.0).unit("°C").check(format!("tello.{what}"), v)?;
        }
        ensure!(
            self.temperature_warn_c <= self.temperature_land_c,
            "tello.temperature_warn_c must not be above temperature_land_c"
        );
        Ok(())
    }

    /// The reply timeout.
    ///
    /// # Errors
    /// When `reply_timeout_s` is no duration (validation refuses that at load).
    pub fn reply_timeout(&self) -> anyhow::Result<Duration> {
        crate::config::duration("tello.reply_timeout_s", self.reply_timeout_s)
    }

    /// The manoeuvre timeout.
    ///
    /// # Errors
    /// When `manoeuvre_timeout_s` is no duration (validation refuses that at load).
    pub fn manoeuvre_timeout(&self) -> anyhow::Result<Duration> {
        crate::config::duration("tello.manoeuvre_timeout_s", self.manoeuvre_timeout_s)
    }
}

/// Reads a drone address: `HOST` or `HOST:PORT` (port 8889 when left out).
///
/// # Errors
/// When it does not resolve to an address.
pub fn parse_address(text: &str) -> anyhow::Result<SocketAddr> {
    let with_port = if text.parse::<std::net::IpAddr>().is_ok() || !text.contains(':') {
        format!("{text}:{COMMAND_PORT}")
    } else {
        text.to_owned()
    };
    with_port
        .to_socket_addrs()
        .with_context(|| format!("tello address {text:?} is not HOST or HOST:PORT"))?
        .next()
        .with_context(|| format!("tello address {text:?} resolves to nothing"))
}

/// Reads `NAME=ADDRESS` pairs (the `--tello` flags).
///
/// # Errors
/// A pair without `=` or with a bad address.
pub fn parse_assignments(pairs: &[String]) -> anyhow::Result<Vec<(String, SocketAddr)>> {
    pairs
        .iter()
        .map(|p| {
            let (name, addr) = p
                .split_once('=')
                .with_context(|| format!("--tello {p:?}: expected ROBOT=HOST[:PORT]"))?;
            Ok((name.to_owned(), parse_address(addr)?))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses() {
        assert_eq!(parse_address("192.168.10.1").unwrap(), "192.168.10.1:8889".parse().unwrap());
        assert_eq!(parse_address("127.0.0.1:9000").unwrap(), "127.0.0.1:9000".parse().unwrap());
        assert!(parse_address("no such host:x").is_err());
        let a = parse_assignments(&["r1=127.0.0.1:9".into()]).unwrap();
        assert_eq!(a[0].0, "r1");
        assert!(parse_assignments(&["r1".into()]).is_err());
    }

    #[test]
    fn ranges() {
        TelloSection::default().validate().unwrap();
        let bad = |f: fn(&mut TelloSection), field: &str| {
            let mut t = TelloSection::default();
            f(&mut t);
            let e = t.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        };
        bad(|t| t.state_hz = 0.0, "state_hz");
        bad(|t| t.rc_hz = f64::NAN, "rc_hz");
        bad(|t| t.reply_timeout_s = -1.0, "reply_timeout_s");
        bad(|t| t.battery_land_pct = 50.0, "battery_land_pct");
        bad(|t| t.temperature_land_c = 10.0, "temperature_warn_c");
        bad(|t| t.video_port = 0, "video_port");
        bad(|t| t.video_bitrate = 6, "video_bitrate");
        bad(|t| t.state_timeout_s = 1e300, "tello.state_timeout_s");
        bad(|t| t.lost_std_m = 0.0, "tello.lost_std_m");
        bad(|t| t.retries = 1000, "tello.retries");
        bad(|t| t.temperature_warn_c = -300.0, "tello.temperature_warn_c");
    }

    #[test]
    fn the_stream_commands_are_sent_only_for_what_differs_from_power_on() {
        use advswarm_agent::tello::{Command, Fps};
        assert!(
            TelloSection::default().video_commands().is_empty(),
            "an SDK 2.0 drone streams as is"
        );
        let t = TelloSection {
            video_resolution: VideoResolution::Low,
            video_fps: VideoFps::Middle,
            video_bitrate: 3,
            ..TelloSection::default()
        };
        assert_eq!(
            t.video_commands(),
            vec![
                Command::SetResolution { high: false },
                Command::SetFps(Fps::Middle),
                Command::SetBitrate(3)
            ]
        );
    }
}
