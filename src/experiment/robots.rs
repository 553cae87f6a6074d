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
    /// With `[tello] virtual = false`: the drone's address, HOST[:PORT] (port 8889 when left
    /// out), e.g. "192.168.10.11" on an access point (docs/hardware.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tello: Option<String>,
}
