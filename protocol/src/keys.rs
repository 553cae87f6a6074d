//! Key expressions: the [`Topic`]s, concrete [`Key`]s with their builders and parser, and
//! wildcard [`Selector`]s.
//!
//! The key space, all under `advswarm/<swarm>/`:
//!
//! | topic | key |
//! |---|---|
//! | [`Topic::Clock`] | `advswarm/<swarm>/clock` |
//! | [`Topic::Topology`] | `advswarm/<swarm>/topology` |
//! | [`Topic::Takeoff`] | `advswarm/<swarm>/takeoff` |
//! | [`Topic::Camera`] ... [`Topic::Telemetry`] | `advswarm/<swarm>/<robot>/{camera,detections,vio,state,cmd,truth,telemetry}` |
//! | [`Topic::DetectionsAttacked`], [`Topic::CameraAttacked`] | `advswarm/<swarm>/<robot>/{detections_attacked,camera_attacked}` (the attacker's output, read by its target's agent) |
//! | [`Topic::Preflight`] | `advswarm/<swarm>/<robot>/preflight` |
//! | [`Topic::Alarm`] | `advswarm/<swarm>/<robot>/alarm` |
//! | [`Topic::Alive`] (liveliness token) | `advswarm/<swarm>/<robot>/alive/<run>` (the run's nonce in decimal: a token of another run, or of no run, satisfies no wait of this one) |
//! | [`Topic::AttackLog`] | `advswarm/<swarm>/attack/<robot>/log` |
//!
//! Swarm names and robot ids are validated (see [`RobotId`]), robot ids may not be reserved
//! words, so every key is a valid, wildcard-free Zenoh key expression and no two topics collide.

use std::fmt;
use std::str::FromStr;

use crate::error::KeyError;
use crate::{Message, RobotId, SwarmName};

/// First segment of every key.
pub const PREFIX: &str = "advswarm";

/// A topic of the key space: what a key carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Topic {
    /// `clock`, swarm-wide: [`Clock`](crate::Clock).
    Clock,
    /// `topology`, swarm-wide: [`Topology`](crate::Topology).
    Topology,
    /// `<robot>/camera`: [`CameraFrame`](crate::CameraFrame).
    Camera,
    /// `<robot>/detections`: [`Detections`](crate::Detections).
    Detections,
    /// `<robot>/vio`: [`Vio`](crate::Vio).
    Vio,
    /// `<robot>/state`: [`State`](crate::State).
    State,
    /// `<robot>/cmd`: [`Command`](crate::Command).
    Cmd,
    /// `<robot>/truth`: [`Truth`](crate::Truth).
    Truth,
    /// `<robot>/telemetry`: [`Telemetry`](crate::Telemetry).
    Telemetry,
    /// `<robot>/detections_attacked`: [`Detections`](crate::Detections) after the attacker's
    /// detection-level models; the attacked robot's agent reads them instead of `detections`.
    DetectionsAttacked,
    /// `<robot>/camera_attacked`: [`CameraFrame`](crate::CameraFrame)s with attacked pixels; the
    /// attacked robot's detector reads them instead of `camera`.
    CameraAttacked,
    /// `<robot>/alive/<run>`: liveliness token, no payload, scoped to one run.
    Alive,
    /// `takeoff`, swarm-wide: [`Takeoff`](crate::Takeoff), the coordinator's go or no-go.
    Takeoff,
    /// `<robot>/preflight`: [`Preflight`](crate::Preflight), a drone's checks before takeoff.
    Preflight,
    /// `<robot>/alarm`: [`Alarm`](crate::Alarm), a monitor's alarm raised or cleared.
    Alarm,
    /// `attack/<robot>/log`: [`AttackLog`](crate::AttackLog).
    AttackLog,
}

impl Topic {
    /// Every topic, in declaration order.
    pub const ALL: [Topic; 16] = [
        Topic::Clock,
        Topic::Topology,
        Topic::Camera,
        Topic::Detections,
        Topic::Vio,
        Topic::State,
        Topic::Cmd,
        Topic::Truth,
        Topic::Telemetry,
        Topic::DetectionsAttacked,
        Topic::CameraAttacked,
        Topic::Alive,
        Topic::AttackLog,
        Topic::Takeoff,
        Topic::Preflight,
        Topic::Alarm,
    ];

    /// Whether the key of this topic names a robot (all but `clock`, `topology` and `takeoff`).
    pub const fn is_per_robot(self) -> bool {
        !matches!(self, Topic::Clock | Topic::Topology | Topic::Takeoff)
    }

    /// The last segment of the topic's keys (`"log"` for [`Topic::AttackLog`]).
    pub const fn segment(self) -> &'static str {
        match self {
            Topic::Clock => "clock",
            Topic::Topology => "topology",
            Topic::Camera => "camera",
            Topic::Detections => "detections",
            Topic::Vio => "vio",
            Topic::State => "state",
            Topic::Cmd => "cmd",
            Topic::Truth => "truth",
            Topic::Telemetry => "telemetry",
            Topic::DetectionsAttacked => "detections_attacked",
            Topic::CameraAttacked => "camera_attacked",
            Topic::Alive => "alive",
            Topic::AttackLog => "log",
            Topic::Takeoff => "takeoff",
            Topic::Preflight => "preflight",
            Topic::Alarm => "alarm",
        }
    }

    /// The topic of a `<robot>/<segment>` key, if `segment` is one.
    fn from_robot_segment(segment: &str) -> Option<Topic> {
        Topic::ALL.into_iter().find(|t| {
            t.is_per_robot()
                && !matches!(t, Topic::AttackLog | Topic::Alive)
                && t.segment() == segment
        })
    }
}

impl fmt::Display for Topic {
    /// The key pattern below `advswarm/<swarm>/`, e.g. `<robot>/state`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Topic::Clock | Topic::Topology | Topic::Takeoff => f.write_str(self.segment()),
            Topic::AttackLog => f.write_str("attack/<robot>/log"),
            Topic::Alive => f.write_str("<robot>/alive/<run>"),
            _ => write!(f, "<robot>/{}", self.segment()),
        }
    }
}

/// A concrete key: swarm, topic, (for per-robot topics) robot and (for a liveliness token) the
/// run. The robot is present exactly when [`Topic::is_per_robot`], the run only for
/// [`Topic::Alive`]; the constructors enforce it.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Key {
    swarm: SwarmName,
    topic: Topic,
    robot: Option<RobotId>,
    /// The run of a liveliness token (0 for every other topic).
    run: u64,
}

impl Key {
    /// `advswarm/<swarm>/clock`.
    pub fn clock(swarm: SwarmName) -> Key {
        Key { swarm, topic: Topic::Clock, robot: None, run: 0 }
    }

    /// `advswarm/<swarm>/topology`.
    pub fn topology(swarm: SwarmName) -> Key {
        Key { swarm, topic: Topic::Topology, robot: None, run: 0 }
    }

    /// `advswarm/<swarm>/takeoff`.
    pub fn takeoff(swarm: SwarmName) -> Key {
        Key { swarm, topic: Topic::Takeoff, robot: None, run: 0 }
    }

    /// `advswarm/<swarm>/attack/<target>/log`.
    pub fn attack_log(swarm: SwarmName, target: RobotId) -> Key {
        Key { swarm, topic: Topic::AttackLog, robot: Some(target), run: 0 }
    }

    /// `advswarm/<swarm>/<robot>/alive/<run>`, the liveliness token of a robot (or process) in
    /// run `run` (its nonce; 0 for processes started by hand without one).
    pub fn alive(swarm: SwarmName, robot: RobotId, run: u64) -> Key {
        Key { swarm, topic: Topic::Alive, robot: Some(robot), run }
    }

    /// The key of a swarm-wide topic; [`KeyError::WrongScope`] for a per-robot one.
    pub fn swarm_wide(swarm: SwarmName, topic: Topic) -> Result<Key, KeyError> {
        if topic.is_per_robot() {
            return Err(KeyError::WrongScope { topic, per_robot: true });
        }
        Ok(Key { swarm, topic, robot: None, run: 0 })
    }

    /// The key of a per-robot topic (including [`Topic::AttackLog`]; for [`Topic::Alive`], the
    /// token of run 0: [`Key::alive`] names the run); [`KeyError::WrongScope`] for a
    /// swarm-wide one.
    pub fn per_robot(swarm: SwarmName, robot: RobotId, topic: Topic) -> Result<Key, KeyError> {
        if !topic.is_per_robot() {
            return Err(KeyError::WrongScope { topic, per_robot: false });
        }
        Ok(Key { swarm, topic, robot: Some(robot), run: 0 })
    }

    /// The key of message type `M` for `robot` (ignored for swarm-wide topics).
    pub fn of<M: Message>(swarm: SwarmName, robot: RobotId) -> Key {
        let robot = M::TOPIC.is_per_robot().then_some(robot);
        Key { swarm, topic: M::TOPIC, robot, run: 0 }
    }

    /// The key a message is published on: its header's swarm, its topic and its
    /// [`Message::key_robot`].
    pub fn for_message<M: Message>(msg: &M) -> Key {
        let robot = M::TOPIC.is_per_robot().then(|| msg.key_robot().clone());
        Key { swarm: msg.header().swarm.clone(), topic: M::TOPIC, robot, run: 0 }
    }

    /// The swarm segment.
    pub fn swarm(&self) -> &SwarmName {
        &self.swarm
    }

    /// The topic.
    pub fn topic(&self) -> Topic {
        self.topic
    }

    /// The robot segment, for per-robot topics.
    pub fn robot(&self) -> Option<&RobotId> {
        self.robot.as_ref()
    }

    /// The run of a liveliness token; `None` for every other topic.
    pub fn run(&self) -> Option<u64> {
        (self.topic == Topic::Alive).then_some(self.run)
    }

    /// Parses one of our concrete keys. Anything else is a typed [`KeyError`]: another prefix,
    /// an empty segment, a bad swarm name or robot id, an unknown topic or layout. Wildcards
    /// (`*`, `**`, `$*`) are not keys and fail as bad names.
    pub fn parse(s: &str) -> Result<Key, KeyError> {
        let segs: Vec<&str> = s.split('/').collect();
        if segs.iter().any(|seg| seg.is_empty()) {
            return Err(KeyError::EmptySegment(s.to_owned()));
        }
        if segs[0] != PREFIX {
            return Err(KeyError::WrongPrefix(s.to_owned()));
        }
        if segs.len() < 3 {
            return Err(KeyError::UnknownTopic(s.to_owned()));
        }
        let swarm = SwarmName::new(segs[1]).map_err(KeyError::BadSwarm)?;
        let robot = |seg: &str| RobotId::new(seg).map_err(KeyError::BadRobot);
        match &segs[2..] {
            ["clock"] => Ok(Key::clock(swarm)),
            ["topology"] => Ok(Key::topology(swarm)),
            ["takeoff"] => Ok(Key::takeoff(swarm)),
            ["attack", r, "log"] => Ok(Key::attack_log(swarm, robot(r)?)),
            // Decimal digits only: one run has one key.
            [r, "alive", run]
                if run.bytes().all(|b| b.is_ascii_digit())
                    && (*run == "0" || !run.starts_with('0')) =>
            {
                let run = run.parse().map_err(|_| KeyError::UnknownTopic(s.to_owned()))?;
                Ok(Key::alive(swarm, robot(r)?, run))
            }
            [r, t] => {
                let topic = Topic::from_robot_segment(t)
                    .ok_or_else(|| KeyError::UnknownTopic(s.to_owned()))?;
                Ok(Key { swarm, topic, robot: Some(robot(r)?), run: 0 })
            }
            _ => Err(KeyError::UnknownTopic(s.to_owned())),
        }
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.topic, &self.robot) {
            (Topic::AttackLog, Some(r)) => write!(f, "{PREFIX}/{}/attack/{r}/log", self.swarm),
            (Topic::Alive, Some(r)) => write!(f, "{PREFIX}/{}/{r}/alive/{}", self.swarm, self.run),
            (t, Some(r)) => write!(f, "{PREFIX}/{}/{r}/{}", self.swarm, t.segment()),
            (t, None) => write!(f, "{PREFIX}/{}/{}", self.swarm, t.segment()),
        }
    }
}

impl FromStr for Key {
    type Err = KeyError;
    fn from_str(s: &str) -> Result<Key, KeyError> {
        Key::parse(s)
    }
}

/// What a [`Selector`] selects.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum Selection {
    /// One concrete key.
    Exact(Key),
    /// One per-robot topic of every robot of a swarm (every run's tokens for `Alive`).
    EveryRobot { swarm: SwarmName, topic: Topic },
    /// Every robot's liveliness token of one run.
    AliveInRun { swarm: SwarmName, run: u64 },
    /// One robot's liveliness tokens of every run.
    AliveOf { swarm: SwarmName, robot: RobotId },
    /// Every `<robot>/<topic>` key of one robot (not its attack log, nor its tokens).
    Robot { swarm: SwarmName, robot: RobotId },
    /// Every key of a swarm.
    Swarm(SwarmName),
    /// Every key of every swarm.
    Everything,
}

/// A key expression selecting a set of our keys, for subscribers and liveliness queries, e.g.
/// "every robot's state" `advswarm/<swarm>/*/state`. [`Selector::matches`] tells which concrete
/// keys it selects; the tests check that against Zenoh's own `intersects`.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct Selector(Selection);

impl Selector {
    /// Exactly one key.
    pub fn key(key: Key) -> Selector {
        Selector(Selection::Exact(key))
    }

    /// One per-robot topic of every robot: `advswarm/<swarm>/*/<topic>`, or
    /// `advswarm/<swarm>/attack/*/log` for [`Topic::AttackLog`], or every run's tokens
    /// `advswarm/<swarm>/*/alive/*` for [`Topic::Alive`]. A swarm-wide topic has a single key:
    /// [`KeyError::WrongScope`] (use [`Selector::key`]).
    pub fn every_robot(swarm: SwarmName, topic: Topic) -> Result<Selector, KeyError> {
        if !topic.is_per_robot() {
            return Err(KeyError::WrongScope { topic, per_robot: false });
        }
        Ok(Selector(Selection::EveryRobot { swarm, topic }))
    }

    /// Every `<robot>/<topic>` key of one robot: `advswarm/<swarm>/<robot>/*` (camera to
    /// telemetry; not `attack/<robot>/log`, nor its tokens `<robot>/alive/<run>`).
    pub fn robot(swarm: SwarmName, robot: RobotId) -> Selector {
        Selector(Selection::Robot { swarm, robot })
    }

    /// Every robot's (and process's) liveliness token of run `run`:
    /// `advswarm/<swarm>/*/alive/<run>`. What a run waits for and watches: a token of another
    /// run is none of its own.
    pub fn alive_in_run(swarm: SwarmName, run: u64) -> Selector {
        Selector(Selection::AliveInRun { swarm, run })
    }

    /// One robot's liveliness tokens of every run: `advswarm/<swarm>/<robot>/alive/*` (a role's
    /// right to declare its own).
    pub fn alive_of(swarm: SwarmName, robot: RobotId) -> Selector {
        Selector(Selection::AliveOf { swarm, robot })
    }

    /// Every key of a swarm: `advswarm/<swarm>/**`.
    pub fn swarm(swarm: SwarmName) -> Selector {
        Selector(Selection::Swarm(swarm))
    }

    /// Every key of every swarm: `advswarm/**`.
    pub fn everything() -> Selector {
        Selector(Selection::Everything)
    }

    /// Whether `key` is among the keys this selector selects.
    pub fn matches(&self, key: &Key) -> bool {
        match &self.0 {
            Selection::Exact(k) => k == key,
            Selection::EveryRobot { swarm, topic } => key.swarm == *swarm && key.topic == *topic,
            Selection::AliveInRun { swarm, run } => {
                key.swarm == *swarm && key.topic == Topic::Alive && key.run == *run
            }
            Selection::AliveOf { swarm, robot } => {
                key.swarm == *swarm
                    && key.topic == Topic::Alive
                    && key.robot.as_ref() == Some(robot)
            }
            Selection::Robot { swarm, robot } => {
                key.swarm == *swarm
                    && !matches!(key.topic, Topic::AttackLog | Topic::Alive)
                    && key.robot.as_ref() == Some(robot)
            }
            Selection::Swarm(swarm) => key.swarm == *swarm,
            Selection::Everything => true,
        }
    }
}

impl fmt::Display for Selector {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.0 {
            Selection::Exact(k) => k.fmt(f),
            Selection::EveryRobot { swarm, topic: Topic::AttackLog } => {
                write!(f, "{PREFIX}/{swarm}/attack/*/log")
            }
            Selection::EveryRobot { swarm, topic: Topic::Alive } => {
                write!(f, "{PREFIX}/{swarm}/*/alive/*")
            }
            Selection::EveryRobot { swarm, topic } => {
                write!(f, "{PREFIX}/{swarm}/*/{}", topic.segment())
            }
            Selection::AliveInRun { swarm, run } => write!(f, "{PREFIX}/{swarm}/*/alive/{run}"),
            Selection::AliveOf { swarm, robot } => write!(f, "{PREFIX}/{swarm}/{robot}/alive/*"),
            Selection::Robot { swarm, robot } => write!(f, "{PREFIX}/{swarm}/{robot}/*"),
            Selection::Swarm(swarm) => write!(f, "{PREFIX}/{swarm}/**"),
            Selection::Everything => write!(f, "{PREFIX}/**"),
        }
    }
}

impl From<Key> for Selector {
    fn from(key: Key) -> Selector {
        Selector::key(key)
    }
}

/// Conversions into Zenoh key expressions (feature `zenoh`).
#[cfg(feature = "zenoh")]
mod zenoh_impls {
    use zenoh::key_expr::KeyExpr;

    use super::{Key, KeyError, Selector};

    /// Builds a key expression from one of our strings. Our keys and selectors are canonical
    /// key expressions by construction (validated segments of `[A-Za-z0-9_-]`, wildcards only
    /// as whole `*` / `**` segments); the feature's tests check that for every shape.
    fn key_expr(s: String) -> KeyExpr<'static> {
        match KeyExpr::try_from(s) {
            Ok(ke) => ke,
            Err(e) => panic!("advswarm-protocol built an invalid key expression: {e}"),
        }
    }

    impl From<&Key> for KeyExpr<'static> {
        fn from(key: &Key) -> KeyExpr<'static> {
            key_expr(key.to_string())
        }
    }

    impl From<Key> for KeyExpr<'static> {
        fn from(key: Key) -> KeyExpr<'static> {
            key_expr(key.to_string())
        }
    }

    impl From<&Selector> for KeyExpr<'static> {
        fn from(sel: &Selector) -> KeyExpr<'static> {
            key_expr(sel.to_string())
        }
    }

    impl From<Selector> for KeyExpr<'static> {
        fn from(sel: Selector) -> KeyExpr<'static> {
            key_expr(sel.to_string())
        }
    }

    impl TryFrom<&KeyExpr<'_>> for Key {
        type Error = KeyError;
        /// Parses a received sample's key expression (see [`Key::parse`]).
        fn try_from(ke: &KeyExpr<'_>) -> Result<Key, KeyError> {
            Key::parse(ke.as_str())
        }
    }

    impl Key {
        /// This key as a Zenoh key expression.
        pub fn to_key_expr(&self) -> KeyExpr<'static> {
            self.into()
        }
    }

    impl Selector {
        /// This selector as a Zenoh key expression.
        pub fn to_key_expr(&self) -> KeyExpr<'static> {
            self.into()
        }
    }
}
