//! `advswarm-experiment`: the experiment and what a run leaves behind.
//!
//! The experiment is one TOML file read by the launcher, the simulator and every agent, so that
//! all processes of a run agree on robots, topology, clock and parameters.
//!
//! [`ExperimentConfig`] is the file as parsed (one type per section, in this module's files;
//! every section and field is documented in configs/paper/exp01.toml; unknown fields are
//! errors). [`Experiment`] is the plan a process runs: a config that passed validation once,
//! with what validation resolved (the swarm name, the robot ids, σ(t)), so that nothing is
//! re-checked, or can fail, later in the run.

#![warn(missing_docs)]

pub mod agent;
pub mod atomic;
pub mod clock;
pub mod config;
pub mod coordination;
pub mod defence;
pub mod faults;
pub mod header;
pub mod links;
pub mod netlab;
pub mod network;
pub mod outcome;
pub mod perception;
pub mod preflight;
pub mod robots;
pub mod role;
pub mod rundir;
pub mod runlog;
pub mod security;
pub mod stats;
pub mod summary;
pub mod tello;
#[cfg(test)]
mod testfs;
#[cfg(test)]
mod tests;
pub mod topology;
mod validate;

pub use agent::AgentSection;
pub use clock::{LockstepClock, TickJitter};
pub use coordination::CoordinationSection;
pub use defence::{DefenceSection, MonitorSection};
pub use header::{ClockKind, ExperimentSection};
pub use network::{NetworkMode, NetworkSection};
pub use robots::RobotSection;
pub use topology::TopologySection;

use crate::topology::Schedule;
use advswarm_agent::estimator::EstimatorConfig;
use advswarm_attacker::AttackConfig;
use advswarm_protocol::{RobotId, SwarmName, Topic};
use advswarm_sim::WorldConfig;
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The name the attacker process uses on the bus: its own messages and its liveliness token
/// (`advswarm/<swarm>/attacker/alive/<run>`).
pub const ATTACKER_NAME: &str = "attacker";

/// The name the run's clock source (the simulator, or a flight's coordinator) declares its
/// liveliness token under (`advswarm/<swarm>/timekeeper/alive/<run>`): the agents obey a stop
/// before the plan's last tick only once that token has gone.
pub const TIMEKEEPER_NAME: &str = "timekeeper";

/// Names of processes that declare themselves on the bus as a robot would, which a robot may
/// therefore not take: the simulator waits for their liveliness tokens among the robots'. (The
/// protocol's own key words, such as `clock`, are refused by [`RobotId`] already.)
pub const RESERVED_ROBOT_NAMES: &[&str] = &[ATTACKER_NAME, TIMEKEEPER_NAME];

/// The whole experiment file, as parsed and not yet validated; [`Experiment::from_config`]
/// makes a plan of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    /// `[experiment]`.
    pub experiment: ExperimentSection,
    /// `[[robots]]`, in order; the first is the paper's robot 1.
    pub robots: Vec<RobotSection>,
    /// `[topology]`.
    #[serde(default)]
    pub topology: TopologySection,
    /// `[network]`.
    #[serde(default)]
    pub network: NetworkSection,
    /// `[agent]`.
    #[serde(default)]
    pub agent: AgentSection,
    /// `[estimator]`: the agent's estimator (camera, localization, filter, gate).
    #[serde(default)]
    pub estimator: EstimatorConfig,
    /// `[coordination]`.
    #[serde(default)]
    pub coordination: CoordinationSection,
    /// `[monitor]`: the agents' attack monitors and their false-alarm rates (absent: every
    /// monitor on at its defaults).
    #[serde(default)]
    pub monitor: MonitorSection,
    /// `[defence]`: what an agent does about an alarm on a neighbour; absent = nothing.
    #[serde(default)]
    pub defence: Option<DefenceSection>,
    /// `[world]`: the simulator.
    #[serde(default)]
    pub world: WorldConfig,
    /// `[perception]`: rendered frames + the ONNX detector (default) or the oracle's boxes.
    #[serde(default)]
    pub perception: perception::PerceptionSection,
    /// `[attack]`: the attacker process on the targets' perception; absent = no attacker.
    #[serde(default)]
    pub attack: Option<AttackConfig>,
    /// `[netlab]`: run each robot's agent in its own network namespace, with the lab's routers
    /// and real, impaired links (needs root); absent = every process on this host's loopback.
    #[serde(default)]
    pub netlab: Option<netlab::LabSpec>,
    /// `[security]`: authenticated sessions and per-role access control on the bus (absent:
    /// none, anyone who reaches the router reads and writes every key).
    #[serde(default)]
    pub security: security::SecuritySection,
    /// `[[faults]]`: partitions and isolations of the robots' network on a timed plan.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<faults::FaultSection>,
    /// `[tello]`: fly through the Tello SDK over UDP (virtual or real drones) instead of the
    /// simulator's command key; realtime only. Absent = the simulator takes `cmd` over Zenoh.
    #[serde(default)]
    pub tello: Option<tello::TelloSection>,
}

impl ExperimentConfig {
    /// Reads an experiment file without validating it, to change it before
    /// [`Experiment::from_config`]; a parse error names the file and the field.
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        config::load_toml(path)
    }

    /// Index of a robot by name.
    pub fn robot_index(&self, name: &str) -> Option<usize> {
        self.robots.iter().position(|r| r.name == name)
    }

    /// The length of one tick, s: `dt_s` in lockstep, 1 / `rate_hz` in realtime.
    pub fn tick_s(&self) -> f64 {
        self.experiment.tick_s()
    }

    /// Robots whose perception the attacker tampers with (indices), empty without `[attack]`.
    pub fn attack_targets(&self) -> Vec<usize> {
        let Some(a) = &self.attack else { return Vec::new() };
        a.targets.iter().filter_map(|t| self.robot_index(t)).collect()
    }

    /// The detections topic robot i's agent reads: the attacker's output
    /// (`detections_attacked`) for a target, else `agent.detections_topic`.
    pub fn detections_topic(&self, i: usize) -> Topic {
        if self.attack_targets().contains(&i) {
            Topic::DetectionsAttacked
        } else {
            self.agent.detections_topic
        }
    }

    /// The lockstep clock of a run with `seed`: k · T_s, or `[experiment] dt_jitter`'s seeded
    /// tick lengths.
    fn lockstep_clock_for(&self, seed: u64) -> LockstepClock {
        let e = &self.experiment;
        match (&e.dt_jitter, e.clock) {
            (Some(j), ClockKind::Lockstep) => LockstepClock::jittered(e.dt_s, j, e.ticks, seed),
            _ => LockstepClock::fixed(e.dt_s),
        }
    }

    /// The camera topic robot i's agent reads: the attacker's output (`camera_attacked`) for a
    /// target of an attack with image models, else the simulator's `camera`.
    pub fn camera_topic(&self, i: usize) -> Topic {
        let image = self.attack.as_ref().is_some_and(|a| a.has_image_models());
        if image && self.attack_targets().contains(&i) {
            Topic::CameraAttacked
        } else {
            Topic::Camera
        }
    }
}

/// A validated experiment: the config and what validating it resolved. Built once per process
/// by [`Experiment::load`] (or [`Experiment::from_config`]); it reads as its config through
/// `Deref` (`exp.robots`, `exp.experiment.ticks`), read-only, since a changed config would need
/// validating again: change an [`ExperimentConfig`] and plan it anew instead.
#[derive(Debug, Clone)]
pub struct Experiment {
    config: ExperimentConfig,
    swarm: SwarmName,
    robot_ids: Vec<RobotId>,
    schedule: Schedule,
    clock: LockstepClock,
    links: Option<links::LinkPlan>,
    faults: faults::FaultPlan,
}

impl Experiment {
    /// How many ticks in a row a robot's log may lack and lack nothing: 1 when every tick has
    /// its row; when the robots' ticks are their camera frames (drones streaming video to the
    /// detector: a tick runs per frame, stamped with the clock's tick, so a log skips the ticks
    /// between frames), the clock ticks of three frame intervals — a frame or two lost in a
    /// burst are the camera's, counted in its stats, not a gap in the run.
    pub fn frame_ticks(&self) -> u64 {
        use crate::tello::VideoFps;
        match &self.tello {
            Some(t) if t.video.enabled && self.perception.uses_detector() => {
                let fps = match t.video.fps {
                    VideoFps::High => 30.0,
                    VideoFps::Middle => 15.0,
                    VideoFps::Low => 5.0,
                };
                (3.0 * self.experiment.rate_hz / fps).ceil().max(1.0) as u64
            }
            _ => 1,
        }
    }

    /// How many clock ticks before the stop tick a robot's log may end and still have done its
    /// part: `frame_ticks` when every tick is logged; when the ticks are camera frames, one
    /// second of clock ticks (at least `frame_ticks`), because the video path (decode, then
    /// detect, each on its own thread) holds the frames in flight when the stop comes, and under
    /// a loaded machine that lag has measured 8 ticks (CI, 2026-12-23), beyond any fixed number
    /// of frames. An agent that stopped doing its part ends far earlier or exits non-zero.
    pub fn end_slack_ticks(&self) -> u64 {
        let frames = self.frame_ticks();
        if frames == 1 { 1 } else { frames.max(self.experiment.rate_hz.ceil() as u64) }
    }

    /// Reads and validates an experiment file.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let config = ExperimentConfig::read(path)?;
        Self::from_config(config).with_context(|| format!("invalid experiment {}", path.display()))
    }

    /// Validates a config (every error naming its field) and resolves its names and σ(t).
    pub fn from_config(config: ExperimentConfig) -> anyhow::Result<Self> {
        let validate::Resolved { swarm, robot_ids, schedule, links, faults } =
            validate::validate(&config)?;
        let clock = config.lockstep_clock_for(config.experiment.seed);
        Ok(Self { config, swarm, robot_ids, schedule, clock, links, faults })
    }

    /// The plan of a run with another seed (`--seed`): the seed is part of the plan, since a
    /// jittered clock's ticks are drawn from it. Nothing else needs validating again.
    pub fn with_seed(mut self, seed: u64) -> Self {
        if seed != self.config.experiment.seed {
            self.config.experiment.seed = seed;
            self.clock = self.config.lockstep_clock_for(seed);
        }
        self
    }

    /// The lockstep clock: when each tick is, in simulated time.
    pub fn lockstep_clock(&self) -> &LockstepClock {
        &self.clock
    }

    /// The stamp of lockstep tick k, ns: its simulated time t_k as the simulator writes it in
    /// every header of the tick (k · T_s, or the sum of the drawn T_s under `dt_jitter`). In
    /// lockstep it is a function of (config, seed, k) alone, so a receiver can refuse a message
    /// whose stamp is not its tick's.
    pub fn lockstep_stamp_ns(&self, k: u64) -> u64 {
        self.clock.stamp_ns(k)
    }

    /// The config this plan was made from.
    #[allow(dead_code, reason = "for callers that change a copy and plan again")]
    pub fn config(&self) -> &ExperimentConfig {
        &self.config
    }

    /// The config back, to change it and plan again.
    #[allow(dead_code, reason = "used by tests; for callers that re-plan a changed config")]
    pub fn into_config(self) -> ExperimentConfig {
        self.config
    }

    /// The swarm name.
    pub fn swarm(&self) -> &SwarmName {
        &self.swarm
    }

    /// Robot i's id.
    ///
    /// # Panics
    /// If `i` is not the index of a robot (`i >= robots.len()`).
    pub fn robot_id(&self, i: usize) -> &RobotId {
        &self.robot_ids[i]
    }

    /// Every robot's id, in `[[robots]]` order.
    pub fn robot_ids(&self) -> &[RobotId] {
        &self.robot_ids
    }

    /// σ(t), resolved from `[topology]`: generators and adjacencies as graphs, times as ticks,
    /// random switching as its graph sequence.
    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// `[network.links]` resolved: the medium between robots; None = a perfect one (every
    /// message arrives, at once).
    pub fn link_plan(&self) -> Option<&links::LinkPlan> {
        self.links.as_ref()
    }

    /// The lab's router faults: `[[netlab.faults]]` and `[[faults]] kind = "restart_router"`,
    /// by time.
    pub fn router_faults(&self) -> Vec<netlab::FaultSpec> {
        let mut all = self.netlab.as_ref().map(|l| l.faults.clone()).unwrap_or_default();
        let tick_s = self.tick_s();
        for f in &self.faults.faults {
            if let faults::Cut::RestartRouter(router) = &f.cut {
                let (at_s, end_s) = f.window_s(tick_s);
                all.push(netlab::FaultSpec { at_s, router: router.clone(), down_s: end_s - at_s });
            }
        }
        all.sort_by(|a, b| a.at_s.total_cmp(&b.at_s));
        all
    }

    /// `[[faults]]` resolved: the partitions and isolations, by tick.
    pub fn fault_plan(&self) -> &faults::FaultPlan {
        &self.faults
    }

    /// The built-in agent processes of a run: the indices of the robots whose agent is built
    /// in, in `[[robots]]` order, `[agent] robots_per_process` to a process (the last one may
    /// host fewer). A robot whose agent is another program is in none.
    pub fn agent_processes(&self) -> Vec<Vec<usize>> {
        let per = self.agent.robots_per_process.max(1);
        let builtin: Vec<usize> =
            (0..self.robots.len()).filter(|&i| self.robots[i].agent.is_builtin()).collect();
        builtin.chunks(per).map(<[usize]>::to_vec).collect()
    }

    /// The robots whose agent is not built in, with the program each one's is.
    pub fn outside_agents(&self) -> impl Iterator<Item = (usize, &robots::AgentProgram)> {
        self.robots
            .iter()
            .enumerate()
            .filter(|(_, r)| !r.agent.is_builtin())
            .map(|(i, r)| (i, &r.agent))
    }

    /// Robots j that are robot i's neighbours (a_ij > 0) at some tick of the run.
    pub fn ever_neighbours(&self, i: usize) -> Vec<usize> {
        let n = self.robots.len();
        let segments = self.schedule.segments();
        (0..n).filter(|&j| segments.iter().any(|s| s.graph.weight(i, j) > 0.0)).collect()
    }
}

impl std::ops::Deref for Experiment {
    type Target = ExperimentConfig;

    fn deref(&self) -> &ExperimentConfig {
        &self.config
    }
}
