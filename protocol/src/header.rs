//! The [`Header`] that opens every message.

use serde::{Deserialize, Serialize};

use crate::{RobotId, SCHEMA_VERSION, SwarmName};

/// The common header, first field (`header`) of every message.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Header {
    /// Schema version of the payload; [`decode`](crate::decode) refuses any other than
    /// [`SCHEMA_VERSION`].
    pub schema: u16,
    /// Swarm the message belongs to (the `<swarm>` key segment).
    pub swarm: SwarmName,
    /// Sender: a robot id, or a process name such as `sim` or `attacker` for swarm-wide messages.
    pub robot: RobotId,
    /// Lockstep iteration k the message belongs to.
    pub tick: u64,
    /// Nanoseconds since the run's epoch: sim time in lockstep, wall clock in realtime.
    pub stamp_ns: u64,
}

impl Header {
    /// A header of the current [`SCHEMA_VERSION`].
    pub fn new(swarm: SwarmName, robot: RobotId, tick: u64, stamp_ns: u64) -> Self {
        Header { schema: SCHEMA_VERSION, swarm, robot, tick, stamp_ns }
    }
}
