//! `[agent]`: the agent node's runtime parameters (topics and timeouts), as opposed to its
//! estimator and controller, which have their own sections.

use advswarm_protocol::Topic;
use serde::{Deserialize, Serialize};

/// `[agent]`: the agent node's runtime parameters. Every timeout is a duration in (0, 86400] s.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentSection {
    /// Topic the agent reads its boxes from: `detections` (the simulator's, or its own
    /// detector's) or `detections_attacked` (the attacker's output).
    #[serde(with = "detections_topic")]
    pub detections_topic: Topic,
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
    /// Lockstep: the loop time each box beyond a frame's first costs, s, in [0, 1] (default 0:
    /// off). The robot's loop falls behind by that much per tick; once it owes a whole tick it
    /// spends that tick finishing the last one (its estimate and command held, no new frame),
    /// so its T_s and its measurements' age grow with the boxes it processes
    /// (`node::agent::overload`). The paper measured 35 ms a loop, 41 ms under a 10-box
    /// overload: 0.0006 s a box.
    pub overload_s_per_box: f64,
    /// How many robots' agents one process hosts (default 1: a process per robot). With more,
    /// `advswarm run` starts ⌈N / k⌉ processes, robots in `[[robots]]` order, each robot still
    /// its own agent on the bus (its own keys, its own liveliness token; on a secure bus its
    /// own session with its own credentials; on an open bus the robots of a process share its
    /// session, so their messages to each other stay inside it). Fewer processes on few cores
    /// run large teams faster; a process that dies takes all its robots down with it.
    pub robots_per_process: usize,
    /// How long the launcher waits for the agents of `[[robots]] agent = "external"` to join
    /// (their liveliness tokens) before it fails the run, s. The simulator starts after they
    /// have.
    pub external_wait_s: f64,
}

impl Default for AgentSection {
    fn default() -> Self {
        Self {
            detections_topic: Topic::Detections,
            neighbour_timeout_s: 0.2,
            stall_timeout_s: 20.0,
            hold_until_fix: true,
            detections_grace_s: 0.015,
            overload_s_per_box: 0.0,
            robots_per_process: 1,
            external_wait_s: 60.0,
        }
    }
}

/// `agent.detections_topic` in TOML: the topic's key segment, one of the two detection topics.
mod detections_topic {
    use advswarm_protocol::Topic;
    use serde::{Deserialize, Deserializer, Serializer};

    const CHOICES: [Topic; 2] = [Topic::Detections, Topic::DetectionsAttacked];

    pub fn serialize<S: Serializer>(topic: &Topic, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(topic.segment())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Topic, D::Error> {
        let text = String::deserialize(d)?;
        CHOICES.into_iter().find(|t| t.segment() == text).ok_or_else(|| {
            serde::de::Error::custom(format!(
                "unknown detections topic {text:?}: expected \"detections\" or \"detections_attacked\""
            ))
        })
    }
}
