//! The agent's inputs: every subscription's sample decoded once into one [`AgentInput`]. The
//! checks that do not depend on what the schedulers hold are made here and nowhere else: the
//! schema (decoding), the run, the robot a message is for, the robot a state's key names,
//! finite numbers, the tick window and the stamp. A sample that fails one is counted by its
//! [`DropReason`] and goes no further, so it can never take the place of a valid one; what is
//! left to the schedulers is ordering (late, duplicate, stale), which needs their state.
//!
//! The windows:
//! - lockstep: a tick at most [`FUTURE_WINDOW`] ahead of the next one, and a stamp that is the
//!   tick's own (k · T_s, [`Experiment::lockstep_stamp_ns`]) on every message the simulator
//!   stamps (camera, detections, VIO, clock) and on the neighbours' states;
//! - realtime, simulated (the clock drives the ticks): a tick at most [`REALTIME_AHEAD`] ahead of
//!   the newest clock, and a stamp that can be the tick's on the run's clock (k · T_s, late by
//!   at most [`STAMP_LAG`](crate::window::STAMP_LAG)); a clock itself at most [`REALTIME_AHEAD`] ahead of the tick this
//!   host's own clock extrapolates from the last one ([`ClockAnchor`]), below the plan's last
//!   tick, and naming the graph σ(t) has at its tick;
//! - realtime, paced by the drive (a Tello's state strings): a stamp within [`STAMP_WINDOW`] of
//!   this host's UNIX time, and a tick at most [`CLOCK_JUMP`] ahead of the stream's previous one
//!   (a Tello's camera frames are not paced: its link stamps them with the run clock's tick and
//!   time, as the simulator stamps its own, so they pass the simulated windows);
//! - neighbours' states in realtime: a stamp (their publish time, UNIX) within [`STAMP_WINDOW`]
//!   of this host's clock; their ticks are bounded by the links (`links.rs`).

use advswarm_bus::{self as bus, Inbound, same_run};
use advswarm_experiment::Experiment;
use advswarm_experiment::stats::DropCounts;
use advswarm_experiment::stats::DropReason;
use advswarm_protocol::{
    CameraFrame, Clock, Detections, Header, Key, Message, RobotId, State, Topology, Truth, Vio,
    decode,
};
use zenoh::sample::SampleKind;

use crate::window::ClockAnchor;
use crate::window::ClockRefusal;
pub(super) use crate::window::{CLOCK_JUMP, FUTURE_WINDOW, REALTIME_AHEAD, STAMP_WINDOW};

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
    /// A robot's true position, for the medium's range law only.
    Truth,
}

/// This robot's own streams, for the paced tick windows.
#[derive(Debug, Clone, Copy)]
enum Stream {
    Detections = 0,
    Camera = 1,
    Vio = 2,
}

/// One usable input.
// A state (with its 6×6 covariance) is the largest; each input is moved once, so boxing it
// would only add an allocation per message.
#[allow(clippy::large_enum_variant)]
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
    /// The clock source's liveliness token appeared (`up`) or went.
    Timekeeper { up: bool },
    /// Robot `robot`'s true position at `tick` (the simulator's `truth`), for the medium.
    Truth { robot: usize, tick: u64, position: [f64; 3] },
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
    /// The run's nonce: messages of any other run are refused.
    run: u64,
    /// Realtime, per stream (detections, camera, VIO): whether the drive paces it (a Tello's
    /// frames and state strings, and the detections made from those frames), so that its ticks
    /// and stamps are the drone's, not the clock's.
    paced: [bool; 3],
    /// Realtime: the newest clock, the anchor of the windows.
    pub clock: ClockAnchor,
    /// Realtime: inputs of ticks below this were queued while this process stood still (a
    /// SIGSTOP, a stalled host): they are refused as [`DropReason::Backlog`].
    pub backlog_below: u64,
    /// Realtime, paced: the newest tick of each of this robot's streams (detections, camera, VIO).
    paced_ticks: [Option<u64>; 3],
    /// Every input that was not used, by reason.
    pub drops: DropCounts,
}

impl Inputs {
    /// The judge of robot `index` of `exp` in run `run`; `paced` when a Tello paces the
    /// odometry (its frames, and the detections made of them, are on the run's clock).
    pub fn new(exp: &Experiment, index: usize, me: RobotId, run: u64, paced: bool) -> Self {
        let lockstep = exp.experiment.clock == advswarm_experiment::ClockKind::Lockstep;
        Self {
            me,
            index,
            lockstep,
            run,
            paced: [false, false, paced],
            clock: ClockAnchor::new(exp.tick_s(), exp.experiment.ticks),
            backlog_below: 0,
            paced_ticks: [None; 3],
            drops: DropCounts::default(),
        }
    }

    /// Decodes and checks one sample; `next` is the schedulers' next tick. `None`: dropped
    /// (and counted), or of no use (our own state echoed, a token of no robot of ours).
    pub fn judge(&mut self, inbound: Inbound<Tag>, exp: &Experiment, next: u64) -> Option<Judged> {
        let Inbound { tag, key, kind, payload: zenoh_payload } = inbound;
        // Borrowed from Zenoh's buffer when it is one slice (a small message); a camera frame
        // arrives as its fragments, which the camera's shared decode joins once.
        let payload = zenoh_payload.to_bytes();
        let input = match tag {
            Tag::Detections => {
                let d: Detections = self.decode(&payload, &key)?;
                self.own_stream(&d.header, Stream::Detections, exp, next, &key)?;
                AgentInput::Detections(d)
            }
            Tag::Camera => {
                // The frame's fragments joined once, the pixels a slice of that (not copied
                // again by the decoder).
                let f: CameraFrame =
                    bus::decode_counted_shared(&zenoh_payload, &key, &mut self.drops)?;
                self.own_stream(&f.header, Stream::Camera, exp, next, &key)?;
                AgentInput::Camera(f)
            }
            Tag::Vio => {
                let v: Vio = self.decode(&payload, &key)?;
                self.own_stream(&v.header, Stream::Vio, exp, next, &key)?;
                AgentInput::Vio(v)
            }
            Tag::State => {
                let s: State = self.decode(&payload, &key)?;
                same_run(&s.header, self.run, &key, &mut self.drops)?;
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
                if self.lockstep {
                    self.stamp_is(s.header.stamp_ns, exp.lockstep_stamp_ns(s.header.tick), &key)?;
                } else {
                    self.stamp_near(s.header.stamp_ns, self.now_ns(exp, next), &key)?;
                    // Every robot's ticks are the run clock's (a drone's frames are stamped
                    // with it too).
                    self.ahead_of_clock(s.header.tick, &key)?;
                    self.not_backlog(s.header.tick, &key)?;
                }
                AgentInput::State { from, state: s }
            }
            Tag::Clock => {
                let c: Clock = self.decode(&payload, &key)?;
                same_run(&c.header, self.run, &key, &mut self.drops)?;
                // The stop is never outside the window: whether it is obeyed is the agent's
                // `StopRule` (at the plan's stop, or once the clock's source has left).
                if !c.stop {
                    self.window(c.tick, next, &key)?;
                    if self.lockstep {
                        self.stamp_is(c.header.stamp_ns, exp.lockstep_stamp_ns(c.tick), &key)?;
                    } else {
                        self.realtime_clock(&c, &key)?;
                    }
                    // The graph a clock names is σ(t)'s at its tick, or it is no clock of ours.
                    if c.topology_tick != exp.schedule().at(c.tick).map(|s| s.from_tick) {
                        return self.drop(DropReason::OffPlan, &key);
                    }
                }
                AgentInput::Clock(c)
            }
            Tag::Topology => {
                let t: Topology = self.decode(&payload, &key)?;
                same_run(&t.header, self.run, &key, &mut self.drops)?;
                // Bounded memory: no graph is published that far ahead of the clock.
                self.window(t.header.tick, next, &key)?;
                self.ahead_of_clock(t.header.tick, &key)?;
                AgentInput::Topology(t)
            }
            Tag::Truth => {
                let t: Truth = self.decode(&payload, &key)?;
                same_run(&t.header, self.run, &key, &mut self.drops)?;
                let Some(robot) = exp.robot_index(t.header.robot.as_str()) else {
                    return self.drop(DropReason::UnknownRobot, &key);
                };
                if Key::parse(&key).ok().and_then(|k| k.robot().cloned()).as_ref()
                    != Some(&t.header.robot)
                {
                    return self.drop(DropReason::KeyMismatch, &key);
                }
                if !t.position.iter().all(|v| v.is_finite()) {
                    return self.drop(DropReason::NonFinite, &key);
                }
                self.window(t.header.tick, next, &key)?;
                if self.lockstep {
                    self.stamp_is(t.header.stamp_ns, exp.lockstep_stamp_ns(t.header.tick), &key)?;
                } else {
                    self.ahead_of_clock(t.header.tick, &key)?;
                }
                AgentInput::Truth { robot, tick: t.header.tick, position: t.position }
            }
            Tag::Alive => {
                let robot = Key::parse(&key).ok().and_then(|k| k.robot().cloned())?;
                if robot.as_str() == advswarm_experiment::TIMEKEEPER_NAME {
                    return Some(Judged {
                        input: AgentInput::Timekeeper { up: kind == SampleKind::Put },
                        key,
                    });
                }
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

    /// One of this robot's own streams: its run, its robot, and its tick and stamp windows.
    fn own_stream(
        &mut self,
        header: &Header,
        stream: Stream,
        exp: &Experiment,
        next: u64,
        key: &str,
    ) -> Option<()> {
        same_run(header, self.run, key, &mut self.drops)?;
        self.own(&header.robot, key)?;
        self.window(header.tick, next, key)?;
        if self.lockstep {
            self.stamp_is(header.stamp_ns, exp.lockstep_stamp_ns(header.tick), key)
        } else if self.paced[stream as usize] {
            self.stamp_near(header.stamp_ns, self.now_ns(exp, next), key)?;
            let last = &mut self.paced_ticks[stream as usize];
            if last.is_some_and(|l| header.tick > l.saturating_add(CLOCK_JUMP)) {
                return self.drop(DropReason::FutureTick, key);
            }
            *last = Some(last.map_or(header.tick, |l| l.max(header.tick)));
            Some(())
        } else {
            self.ahead_of_clock(header.tick, key)?;
            self.not_backlog(header.tick, key)?;
            if self.clock.admits_stamp(header.tick, header.stamp_ns) {
                Some(())
            } else {
                self.drop(DropReason::BadStamp, key)
            }
        }
    }

    /// Realtime: a tick not queued while this process stood still ([`Self::backlog_below`]).
    fn not_backlog(&mut self, tick: u64, key: &str) -> Option<()> {
        if tick < self.backlog_below { self.drop(DropReason::Backlog, key) } else { Some(()) }
    }

    /// Realtime, simulated: a tick at most [`REALTIME_AHEAD`] ahead of the newest clock (before
    /// the first clock, of the first ticks).
    fn ahead_of_clock(&mut self, tick: u64, key: &str) -> Option<()> {
        if self.lockstep {
            return Some(());
        }
        if self.clock.admits_tick(tick, REALTIME_AHEAD) {
            Some(())
        } else {
            self.drop(DropReason::FutureTick, key)
        }
    }

    /// Realtime: a clock no further ahead than this host's clock expects and stamped at its
    /// tick's time; an older one is no anchor (it still passes, the schedules ignore it), a
    /// newer one becomes the anchor.
    fn realtime_clock(&mut self, c: &Clock, key: &str) -> Option<()> {
        match self.clock.hear(c.tick, c.header.stamp_ns, std::time::Instant::now()) {
            Ok(()) => Some(()),
            Err(ClockRefusal::FutureTick) => self.drop(DropReason::FutureTick, key),
            Err(ClockRefusal::BadStamp) => self.drop(DropReason::BadStamp, key),
        }
    }

    /// Lockstep: the stamp must be exactly the tick's.
    fn stamp_is(&mut self, stamp: u64, expected: u64, key: &str) -> Option<()> {
        if stamp == expected { Some(()) } else { self.drop(DropReason::BadStamp, key) }
    }

    /// Realtime: this robot's clock, UNIX ns, off by a `[[faults]] skew` in force at `tick`.
    fn now_ns(&self, exp: &Experiment, tick: u64) -> u64 {
        skewed(advswarm_bus::process::unix_ns(), exp.fault_plan().skew_ns(tick, self.index))
    }

    /// Realtime: the stamp must be within [`STAMP_WINDOW`] of `reference`.
    fn stamp_near(&mut self, stamp: u64, reference: u64, key: &str) -> Option<()> {
        if stamp.abs_diff(reference) <= STAMP_WINDOW {
            Some(())
        } else {
            self.drop(DropReason::BadStamp, key)
        }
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

/// `ns` moved by `by` ns, saturating at the ends of `u64`.
pub(super) fn skewed(ns: u64, by: i64) -> u64 {
    ns.saturating_add_signed(by)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::window::FUTURE_WINDOW;
    use advswarm_protocol::{Image, ImageEncoding, encode};

    /// Well-formed camera frames that are not this robot's frame of a tick it can run — another
    /// robot's, another run's, a tick past the window, a stamp not the tick's — are counted
    /// drops before any reaches the detector; this robot's own frame of the tick passes.
    #[test]
    fn a_well_formed_but_wrong_camera_frame_is_a_counted_drop() {
        let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
            .join("configs/paper/exp01.toml");
        let exp = Experiment::load(&path).expect("exp01 loads");
        let (run, next) = (77, 10);
        let me = exp.robot_id(0).clone();
        let mut inputs = Inputs::new(&exp, 0, me.clone(), run, false);
        let key = format!("advswarm/{}/{}/camera", exp.swarm().as_str(), me.as_str());
        let frame = |robot: &RobotId, tick: u64, stamp_ns: u64, run_id: u64| {
            let mut header = Header::new(exp.swarm().clone(), robot.clone(), tick, stamp_ns);
            header.run = run_id;
            let image = Image { encoding: ImageEncoding::Rgb8, data: vec![7u8; 4 * 3 * 3].into() };
            CameraFrame { header, width: 4, height: 3, image: Some(image), oracle_boxes: vec![] }
        };
        let stamp = |k: u64| exp.lockstep_stamp_ns(k);
        let mut judge = |f: &CameraFrame| {
            let inbound = Inbound {
                tag: Tag::Camera,
                key: key.clone(),
                kind: SampleKind::Put,
                payload: bus::Payload::from(encode(f)),
            };
            inputs.judge(inbound, &exp, next).map(|j| j.input)
        };
        let other = exp.robot_id(1);
        let far = next + FUTURE_WINDOW + 1;
        let wrong = [
            (frame(other, next, stamp(next), run), DropReason::WrongRobot),
            (frame(&me, next, stamp(next), run + 1), DropReason::OtherRun),
            (frame(&me, far, stamp(far), run), DropReason::FutureTick),
            (frame(&me, next, stamp(next) + 1, run), DropReason::BadStamp),
        ];
        let mut expected = DropCounts::default();
        for (f, reason) in &wrong {
            assert!(judge(f).is_none(), "{reason:?} passed");
            expected.count(*reason, &key);
        }
        let own = frame(&me, next, stamp(next), run);
        match judge(&own) {
            Some(AgentInput::Camera(got)) => assert_eq!(got, own),
            _ => panic!("this robot's frame of the tick was refused"),
        }
        assert_eq!(inputs.drops, expected);
    }

    /// The simulator's truth, read for the medium's range law: another run's, one whose header
    /// names another robot than its key, a non-finite position, a far tick and a stamp not the
    /// tick's are counted drops; a neighbour's truth of the tick passes.
    #[test]
    fn a_well_formed_but_wrong_truth_is_a_counted_drop() {
        use advswarm_protocol::Truth;
        let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
            .join("configs/paper/exp01.toml");
        let exp = Experiment::load(&path).expect("exp01 loads");
        let (run, next) = (77, 10);
        let me = exp.robot_id(0).clone();
        let other = exp.robot_id(1).clone();
        let mut inputs = Inputs::new(&exp, 0, me.clone(), run, false);
        let key = format!("advswarm/{}/{}/truth", exp.swarm().as_str(), other.as_str());
        let truth = |robot: &RobotId, tick: u64, stamp_ns: u64, run_id: u64, x: f64| {
            let mut header = Header::new(exp.swarm().clone(), robot.clone(), tick, stamp_ns);
            header.run = run_id;
            Truth {
                header,
                position: [x, -3.0, 0.7],
                velocity: [0.0; 3],
                attitude: [1.0, 0.0, 0.0, 0.0],
            }
        };
        let stamp = |k: u64| exp.lockstep_stamp_ns(k);
        let far = next + FUTURE_WINDOW + 1;
        let wrong = [
            (truth(&other, next, stamp(next), run + 1, 0.5), DropReason::OtherRun),
            (truth(&me, next, stamp(next), run, 0.5), DropReason::KeyMismatch),
            (truth(&other, next, stamp(next), run, f64::NAN), DropReason::NonFinite),
            (truth(&other, far, stamp(far), run, 0.5), DropReason::FutureTick),
            (truth(&other, next, stamp(next) + 1, run, 0.5), DropReason::BadStamp),
        ];
        let mut judge = |t: &Truth| {
            let inbound = Inbound {
                tag: Tag::Truth,
                key: key.clone(),
                kind: SampleKind::Put,
                payload: bus::Payload::from(encode(t)),
            };
            inputs.judge(inbound, &exp, next).map(|j| j.input)
        };
        let mut expected = DropCounts::default();
        for (t, reason) in &wrong {
            assert!(judge(t).is_none(), "{reason:?} passed");
            expected.count(*reason, &key);
        }
        match judge(&truth(&other, next, stamp(next), run, 0.5)) {
            Some(AgentInput::Truth { robot: 1, tick, position }) => {
                assert_eq!((tick, position), (next, [0.5, -3.0, 0.7]));
            }
            _ => panic!("the neighbour's truth of the tick was refused"),
        }
        assert_eq!(inputs.drops, expected);
    }
}
