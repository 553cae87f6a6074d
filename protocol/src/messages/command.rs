//! `<robot>/cmd`: the coordination layer's command to the driver.

use serde::{Deserialize, Serialize};

use super::impl_message;
use crate::{Header, Topic};

/// A flight command (key `advswarm/<swarm>/<robot>/cmd`), both in SI and as Tello rc percent.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Command {
    /// Common header.
    pub header: Header,
    /// Tilt `[pitch, roll]`, rad.
    pub tilt: [f64; 2],
    /// Vertical speed, m/s, up positive.
    pub vertical_speed: f64,
    /// Yaw rate, rad/s.
    pub yaw_rate: f64,
    /// Tello `rc a b c d` percent values (roll, pitch, throttle, yaw), each in [-100, 100].
    pub rc: [i8; 4],
}

impl_message!(Command, Topic::Cmd);
