//! `[[robots]]`: each robot's name, where it starts and its place in the formation.

use serde::{Deserialize, Serialize};

/// One `[[robots]]` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// Robot name (a key segment: letters, digits, `-`, `_`; not one of
    /// [`RESERVED_ROBOT_NAMES`](super::RESERVED_ROBOT_NAMES)).
    pub name: String,
    /// Initial position, robot minus landmark, world W, m.
    pub position: [f64; 3],
    /// Initial yaw, rad.
    #[serde(default)]
    pub yaw: f64,
    /// Formation offset p*_i, world x-y, m.
    pub offset: [f64; 2],
    /// With `[tello] virtual = false`: the drone's address, `HOST[:PORT]` (port 8889 when left
    /// out), e.g. "192.168.10.11" on an access point (docs/hardware.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tello: Option<String>,
    /// With `[tello] virtual = false`, direct mode: the network interface this drone's Wi-Fi is
    /// on, e.g. "wlan1" — its command, state and video sockets are bound to it
    /// (SO_BINDTODEVICE), so that drones that all answer at 192.168.10.1, one adapter each,
    /// are flown as the drones they are. Needs root (CAP_NET_RAW).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub interface: Option<String>,
}
