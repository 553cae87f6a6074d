//! `[tello]`: fly through the Tello SDK over UDP — real Tello EDUs, or virtual ones that the
//! simulator answers as — instead of the simulator's command key.

use advswarm_agent::range::{Range, count};
pub use advswarm_tello::watchdog::SafetyLimits;
use anyhow::{Context, ensure};
use serde::{Deserialize, Serialize};
use std::net::{SocketAddr, ToSocketAddrs};
use std::time::Duration;

/// The SDK's command port.
pub const COMMAND_PORT: u16 = 8889;

/// The `[tello]` section, in named parts. In the file it is one flat table (every field has a
/// default; see configs/paper/exp01.toml): `virtual`, `state_hz`, `state_port`, `video*` (the
/// [`VideoSettings`]), the link's timeouts and rates ([`LinkSettings`]), the safety limits
/// ([`SafetyLimits`]), the `preflight_*` checks and `battery_takeoff_pct`
/// ([`PreflightSettings`]) and `on_agent_lost`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(from = "TelloFile", into = "TelloFile")]
pub struct TelloSection {
    /// true: the simulator runs one virtual Tello per robot and `advswarm run` gives each a
    /// loopback port; false: real drones at `robots[i].tello` (file: `virtual`).
    pub virtual_drones: bool,
    /// Virtual Tellos' state rate, Hz (a real EDU sends about 10).
    pub state_hz: f64,
    /// Where agents receive state, the SDK's 8890; 0 = a free port, which `port` tells the drone
    /// (needed for several agents on one host).
    pub state_port: u16,
    /// The H.264 stream.
    pub video: VideoSettings,
    /// The command link's timeouts, resends and rc rate.
    pub link: LinkSettings,
    /// What makes a drone land mid-flight (the watchdog's limits).
    pub safety: SafetyLimits,
    /// What a drone must show before it takes off.
    pub preflight: PreflightSettings,
    /// What the team does when one of its agents dies or loses its drone mid-flight:
    /// `land_all` (every drone lands) or `fly_on` (the rest go on without it).
    pub on_agent_lost: TeamRule,
}

/// `[tello]`'s video fields: the H.264 stream each drone sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VideoSettings {
    /// `streamon` and decode the H.264 stream to `<robot>/camera` (file: `video`).
    pub enabled: bool,
    /// Real drones: video port of robot 0, the SDK's 11111; robot i gets `port + i`, told with
    /// `port`, so that several streams can reach one host (virtual drones get a free port
    /// each; file: `video_port`).
    pub port: u16,
    /// The stream's resolution (`setresolution`, SDK 3.0): `high` 960×720, the Tello's own, or
    /// `low` 640×480. The detector's boxes are scaled to `[estimator.camera]`'s calibration
    /// (file: `video_resolution`).
    pub resolution: VideoResolution,
    /// The stream's frame rate (`setfps`, SDK 3.0): `high` 30, `middle` 15, `low` 5 per second
    /// (file: `video_fps`).
    pub fps: VideoFps,
    /// The stream's bitrate (`setbitrate`, SDK 3.0): 1 to 5 Mbit/s, 0 = the drone's choice
    /// (file: `video_bitrate`).
    pub bitrate: u8,
}

/// `[tello]`'s command-link fields.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkSettings {
    /// How long a reply may take, s.
    pub reply_timeout_s: f64,
    /// How long takeoff, land and moves may take, s.
    pub manoeuvre_timeout_s: f64,
    /// Resends of an unanswered command that is safe to repeat.
    pub retries: u32,
    /// Most rc datagrams per second.
    pub rc_hz: f64,
}

/// `[tello]`'s preflight fields: what a drone must show on the ground before it takes off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PreflightSettings {
    /// A drone takes off only with more battery than this, percent (a flight that starts low
    /// lands on `battery_land_pct` before the experiment's end; file: `battery_takeoff_pct`).
    pub battery_takeoff_pct: f64,
    /// Frames the detector looks at for the landmark (`video = true` with the detector), after
    /// the first one decoded (file: `preflight_frames`).
    pub frames: u32,
    /// The landmark must be found in more than this fraction of those frames (file:
    /// `preflight_landmark_fraction`).
    pub landmark_fraction: f64,
    /// How long the state and the video may take to show what they must, s (file:
    /// `preflight_timeout_s`).
    pub timeout_s: f64,
}

/// `[tello]` as the file spells it: one flat table, unknown fields refused.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct TelloFile {
    #[serde(rename = "virtual")]
    virtual_drones: bool,
    state_hz: f64,
    state_port: u16,
    video_port: u16,
    video: bool,
    video_resolution: VideoResolution,
    video_fps: VideoFps,
    video_bitrate: u8,
    reply_timeout_s: f64,
    manoeuvre_timeout_s: f64,
    retries: u32,
    rc_hz: f64,
    battery_warn_pct: f64,
    battery_land_pct: f64,
    temperature_warn_c: f64,
    temperature_land_c: f64,
    lost_land_s: f64,
    lost_std_m: f64,
    state_timeout_s: f64,
    battery_takeoff_pct: f64,
    preflight_frames: u32,
    preflight_landmark_fraction: f64,
    preflight_timeout_s: f64,
    on_agent_lost: TeamRule,
}

impl From<TelloFile> for TelloSection {
    fn from(f: TelloFile) -> Self {
        Self {
            virtual_drones: f.virtual_drones,
            state_hz: f.state_hz,
            state_port: f.state_port,
            video: VideoSettings {
                enabled: f.video,
                port: f.video_port,
                resolution: f.video_resolution,
                fps: f.video_fps,
                bitrate: f.video_bitrate,
            },
            link: LinkSettings {
                reply_timeout_s: f.reply_timeout_s,
                manoeuvre_timeout_s: f.manoeuvre_timeout_s,
                retries: f.retries,
                rc_hz: f.rc_hz,
            },
            safety: SafetyLimits {
                battery_warn_pct: f.battery_warn_pct,
                battery_land_pct: f.battery_land_pct,
                temperature_warn_c: f.temperature_warn_c,
                temperature_land_c: f.temperature_land_c,
                lost_land_s: f.lost_land_s,
                lost_std_m: f.lost_std_m,
                state_timeout_s: f.state_timeout_s,
            },
            preflight: PreflightSettings {
                battery_takeoff_pct: f.battery_takeoff_pct,
                frames: f.preflight_frames,
                landmark_fraction: f.preflight_landmark_fraction,
                timeout_s: f.preflight_timeout_s,
            },
            on_agent_lost: f.on_agent_lost,
        }
    }
}

impl From<TelloSection> for TelloFile {
    fn from(t: TelloSection) -> Self {
        let (v, l, s, p) = (t.video, t.link, t.safety, t.preflight);
        Self {
            virtual_drones: t.virtual_drones,
            state_hz: t.state_hz,
            state_port: t.state_port,
            video_port: v.port,
            video: v.enabled,
            video_resolution: v.resolution,
            video_fps: v.fps,
            video_bitrate: v.bitrate,
            reply_timeout_s: l.reply_timeout_s,
            manoeuvre_timeout_s: l.manoeuvre_timeout_s,
            retries: l.retries,
            rc_hz: l.rc_hz,
            battery_warn_pct: s.battery_warn_pct,
            battery_land_pct: s.battery_land_pct,
            temperature_warn_c: s.temperature_warn_c,
            temperature_land_c: s.temperature_land_c,
            lost_land_s: s.lost_land_s,
            lost_std_m: s.lost_std_m,
            state_timeout_s: s.state_timeout_s,
            battery_takeoff_pct: p.battery_takeoff_pct,
            preflight_frames: p.frames,
            preflight_landmark_fraction: p.landmark_fraction,
            preflight_timeout_s: p.timeout_s,
            on_agent_lost: t.on_agent_lost,
        }
    }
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
            video: VideoSettings {
                enabled: false,
                port: 11111,
                resolution: VideoResolution::High,
                fps: VideoFps::High,
                bitrate: 0,
            },
            link: LinkSettings {
                reply_timeout_s: 1.0,
                manoeuvre_timeout_s: 20.0,
                retries: 3,
                rc_hz: 20.0,
            },
            safety: SafetyLimits::default(),
            preflight: PreflightSettings {
                battery_takeoff_pct: 30.0,
                frames: 10,
                landmark_fraction: 0.5,
                timeout_s: 10.0,
            },
            on_agent_lost: TeamRule::LandAll,
        }
    }
}

impl Default for TelloFile {
    fn default() -> Self {
        TelloSection::default().into()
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
    pub fn video_commands(&self) -> Vec<advswarm_tello::Command> {
        use advswarm_tello::{Command, Fps};
        let mut out = Vec::new();
        let v = &self.video;
        if v.resolution != VideoResolution::High {
            out.push(Command::SetResolution { high: false });
        }
        match v.fps {
            VideoFps::High => {}
            VideoFps::Middle => out.push(Command::SetFps(Fps::Middle)),
            VideoFps::Low => out.push(Command::SetFps(Fps::Low)),
        }
        if v.bitrate != 0 {
            out.push(Command::SetBitrate(v.bitrate));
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
        let (v, l, s, p) = (&self.video, &self.link, &self.safety, &self.preflight);
        Range::closed(1.0, 200.0).unit("Hz").check("tello.state_hz", self.state_hz)?;
        Range::closed(1.0, 100.0).unit("Hz").check("tello.rc_hz", l.rc_hz)?;
        ensure!(v.port != 0, "tello.video_port must not be 0");
        count("tello.video_bitrate", v.bitrate, 0, 5)?;
        for (what, v) in [
            ("reply_timeout_s", l.reply_timeout_s),
            ("manoeuvre_timeout_s", l.manoeuvre_timeout_s),
            ("lost_land_s", s.lost_land_s),
            ("state_timeout_s", s.state_timeout_s),
            ("preflight_timeout_s", p.timeout_s),
        ] {
            Range::duration().check(format!("tello.{what}"), v)?;
        }
        Range::left_open(0.0, 1000.0).unit("m").check("tello.lost_std_m", s.lost_std_m)?;
        count("tello.retries", l.retries, 0, MAX_RETRIES)?;
        for (what, v) in [
            ("battery_warn_pct", s.battery_warn_pct),
            ("battery_land_pct", s.battery_land_pct),
            ("battery_takeoff_pct", p.battery_takeoff_pct),
        ] {
            Range::closed(0.0, 100.0).unit("%").check(format!("tello.{what}"), v)?;
        }
        ensure!(
            s.battery_land_pct <= s.battery_warn_pct,
            "tello.battery_land_pct must not exceed battery_warn_pct"
        );
        ensure!(
            s.battery_land_pct <= p.battery_takeoff_pct,
            "tello.battery_takeoff_pct must not be below battery_land_pct (a drone would take \
             off only to land at once)"
        );
        count("tello.preflight_frames", p.frames, 1, 300)?;
        Range::closed(0.0, 1.0).check("tello.preflight_landmark_fraction", p.landmark_fraction)?;
        for (what, v) in [
            ("temperature_warn_c", s.temperature_warn_c),
            ("temperature_land_c", s.temperature_land_c),
        ] {
            Range::closed(-40.0, 150.0).unit("°C").check(format!("tello.{what}"), v)?;
        }
        ensure!(
            s.temperature_warn_c <= s.temperature_land_c,
            "tello.temperature_warn_c must not be above temperature_land_c"
        );
        Ok(())
    }

    /// The reply timeout.
    ///
    /// # Errors
    /// When `reply_timeout_s` is no duration (validation refuses that at load).
    pub fn reply_timeout(&self) -> anyhow::Result<Duration> {
        crate::config::duration("tello.reply_timeout_s", self.link.reply_timeout_s)
    }

    /// The manoeuvre timeout.
    ///
    /// # Errors
    /// When `manoeuvre_timeout_s` is no duration (validation refuses that at load).
    pub fn manoeuvre_timeout(&self) -> anyhow::Result<Duration> {
        crate::config::duration("tello.manoeuvre_timeout_s", self.link.manoeuvre_timeout_s)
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
        bad(|t| t.link.rc_hz = f64::NAN, "rc_hz");
        bad(|t| t.link.reply_timeout_s = -1.0, "reply_timeout_s");
        bad(|t| t.safety.battery_land_pct = 50.0, "battery_land_pct");
        bad(|t| t.safety.temperature_land_c = 10.0, "temperature_warn_c");
        bad(|t| t.video.port = 0, "video_port");
        bad(|t| t.video.bitrate = 6, "video_bitrate");
        bad(|t| t.safety.state_timeout_s = 1e300, "tello.state_timeout_s");
        bad(|t| t.safety.lost_std_m = 0.0, "tello.lost_std_m");
        bad(|t| t.link.retries = 1000, "tello.retries");
        bad(|t| t.safety.temperature_warn_c = -300.0, "tello.temperature_warn_c");
    }

    /// The file stays one flat table: every field read into its part and written back, unknown
    /// fields refused.
    #[test]
    fn the_flat_table_reads_into_its_parts_and_back() {
        let t: TelloSection = toml::from_str(
            "virtual = false\nvideo = true\nvideo_port = 12000\nretries = 5\nlost_std_m = 0.7\npreflight_frames = 20\n",
        )
        .unwrap();
        assert!(!t.virtual_drones && t.video.enabled);
        assert_eq!((t.video.port, t.link.retries, t.preflight.frames), (12000, 5, 20));
        assert_eq!(t.safety.lost_std_m, 0.7);
        assert_eq!(t.state_hz, TelloSection::default().state_hz, "the rest at its default");
        let back: TelloSection = toml::from_str(&toml::to_string(&t).unwrap()).unwrap();
        assert_eq!(back, t);
        let e = toml::from_str::<TelloSection>("video_fsp = \"low\"").unwrap_err().to_string();
        assert!(e.contains("video_fsp"), "{e}");
    }

    #[test]
    fn the_stream_commands_are_sent_only_for_what_differs_from_power_on() {
        use advswarm_tello::{Command, Fps};
        assert!(
            TelloSection::default().video_commands().is_empty(),
            "an SDK 2.0 drone streams as is"
        );
        let mut t = TelloSection::default();
        t.video.resolution = VideoResolution::Low;
        t.video.fps = VideoFps::Middle;
        t.video.bitrate = 3;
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
