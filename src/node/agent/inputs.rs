//! The agent's inputs: every subscription's sample decoded once into one [`AgentInput`]. The
//! checks that do not depend on what the schedulers hold are made here and nowhere else: the
//! schema (decoding), the robot a message is for, the robot a state's key names, finite
//! numbers, and the lockstep tick window. A sample that fails one is counted by its
//! [`DropReason`] and goes no further; what is left to the schedulers is ordering (late,
//! duplicate, stale), which needs their state.

use crate::bus::{DropCounts, DropReason, Inbound};
use crate::experiment::Experiment;
use advswarm_protocol::{
    CameraFrame, Clock, Detections, Key, Message, RobotId, State, Topology, Vio, decode,
};
use zenoh::sample::SampleKind;

/// Lockstep: inputs more than this many ticks ahead of the next tick are dropped
/// ([`DropReason::FutureTick`]), so that a sender of bogus ticks cannot make the buffers grow
/// without bound.
pub(super) const FUTURE_WINDOW: u64 = 64;

/// Which subscription a sample came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Tag {
    /// This robot's boxes (`detections`, or `detections_attacked` for an attack target).
    Detections,
    /// This robot's camera frames, for the detector (`camera` or `camera_attacked`).
    Camera,
    /// This robot's odometry.
    Vio,
    /// A neighbour's state.
    State,
    /// The swarm's clock.
    Clock,
    /// The swarm's graph σ(t).
    Topology,
    /// A liveliness token of the swarm.
    Alive,
}

/// One usable input.
#[derive(Debug)]
pub(super) enum AgentInput {
    /// This robot's boxes of one frame.
    Detections(Detections),
    /// One camera frame of this robot.
    Camera(CameraFrame),
    /// One odometry sample of this robot.
    Vio(Vio),
    /// Neighbour `from`'s state (never this robot's own).
    State { from: usize, state: State },
    /// A clock tick (or the stop).
    Clock(Clock),
    /// A graph and the tick it holds from.
    Topology(Topology),
    /// Robot `robot`'s liveliness token appeared (`up`) or went.
    Alive { robot: usize, up: bool },
}

/// A judged input and the key it came on (for the drop log).
pub(super) struct Judged {
    /// The input.
    pub input: AgentInput,
    /// Its key expression.
    pub key: String,
}

/// Judges robot `index`'s samples.
pub(super) struct Inputs {
    me: RobotId,
    index: usize,
    lockstep: bool,
    /// Every input that was not used, by reason.
    pub drops: DropCounts,
}

impl Inputs {
    /// The judge of robot `index` of `exp`.
    pub fn new(exp: &Experiment, index: usize, me: RobotId) -> Self {
        let lockstep = exp.experiment.clock == crate::experiment::ClockKind::Lockstep;
        Self { me, index, lockstep, drops: DropCounts::default() }
    }

    /// Decodes and checks one sample; `next` is the schedulers' next tick. `None`: dropped
    /// (and counted), or of no use (our own state echoed, a token of no robot of ours).
    pub fn judge(&mut self, inbound: Inbound<Tag>, exp: &Experiment, next: u64) -> Option<Judged> {
        let Inbound { tag, key, kind, payload } = inbound;
        let input = match tag {
            Tag::Detections => {
                let d: Detections = self.decode(&payload, &key)?;
                self.own(&d.header.robot, &key)?;
                self.window(d.header.tick, next, &key)?;
                AgentInput::Detections(d)
            }
            Tag::Camera => {
                let f: CameraFrame = self.decode(&payload, &key)?;
                self.own(&f.header.robot, &key)?;
                self.window(f.header.tick, next, &key)?;
                AgentInput::Camera(f)
            }
            Tag::Vio => {
                let v: Vio = self.decode(&payload, &key)?;
                self.own(&v.header.robot, &key)?;
                self.window(v.header.tick, next, &key)?;
                AgentInput::Vio(v)
            }
            Tag::State => {
                let s: State = self.decode(&payload, &key)?;
                let Some(from) = exp.robot_index(s.header.robot.as_str()) else {
                    return self.drop(DropReason::UnknownRobot, &key);
                };
                // The header must name the robot the key names: otherwise one robot could
                // speak for another.
                if Key::parse(&key).ok().and_then(|k| k.robot().cloned()).as_ref()
                    != Some(&s.header.robot)
                {
                    return self.drop(DropReason::KeyMismatch, &key);
                }
                if from == self.index {
                    return None; // our own state, echoed by the subscription
                }
                if !s.position[..2].iter().all(|v| v.is_finite()) {
                    return self.drop(DropReason::NonFinite, &key);
                }
                self.window(s.header.tick, next, &key)?;
                AgentInput::State { from, state: s }
            }
            Tag::Clock => {
                let c: Clock = self.decode(&payload, &key)?;
                // The stop is never outside the window: a run cut short stops every agent.
                if !c.stop {
                    self.window(c.tick, next, &key)?;
                }
                AgentInput::Clock(c)
            }
            Tag::Topology => {
                let t: Topology = self.decode(&payload, &key)?;
                // Bounded memory: no graph is published that far ahead of the clock.
                self.window(t.header.tick, next, &key)?;
                AgentInput::Topology(t)
            }
            Tag::Alive => {
                let robot = Key::parse(&key).ok().and_then(|k| k.robot().cloned())?;
                let robot = exp.robot_index(robot.as_str())?;
                AgentInput::Alive { robot, up: kind == SampleKind::Put }
            }
        };
        Some(Judged { input, key })
    }

    /// Counts a drop; always `None`, for `return self.drop(…)`.
    pub fn drop<T>(&mut self, reason: DropReason, key: &str) -> Option<T> {
        self.drops.count(reason, key);
        None
    }

    fn decode<M: Message>(&mut self, payload: &[u8], key: &str) -> Option<M> {
        match decode::<M>(payload) {
            Ok(m) => Some(m),
            Err(e) => {
                self.drops.count_decode(&e, key);
                None
            }
        }
    }

    /// A message about this robot, or a counted [`DropReason::WrongRobot`].
    fn own(&mut self, robot: &RobotId, key: &str) -> Option<()> {
        if *robot == self.me { Some(()) } else { self.drop(DropReason::WrongRobot, key) }
    }

    /// Lockstep: tick k within [`FUTURE_WINDOW`] of `next`, or a counted
    /// [`DropReason::FutureTick`]. Realtime inputs are not bounded here.
    fn window(&mut self, k: u64, next: u64, key: &str) -> Option<()> {
        if self.lockstep && k > next + FUTURE_WINDOW {
            self.drop(DropReason::FutureTick, key)
        } else {
            Some(())
        }
    }
}
