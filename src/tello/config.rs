//! `[tello]`: fly through the Tello SDK over UDP — real Tello EDUs, or virtual ones that the
//! simulator answers as — instead of the simulator's command key.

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
}

impl Default for TelloSection {
    fn default() -> Self {
        Self {
            virtual_drones: true,
            state_hz: 20.0,
            state_port: 8890,
            video_port: 11111,
            video: false,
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
        }
    }
}

fn secs(what: &str, v: f64) -> anyhow::Result<Duration> {
    Duration::try_from_secs_f64(v)
        .ok()
        .filter(|d| !d.is_zero())
        .with_context(|| format!("tello.{what} must be positive"))
}

impl TelloSection {
    /// Checks the ranges; the error names the field.
    pub fn validate(&self) -> anyhow::Result<()> {
        ensure!(
            self.state_hz.is_finite() && (1.0..=200.0).contains(&self.state_hz),
            "tello.state_hz must be in 1..=200"
        );
        ensure!(
            self.rc_hz.is_finite() && (1.0..=100.0).contains(&self.rc_hz),
            "tello.rc_hz must be in 1..=100"
        );
        ensure!(self.video_port != 0, "tello.video_port must not be 0");
        for (what, v) in [
            ("reply_timeout_s", self.reply_timeout_s),
            ("manoeuvre_timeout_s", self.manoeuvre_timeout_s),
            ("lost_land_s", self.lost_land_s),
            ("lost_std_m", self.lost_std_m),
            ("state_timeout_s", self.state_timeout_s),
        ] {
            secs(what, v)?;
        }
        for (what, v) in [
            ("battery_warn_pct", self.battery_warn_pct),
            ("battery_land_pct", self.battery_land_pct),
        ] {
            ensure!(v.is_finite() && (0.0..=100.0).contains(&v), "tello.{what} must be in 0..=100");
        }
        ensure!(
            self.battery_land_pct <= self.battery_warn_pct,
            "tello.battery_land_pct must not exceed battery_warn_pct"
        );
        ensure!(
            self.temperature_warn_c.is_finite()
                && self.temperature_land_c.is_finite()
                && self.temperature_warn_c <= self.temperature_land_c,
            "tello.temperature_warn_c must be finite and not above temperature_land_c"
        );
        Ok(())
    }

    /// The reply timeout.
    pub fn reply_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.reply_timeout_s)
    }

    /// The manoeuvre timeout.
    pub fn manoeuvre_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.manoeuvre_timeout_s)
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
    }
}
