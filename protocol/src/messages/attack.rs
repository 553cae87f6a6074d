//! `attack/<robot>/log`: what the attacker did to one robot's perception at one tick.

use serde::{Deserialize, Serialize};

use crate::{Header, Message, RobotId, Topic};

/// The attacker's record for one tick (key `advswarm/<swarm>/attack/<target>/log`), so metrics
/// can compare what was done with what the estimator saw.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttackLog {
    /// Common header; `robot` is the attacker process.
    pub header: Header,
    /// The robot whose perception is attacked (the key's robot segment).
    pub target: RobotId,
    /// Whether misclassification is active this tick (β_k).
    pub misclassification_active: bool,
    /// Detections relabelled this tick.
    pub relabelled: u32,
    /// Detections dropped this tick.
    pub dropped: u32,
    /// Spurious boxes added this tick.
    pub spurious_added: u32,
    /// Delay applied to the message, s.
    pub delay_s: f64,
    /// Bias added to the target box `[x, y, w, h]` in pixels, if any.
    pub bias_xywh: Option<[f64; 4]>,
}

impl Message for AttackLog {
    const TOPIC: Topic = Topic::AttackLog;
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn key_robot(&self) -> &RobotId {
        &self.target
    }
}
