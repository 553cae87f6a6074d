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
    /// The run the message belongs to: a nonce that `advswarm run` draws for each run and hands
    /// every process, so that a stray process of an older run, or a second run on the same
    /// router, is told apart and its messages refused. 0 when none was given (processes started
    /// by hand with the same `--run-id`, or none). Absent on the wire means 0: writers that
    /// predate it still decode (an added field, so [`SCHEMA_VERSION`] is unchanged).
    #[serde(default)]
    pub run: u64,
}

impl Header {
    /// A header of the current [`SCHEMA_VERSION`], of no particular run (0).
    pub fn new(swarm: SwarmName, robot: RobotId, tick: u64, stamp_ns: u64) -> Self {
        Header { schema: SCHEMA_VERSION, swarm, robot, tick, stamp_ns, run: 0 }
    }

    /// The same header, of run `run`.
    pub fn in_run(mut self, run: u64) -> Self {
        self.run = run;
        self
    }
}
