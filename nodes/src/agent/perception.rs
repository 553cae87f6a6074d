//! The agent's perception (`[perception] source = "detector"`, paper Fig. 2's object detector):
//! this robot's camera frames of `<robot>/camera` (or `camera_attacked` when the attacker
//! perturbs its pixels) through the ONNX detector into `<robot>/detections`. One layer over the
//! agent crate's [`Detector`]: frame decoding, the model, its counters and the bus.
//!
//! A frame that cannot be used (no image, bad bytes, a failed inference) yields an empty
//! detection list — the tick still runs, as a missed measurement — and is counted by reason and
//! logged (rate-limited), never a panic.
//!
//! The detections always go out on the bus (the attacker's detection-level models and the logs
//! read them there). When nobody sits between, the agent also takes them straight into its tick
//! instead of reading its own message back; for an attack target it reads the attacker's
//! `detections_attacked`, as with the oracle.
//!
//! Lockstep: a frame seen again (the simulator resends a tick whose command was late) is not
//! run again — the stored detections of that tick go out once more, so that the attacker and
//! the agent see the same bytes.

use super::detector_stage::DetectorStage;
use super::detector_thread::{DetectorThread, Priority};
use super::inputs::Tag;
use advswarm_bus::{self as bus, Inbound, Outlet};
use advswarm_experiment::Experiment;
use advswarm_experiment::stats::DetectorStats;
use advswarm_protocol::{CameraFrame, Detections, Key, Topic};
use tokio::sync::mpsc;

/// The detector stage of one agent, on the bus.
pub(super) struct Perception {
    stage: DetectorThread,
    /// `<robot>/detections`: this robot's detector output.
    raw_out: Outlet,
    /// Whether the agent takes its detections straight into its tick (not an attack target).
    direct: bool,
    /// The last frame's detections, for a resent frame.
    last: Option<Detections>,
    lockstep: bool,
    _sub: zenoh::pubsub::Subscriber<()>,
}

impl Perception {
    /// Loads the model and subscribes to the camera, or `None` with the oracle.
    pub async fn start(
        exp: &Experiment,
        index: usize,
        session: &zenoh::Session,
        tx: &mpsc::UnboundedSender<Inbound<Tag>>,
    ) -> anyhow::Result<Option<Self>> {
        if !exp.perception.uses_detector() {
            return Ok(None);
        }
        // The model loads before anything subscribes: a missing model or ONNX Runtime fails the
        // agent at once, with the message that says what to do.
        let lockstep = exp.experiment.clock == advswarm_experiment::ClockKind::Lockstep;
        let priority = if lockstep { Priority::Idle } else { Priority::Normal };
        let stage =
            DetectorThread::spawn(DetectorStage::load(&exp.perception.detector)?, priority)?;
        let (swarm, me) = (exp.swarm().clone(), exp.robot_id(index).clone());
        let raw = Key::per_robot(swarm.clone(), me.clone(), Topic::Detections)?;
        let raw_out = Outlet::declare(session, raw.to_key_expr()).await?;
        let camera = Key::per_robot(swarm, me, exp.camera_topic(index))?;
        let sub = bus::subscribe(session, camera.to_key_expr(), Tag::Camera, tx.clone()).await?;
        let direct = !exp.attack_targets().contains(&index);
        Ok(Some(Self { stage, raw_out, direct, last: None, lockstep, _sub: sub }))
    }

    /// Whether the agent feeds its own detections into its tick (no attacker between).
    pub fn feeds_directly(&self) -> bool {
        self.direct
    }

    /// One camera frame: detect (or, for a lockstep tick seen again, reuse its detections) and
    /// publish them. The detections for the agent's own tick, when it takes them directly.
    pub async fn on_frame(&mut self, frame: &CameraFrame) -> anyhow::Result<Option<Detections>> {
        let k = frame.header.tick;
        let seen = self.last.as_ref().filter(|d| d.header.tick == k && self.lockstep).cloned();
        let detections = match seen {
            Some(d) => d,
            None => {
                let d = self.stage.detect(frame).await?;
                self.last = Some(d.clone());
                d
            }
        };
        self.raw_out.send(&detections).await?;
        Ok(self.direct.then_some(detections))
    }

    /// Preflight: whether the detector finds the landmark (`class`) in a decoded frame of the
    /// drone's video, on the ground. Not published, not counted in the run's detector stats.
    pub fn sees(&mut self, frame: &advswarm_tello::video::Frame, class: u32) -> bool {
        self.stage.sees(frame, class)
    }

    /// The stage's counters for the agent's stats file.
    pub fn stats(&self) -> DetectorStats {
        self.stage.stats()
    }
}
