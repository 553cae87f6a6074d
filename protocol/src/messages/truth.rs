//! `<robot>/truth`: the simulator's ground truth.

use serde::{Deserialize, Serialize};

use super::{Quaternion, Vec3, impl_message};
use crate::{Header, Topic};

/// Ground truth of one robot (key `advswarm/<swarm>/<robot>/truth`), published by `sim`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Truth {
    /// Common header; `robot` is the robot described (not the `sim` process).
    pub header: Header,
    /// Position of the robot minus the landmark, in W, m.
    pub position: Vec3,
    /// Velocity in W, m/s.
    pub velocity: Vec3,
    /// Attitude, body to world, `[w, x, y, z]`.
    pub attitude: Quaternion,
}

impl_message!(Truth, Topic::Truth);
