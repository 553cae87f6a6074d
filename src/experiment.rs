//! The experiment configuration: one TOML file read by the launcher, the simulator and every
//! agent, so that all processes of a run agree on robots, topology, clock and parameters.
//! Every section and field is documented in configs/paper/exp01.toml; unknown fields are errors.

use crate::topology::{Generator, Graph, Schedule, Segment};
use advswarm_agent::coordination::{
    AltitudePidConfig, ConsensusGains, ReferenceVelocity, TelloRcConfig, TiltSaturation,
};
use advswarm_agent::estimator::EstimatorConfig;
use advswarm_attacker::AttackConfig;
use advswarm_protocol::{RobotId, SwarmName, Topic};
use advswarm_sim::WorldConfig;
use anyhow::{Context, bail, ensure};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// How time advances (DESIGN.md, "Clock modes").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ClockKind {
    /// Every stage processes tick k exactly once; bit-identical for a seed.
    Lockstep,
    /// Wall clock at `rate_hz`, latest-value semantics.
    Realtime,
}

impl ClockKind {
    /// The name used in configs and reports.
    pub fn as_str(self) -> &'static str {
        match self {
            ClockKind::Lockstep => "lockstep",
            ClockKind::Realtime => "realtime",
        }
    }
}

/// `[experiment]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentSection {
    /// Short name, used for the output directory and the report title.
    pub name: String,
    /// One line saying what the experiment is.
    #[serde(default)]
    pub description: String,
    /// Zenoh key prefix segment: `advswarm/<swarm>/…`.
    #[serde(default = "default_swarm")]
    pub swarm: String,
    /// Number of ticks K.
    pub ticks: u64,
    /// Seed of every random draw of the run (world noise, later the attacker).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// `lockstep` or `realtime`.
    #[serde(default = "default_clock")]
    pub clock: ClockKind,
    /// Lockstep tick length T_s, s (the paper's loop averaged 35 ms).
    #[serde(default = "default_dt")]
    pub dt_s: f64,
    /// Realtime tick rate, Hz.
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Formation RMS only over t ≥ this, s (the paper: 10 s).
    #[serde(default = "default_rms_from")]
    pub rms_from_s: f64,
}

fn default_swarm() -> String {
    "lab".into()
}
fn default_seed() -> u64 {
    1
}
fn default_clock() -> ClockKind {
    ClockKind::Lockstep
}
fn default_dt() -> f64 {
    0.035
}
fn default_rate() -> f64 {
    50.0
}
fn default_rms_from() -> f64 {
    10.0
}

/// One `[[robots]]` entry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSection {
    /// Robot name (a key segment: letters, digits, `-`, `_`).
    pub name: String,
    /// Initial position, robot minus landmark, world W, m.
    pub position: [f64; 3],
    /// Initial yaw, rad.
    #[serde(default)]
    pub yaw: f64,
    /// Formation offset p*_i, world x-y, m.
    pub offset: [f64; 2],
    /// With `[tello] virtual = false`: the drone's address, HOST[:PORT] (port 8889 when left
    /// out), e.g. "192.168.10.11" on an access point (docs/hardware.md).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tello: Option<String>,
}

/// `[topology]`: the communication graph a_ij^σ(t) — one graph from tick 0 (`adjacency` or a
/// `generator`; neither = complete), then either a `schedule` of switches or `random` switching.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopologySection {
    /// Adjacency from tick 0 (row i gives a_ij; the diagonal is ignored).
    #[serde(default)]
    pub adjacency: Vec<Vec<f64>>,
    /// A generated graph from tick 0 instead of `adjacency`.
    #[serde(default)]
    pub generator: Option<Generator>,
    /// The star generator's centre (robot index).
    #[serde(default)]
    pub hub: usize,
    /// Edge weight of generated graphs.
    #[serde(default = "default_weight")]
    pub weight: f64,
    /// Switches σ(t): from `from_tick` (or `from_s`) on, the entry's graph applies (sorted).
    #[serde(default)]
    pub schedule: Vec<TopologySwitch>,
    /// Random connected switching instead of a schedule.
    #[serde(default)]
    pub random: Option<RandomSwitching>,
}

fn default_weight() -> f64 {
    1.0
}

/// One entry of the topology schedule σ(t).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopologySwitch {
    /// First tick at which this graph holds.
    #[serde(default)]
    pub from_tick: Option<u64>,
    /// First time at which this graph holds, s (rounded to the nearest tick; exclusive with
    /// `from_tick`).
    #[serde(default)]
    pub from_s: Option<f64>,
    /// Adjacency, as in `[topology].adjacency`.
    #[serde(default)]
    pub adjacency: Vec<Vec<f64>>,
    /// A generated graph instead of `adjacency`.
    #[serde(default)]
    pub generator: Option<Generator>,
    /// The star generator's centre (robot index).
    #[serde(default)]
    pub hub: usize,
    /// Edge weight of generated graphs.
    #[serde(default = "default_weight")]
    pub weight: f64,
}

/// `[topology.random]`: a fresh random connected graph (a random spanning tree plus each other
/// pair with `edge_probability`) every dwell, from its own seed so that the graph sequence stays
/// the same when the run's seed changes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomSwitching {
    /// Ticks each graph holds.
    #[serde(default)]
    pub dwell_ticks: Option<u64>,
    /// Seconds each graph holds (exclusive with `dwell_ticks`).
    #[serde(default)]
    pub dwell_s: Option<f64>,
    /// Probability of each edge beyond the spanning tree.
    #[serde(default)]
    pub edge_probability: f64,
    /// Edge weight.
    #[serde(default = "default_weight")]
    pub weight: f64,
    /// Seed of the graph sequence.
    #[serde(default = "default_seed")]
    pub seed: u64,
}

/// `[network]`: how each process reaches the others over Zenoh.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NetworkSection {
    /// Endpoint the launcher listens on as the Zenoh router; port 0 = a free port.
    pub listen: String,
    /// Endpoints the sim and agents connect to; empty = the launcher's listen endpoint.
    pub connect: Vec<String>,
    /// Zenoh mode of the sim, agent and attacker processes: `client` (every message through the
    /// launcher's router) or `peer` (direct links between processes, found by gossip through the
    /// router: one hop instead of two).
    pub mode: String,
    /// A Zenoh JSON5 configuration file (Zenoh's own format) for the sim, agent and attacker
    /// sessions, used instead of the settings above (`connect` and `mode` still override it when
    /// given); a relative path is relative to the working directory.
    pub zenoh_config: Option<String>,
    /// Zenoh link lease, ms: how soon a silently lost link (and with it a neighbour's liveliness
    /// token) is noticed. Zenoh's default is 10 000.
    pub lease_ms: Option<u64>,
    /// The robots' communication network, when it is not the one above: the agents publish
    /// and receive `state` and liveliness there, while sensor data, commands and the clock stay
    /// on the main session (they stand in for a robot's onboard links).
    pub comm: Option<CommSection>,
}

impl Default for NetworkSection {
    fn default() -> Self {
        Self {
            listen: "tcp/127.0.0.1:0".into(),
            connect: Vec::new(),
            mode: "client".into(),
            zenoh_config: None,
            lease_ms: None,
            comm: None,
        }
    }
}

/// `[network.comm]`: the agents' second Zenoh session, for robot-to-robot traffic.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommSection {
    /// `client` or `peer` (default client).
    pub mode: Option<String>,
    /// Endpoints (a router of the communication network).
    pub connect: Vec<String>,
    /// Endpoints to listen on (peer mode).
    pub listen: Vec<String>,
    /// A Zenoh JSON5 configuration file for this session instead of the settings above.
    pub zenoh_config: Option<String>,
}

/// `[agent]`: the agent node's runtime parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentSection {
    /// Topic the agent reads its boxes from: `detections` (the simulator's or its own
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
}

impl Default for AgentSection {
    fn default() -> Self {
        Self {
            detections_topic: Topic::Detections,
            neighbour_timeout_s: 0.2,
            stall_timeout_s: 20.0,
            hold_until_fix: true,
            detections_grace_s: 0.015,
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

/// `[coordination]`: eq. ctrl_pr and the command path.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoordinationSection {
    /// α, γ of eq. ctrl_pr.
    pub gains: ConsensusGains,
    /// v_ref profile.
    pub reference: ReferenceVelocity,
    /// Tilt limit.
    pub saturation: TiltSaturation,
    /// Tilt → Tello rc percent.
    pub rc: TelloRcConfig,
    /// Altitude loop.
    pub altitude: AltitudePidConfig,
}

/// The whole experiment file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Experiment {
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
    /// `[world]`: the simulator.
    #[serde(default)]
    pub world: WorldConfig,
    /// `[perception]`: rendered frames + the ONNX detector (default) or the oracle's boxes.
    #[serde(default)]
    pub perception: crate::perception::PerceptionSection,
    /// `[attack]`: the attacker process on the targets' perception; absent = no attacker.
    #[serde(default)]
    pub attack: Option<AttackConfig>,
    /// `[netlab]`: run each robot's agent in its own network namespace, with the lab's routers
    /// and real, impaired links (needs root); absent = every process on this host's loopback.
    #[serde(default)]
    pub netlab: Option<crate::netlab::LabSpec>,
    /// `[tello]`: fly through the Tello SDK over UDP (virtual or real drones) instead of the
    /// simulator's command key; realtime only. Absent = the simulator takes `cmd` over Zenoh.
    #[serde(default)]
    pub tello: Option<crate::tello::TelloSection>,
    /// σ(t) resolved from `[topology]` (filled by [`Experiment::validate`]).
    #[serde(skip)]
    schedule: std::sync::OnceLock<Schedule>,
}

impl Experiment {
    /// Reads and validates an experiment file.
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let exp: Experiment = crate::config::load_toml(path)?;
        exp.validate().with_context(|| format!("invalid experiment {}", path.display()))?;
        Ok(exp)
    }

    /// Checks what serde cannot: names, sizes, rates, the graph.
    pub fn validate(&self) -> anyhow::Result<()> {
        let e = &self.experiment;
        SwarmName::new(&e.swarm).map_err(|err| anyhow::anyhow!("experiment.swarm: {err}"))?;
        ensure!(e.ticks > 0, "experiment.ticks must be positive");
        ensure!(e.dt_s.is_finite() && e.dt_s > 0.0, "experiment.dt_s must be positive");
        ensure!(e.rate_hz.is_finite() && e.rate_hz > 0.0, "experiment.rate_hz must be positive");
        ensure!(e.rms_from_s.is_finite(), "experiment.rms_from_s must be finite");
        ensure!(!self.robots.is_empty(), "at least one [[robots]] entry is needed");
        for (i, r) in self.robots.iter().enumerate() {
            RobotId::new(&r.name).map_err(|err| anyhow::anyhow!("robots[{i}].name: {err}"))?;
            ensure!(
                r.position.iter().chain(&r.offset).chain([&r.yaw]).all(|v| v.is_finite()),
                "robots[{i}] ({}): non-finite number",
                r.name
            );
            if self.robots[..i].iter().any(|o| o.name == r.name) {
                bail!("robots[{i}]: duplicate name {:?}", r.name);
            }
        }
        self.perception.validate()?;
        let schedule = self.resolve_schedule()?;
        let _ = self.schedule.set(schedule);
        ensure!(
            matches!(self.network.mode.as_str(), "client" | "peer"),
            "network.mode must be \"client\" or \"peer\""
        );
        if let Some(c) = &self.network.comm {
            ensure!(
                c.mode.as_deref().is_none_or(|m| matches!(m, "client" | "peer")),
                "network.comm.mode must be \"client\" or \"peer\""
            );
        }
        if let Some(lab) = &self.netlab {
            lab.validate().context("netlab")?;
            for r in &self.robots {
                ensure!(
                    lab.hosts.iter().any(|h| h.name == r.name),
                    "netlab.hosts: robot {:?} has no host",
                    r.name
                );
            }
            for h in &lab.hosts {
                ensure!(
                    self.robot_index(&h.name).is_some(),
                    "netlab.hosts: no robot named {:?}",
                    h.name
                );
            }
            ensure!(
                self.network.comm.is_none(),
                "with [netlab], leave out [network.comm]: the lab wires it"
            );
        }
        if let Some(t) = &self.tello {
            t.validate()?;
            ensure!(
                e.clock == ClockKind::Realtime,
                "[tello] flies on the wall clock: set experiment.clock = \"realtime\""
            );
            ensure!(self.netlab.is_none(), "[tello] with [netlab] is not supported yet");
            // A virtual Tello's H.264 video is still a stand-in picture, not the renderer's
            // frame: the detector would see no landmark there.
            ensure!(
                !(t.virtual_drones && self.perception.uses_detector()),
                "virtual Tellos send a stand-in video, not rendered frames: set [perception] source = \"oracle\""
            );
            for (i, r) in self.robots.iter().enumerate() {
                match &r.tello {
                    Some(a) => {
                        crate::tello::config::parse_address(a)
                            .with_context(|| format!("robots[{i}].tello"))?;
                    }
                    None => ensure!(
                        t.virtual_drones,
                        "robots[{i}] ({}): a real Tello needs its address, robots[{i}].tello",
                        r.name
                    ),
                }
            }
        }
        if let Some(l) = self.network.lease_ms {
            ensure!(l >= 100, "network.lease_ms must be at least 100");
        }
        ensure!(
            self.agent.neighbour_timeout_s.is_finite() && self.agent.neighbour_timeout_s > 0.0,
            "agent.neighbour_timeout_s must be positive"
        );
        ensure!(
            self.agent.detections_grace_s.is_finite() && self.agent.detections_grace_s > 0.0,
            "agent.detections_grace_s must be positive"
        );
        ensure!(
            self.agent.stall_timeout_s.is_finite() && self.agent.stall_timeout_s > 0.0,
            "agent.stall_timeout_s must be positive"
        );
        self.coordination.gains.validate().context("coordination.gains")?;
        self.coordination.reference.validate().context("coordination.reference")?;
        self.coordination.saturation.validate().context("coordination.saturation")?;
        self.coordination.altitude.validate().context("coordination.altitude")?;
        advswarm_agent::estimator::Estimator::new(&self.estimator)
            .map_err(|err| anyhow::anyhow!("estimator: {err}"))?;
        if let Some(a) = &self.attack {
            for t in &a.targets {
                ensure!(self.robot_index(t).is_some(), "attack.targets: no robot named {t:?}");
            }
            ensure!(
                self.robot_index(crate::node::attacker::ATTACKER_NAME).is_none(),
                "a robot may not be named \"attacker\" when [attack] is configured"
            );
            for (i, _) in a.targets.iter().enumerate() {
                advswarm_attacker::Tamper::new(a, e.ticks, e.seed, i as u64)
                    .map_err(|err| anyhow::anyhow!("{err}"))?;
            }
        }
        Ok(())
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

    /// The camera topic robot i's agent reads: the attacker's output (`camera_attacked`) for a
    /// target of an attack with image models, else the simulator's `camera`.
    pub fn camera_topic(&self, i: usize) -> Topic {
        let image = self.attack.as_ref().is_some_and(|a| a.has_image_models());
        if image && self.attack_targets().contains(&i) { Topic::CameraAttacked } else { Topic::Camera }
    }

    /// Index of a robot by name.
    pub fn robot_index(&self, name: &str) -> Option<usize> {
        self.robots.iter().position(|r| r.name == name)
    }

    /// The length of one tick, s: `dt_s` in lockstep, 1 / `rate_hz` in realtime.
    pub fn tick_s(&self) -> f64 {
        match self.experiment.clock {
            ClockKind::Lockstep => self.experiment.dt_s,
            ClockKind::Realtime => 1.0 / self.experiment.rate_hz,
        }
    }

    /// σ(t), resolved from `[topology]`: generators and adjacencies become graphs, times become
    /// ticks, random switching becomes its graph sequence.
    pub fn resolve_schedule(&self) -> anyhow::Result<Schedule> {
        let n = self.robots.len();
        let graph = |adjacency: &Vec<Vec<f64>>, generator: Option<Generator>, hub, weight| match (
            adjacency.is_empty(),
            generator,
        ) {
            (false, Some(_)) => bail!("give either adjacency or generator, not both"),
            (false, None) => {
                ensure!(adjacency.len() == n, "{} adjacency rows for {n} robots", adjacency.len());
                Graph::from_rows(adjacency)
            }
            (true, Some(g)) => Graph::generate(g, n, hub, weight),
            (true, None) => Ok(Graph::complete(n)),
        };
        let t = &self.topology;
        let tick_s = self.tick_s();
        let to_tick = |s: f64| -> anyhow::Result<u64> {
            ensure!(s.is_finite() && s >= 0.0, "times must be finite and >= 0 ({s})");
            Ok((s / tick_s).round() as u64)
        };
        let first = graph(&t.adjacency, t.generator, t.hub, t.weight).context(
            if t.adjacency.is_empty() { "topology.generator" } else { "topology.adjacency" },
        )?;
        if let Some(r) = &t.random {
            ensure!(t.schedule.is_empty(), "topology: give either schedule or random, not both");
            let dwell = match (r.dwell_ticks, r.dwell_s) {
                (Some(d), None) => d,
                (None, Some(s)) => to_tick(s)?.max(1),
                _ => bail!("topology.random: give exactly one of dwell_ticks and dwell_s"),
            };
            return crate::topology::random_switching(
                n,
                self.experiment.ticks,
                dwell,
                r.edge_probability,
                r.weight,
                r.seed,
            )
            .context("topology.random");
        }
        let mut segments = vec![Segment { from_tick: 0, graph: first }];
        for (s, sw) in t.schedule.iter().enumerate() {
            let from_tick = match (sw.from_tick, sw.from_s) {
                (Some(k), None) => k,
                (None, Some(s)) => to_tick(s)?,
                _ => bail!("topology.schedule[{s}]: give exactly one of from_tick and from_s"),
            };
            let graph = graph(&sw.adjacency, sw.generator, sw.hub, sw.weight)
                .with_context(|| format!("topology.schedule[{s}]"))?;
            if from_tick == 0 {
                segments[0].graph = graph; // an entry at tick 0 replaces the initial graph
            } else {
                segments.push(Segment { from_tick, graph });
            }
        }
        Schedule::new(segments).context("topology.schedule (must be sorted by time)")
    }

    /// σ(t) (resolved by [`Experiment::validate`]; the complete graph if it never ran).
    pub fn schedule(&self) -> &Schedule {
        self.schedule.get_or_init(|| {
            self.resolve_schedule()
                .unwrap_or_else(|_| Schedule::constant(Graph::complete(self.robots.len())))
        })
    }

    /// Robots j that are robot i's neighbours (a_ij > 0) at some tick of the run.
    pub fn ever_neighbours(&self, i: usize) -> Vec<usize> {
        let n = self.robots.len();
        let segments = self.schedule().segments();
        (0..n).filter(|&j| segments.iter().any(|s| s.graph.weight(i, j) > 0.0)).collect()
    }

    /// The swarm name (validated).
    pub fn swarm(&self) -> anyhow::Result<SwarmName> {
        SwarmName::new(&self.experiment.swarm).map_err(|e| anyhow::anyhow!("{e}"))
    }

    /// A robot's id (validated).
    pub fn robot_id(&self, i: usize) -> anyhow::Result<RobotId> {
        let r = self.robots.get(i).context("robot index out of range")?;
        RobotId::new(&r.name).map_err(|e| anyhow::anyhow!("{e}"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every experiment file we ship loads and validates, and its σ(t) resolves.
    #[test]
    fn every_shipped_experiment_loads() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
        let mut n = 0;
        for dir in ["paper", "scenarios", "bench"] {
            for entry in std::fs::read_dir(root.join(dir)).expect("configs dir") {
                let path = entry.expect("entry").path();
                if path.extension().is_some_and(|e| e == "toml") {
                    let exp = Experiment::load(&path).unwrap_or_else(|e| panic!("{e:#}"));
                    assert!(!exp.schedule().segments().is_empty(), "{}", path.display());
                    n += 1;
                }
            }
        }
        assert!(n >= 16 + 4 + 6, "{n} files");
    }

    #[test]
    fn switch_times_become_ticks_of_the_clock_mode() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("configs/scenarios/five-drone-switching.toml");
        let mut exp = Experiment::load(&path).expect("loads");
        // Lockstep T_s = 0.035 s: 8 s is tick 229 (228.57 rounded).
        let ticks: Vec<u64> =
            exp.resolve_schedule().unwrap().segments().iter().map(|s| s.from_tick).collect();
        assert_eq!(ticks, vec![0, 229, 457, 686, 914]);
        // Realtime at 50 Hz: 8 s is tick 400.
        exp.experiment.clock = ClockKind::Realtime;
        let ticks: Vec<u64> =
            exp.resolve_schedule().unwrap().segments().iter().map(|s| s.from_tick).collect();
        assert_eq!(ticks, vec![0, 400, 800, 1200, 1600]);
    }
}
