//! `[agent]`: the agent node's runtime parameters (topics and timeouts), as opposed to its
//! estimator and controller, which have their own sections.

use serde::{Deserialize, Serialize};

/// `[agent]`: the agent node's runtime parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentSection {
    /// Topic the agent reads its boxes from (`detections`; an attacker republishes on another).
    pub detections_topic: String,
    /// Realtime: a neighbour state older than this is a broken link (a_ij = 0), s.
    pub neighbour_timeout_s: f64,
    /// Lockstep: give up when tick inputs do not arrive for this long, s.
    pub stall_timeout_s: f64,
    /// Hover (no consensus command) until the first position is associated, instead of flying
    /// on x̂_0 = 0.
    pub hold_until_fix: bool,
    /// Realtime: a tick whose detections have not arrived this long after its VIO runs without
    /// boxes (a missed measurement), s.
    pub detections_grace_s: f64,
}

impl Default for AgentSection {
    fn default() -> Self {
        Self {
            detections_topic: "detections".into(),
            neighbour_timeout_s: 0.2,
            stall_timeout_s: 20.0,
            hold_until_fix: true,
            detections_grace_s: 0.015,
        }
    }
}
