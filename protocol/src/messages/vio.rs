//! `<robot>/vio`: visual-inertial odometry sample.

use serde::{Deserialize, Serialize};

use super::{Quaternion, Vec3, impl_message};
use crate::{Header, Topic};

/// Velocity and attitude from VIO (key `advswarm/<swarm>/<robot>/vio`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Vio {
    /// Common header.
    pub header: Header,
    /// Velocity in the world frame W, m/s.
    pub velocity: Vec3,
    /// Attitude, body to world, as a unit quaternion `[w, x, y, z]`.
    pub attitude: Quaternion,
    /// Per-axis velocity variance in W, (m/s)², if the source reports one.
    pub velocity_var: Option<Vec3>,
    /// Height above the ground, m (a Tello's time-of-flight sensor), if the source has one.
    /// Absent on the wire when `None`, so messages without it keep their old bytes.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height: Option<f64>,
}

impl_message!(Vio, Topic::Vio);
