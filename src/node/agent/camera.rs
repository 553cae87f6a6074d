//! The agent's perception stage on the bus (`[perception] source = "detector"`): camera frames
//! of `<robot>/camera` (or `camera_attacked` when the attacker perturbs this robot's pixels)
//! through the ONNX detector into this robot's `<robot>/detections`.
//!
//! The detections always go out on the bus (the attacker's detection-level models and the logs
//! read them there). When nobody sits between, the agent also takes them straight into its tick
//! instead of reading its own message back; for an attack target it reads the attacker's
//! `detections_attacked`, as with the oracle.
//!
//! Lockstep: a frame seen again (the simulator resends a tick whose command was late) is not
//! run again — the stored detections of that tick go out once more, so the attacker and the
//! agent see the same bytes.

use super::{Agent, FUTURE_WINDOW, Input};
use crate::bus::{self, Inbound, Outlet, decode_counted};
use crate::experiment::Experiment;
use crate::perception::stage::DetectorStage;
use advswarm_protocol::{CameraFrame, Detections, RobotId, SwarmName};
use tokio::sync::mpsc;

/// The detector stage of one agent.
pub(super) struct Perception {
    stage: DetectorStage,
    /// `<robot>/detections`: this robot's detector output.
    raw_out: Outlet,
    /// Whether the agent takes its detections straight into its tick (not an attack target).
    direct: bool,
    /// The last frame's detections, by tick, for a resent frame.
    last: Option<Detections>,
    _sub: zenoh::pubsub::Subscriber<()>,
}

impl Perception {
    /// Loads the model and subscribes to the camera, or `None` with the oracle.
    pub async fn start(
        exp: &Experiment,
        index: usize,
        session: &zenoh::Session,
        swarm: &SwarmName,
        me: &RobotId,
        tx: &mpsc::UnboundedSender<Inbound<Input>>,
    ) -> anyhow::Result<Option<Self>> {
        if !exp.perception.uses_detector() {
            return Ok(None);
        }
        // The model loads before anything subscribes: a missing model or ONNX Runtime fails the
        // agent at once, with the message that says what to do.
        let stage = DetectorStage::load(&exp.perception)?;
        let base = format!("advswarm/{swarm}/{me}");
        let raw_out = Outlet::declare(session, bus::key(format!("{base}/detections"))?).await?;
        let camera = bus::key(format!("{base}/{}", exp.camera_topic(index)))?;
        let sub = bus::subscribe(session, camera, Input::Camera, tx.clone()).await?;
        let direct = !exp.attack_targets().contains(&index);
        Ok(Some(Self { stage, raw_out, direct, last: None, _sub: sub }))
    }

    /// Whether the agent feeds its own detections into its tick (no attacker between).
    pub fn feeds_directly(&self) -> bool {
        self.direct
    }

    /// The stage's counters for the agent's stats file.
    pub fn stats(&self) -> crate::stats::DetectorStats {
        let s = self.stage.stats();
        crate::stats::DetectorStats {
            frames: s.frames,
            rejected: s.rejected.clone(),
            boxes: s.boxes,
            boxes_by_class: s.boxes_by_class.clone(),
            frames_with_class: s.frames_with_class.clone(),
            median_detect_us: s.median_detect_us(),
        }
    }
}

impl Agent {
    /// One camera frame: detect (or reuse tick k's detections), publish, and take them in.
    pub(super) async fn on_camera(&mut self, key: &str, payload: &[u8]) -> anyhow::Result<()> {
        let Some(frame) = decode_counted::<CameraFrame>(payload, key, &mut self.drops) else {
            return Ok(());
        };
        if frame.header.robot != self.me {
            self.drops.count("wrong_robot", key);
            return Ok(());
        }
        let k = frame.header.tick;
        if self.lockstep && k > self.next + FUTURE_WINDOW {
            self.drops.count("future_tick", key);
            return Ok(());
        }
        let Some(p) = self.perception.as_mut() else {
            return Ok(());
        };
        let seen = p.last.as_ref().filter(|d| d.header.tick == k && self.lockstep).cloned();
        let detections = match seen {
            Some(d) => d,
            None => {
                let d = p.stage.detect(&frame);
                p.last = Some(d.clone());
                d
            }
        };
        p.raw_out.send(&detections).await?;
        if p.direct {
            self.on_detections(detections, key).await?;
        }
        Ok(())
    }
}
