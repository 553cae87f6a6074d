//! What each process of a run counts, as types: the `*.stats.json` files the simulator, the
//! attacker and the agents write at exit ([`SimStats`], [`AttackerStats`], [`AgentStats`]), and
//! the launcher's block that lands in `summary.json` under `run` ([`RunStats`]).
//!
//! The writers fill these structs and the readers (`report`, `reproduce`, `compare-attacks`)
//! deserialize them, so a key is spelled once, here. The JSON keys and nesting are those the
//! processes wrote as `serde_json::json!` maps before, so earlier runs still read. Every stats
//! struct takes a missing key as its default (`#[serde(default)]`): keys were added over the
//! project's history, and a run written before one was added must still read; a key of the
//! wrong type, or a file that is not JSON, is still an error.
//!
//! The Tello driver's, state listener's and video receiver's counters are kept as JSON
//! ([`TelloStats`]): their types live in the agent crate and only serialize; nothing here reads
//! them back.

mod drops;
mod fleet;
mod links;
mod monitors;

pub use drops::{DropCounts, DropReason};
pub use fleet::{FleetStats, ImageAttackStatus, percentiles};
pub use links::{Gap, LinkStats, MediumCounts, MediumStats};
pub use monitors::{MonitorRecord, MonitorStats};

use crate::outcome::{Failure, Outcome};
use crate::role::{self, ATTACKER, SIM};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::collections::BTreeMap;

/// The median and 99th percentile of a per-event cost or latency.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    /// Median.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// How many samples (written by the agents only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples: Option<usize>,
}

impl Percentiles {
    /// p50 and p99 of `samples` (sorted in place); `None` without one.
    pub fn of(samples: &mut [f64]) -> Option<Self> {
        percentiles(samples).map(|(p50, p99)| Self { p50, p99, samples: None })
    }
}

/// `agent-<robot>.stats.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AgentStats {
    /// The robot.
    pub robot: String,
    /// Ticks run.
    pub ticks: u64,
    /// Inputs dropped, by reason.
    pub dropped: DropCounts,
    /// All of `dropped` together.
    pub dropped_total: u64,
    /// Boxes the estimator did not use, by reason, over the run (a box of a frame that was
    /// used: the frame-level drops are in `dropped`).
    pub boxes_rejected: advswarm_agent::rejection::Rejections,
    /// Neighbour-ticks left out as slow or gone (`links.slow + links.gone`).
    pub neighbours_stale: u64,
    /// With `[coordination] resilient`: W-MSR's trimming and its guarantee per graph.
    pub resilient: Option<ResilientStats>,
    /// What the communication links did.
    pub links: LinkStats,
    /// Ticks run without a single detection box.
    pub ticks_without_detections: u64,
    /// Lockstep under `[agent] overload_s_per_box`: ticks the loop spent finishing an earlier
    /// frame (estimate and command held; `busy` in the log).
    pub busy_ticks: u64,
    /// Realtime: age of the neighbours' states on arrival, µs (`samples` set); `null` without
    /// one.
    pub neighbour_latency_us: Option<Percentiles>,
    /// Peak resident memory of the process, MiB (`null` where unknown).
    pub peak_rss_mib: Option<f64>,
    /// With `[tello]`: the link to the drone; `null` without.
    pub tello: Option<TelloStats>,
    /// Why the agent landed its drone before the run's end, if it did.
    pub landed_because: Option<String>,
    /// With the detector: the perception stage's counters; `null` with the oracle.
    pub perception: Option<DetectorStats>,
    /// The attack monitors' alarms (`null` in a run from before them).
    #[serde(default)]
    pub monitors: Option<MonitorStats>,
    /// Realtime: each time the process stood still (stopped, or its host stalled) for over a
    /// second, and what it dropped of the queue it found on waking.
    pub stood_still: Vec<StoodStill>,
}

/// Realtime: one time an agent stood still (its own loop overslept by more than a second: a
/// SIGSTOP, a stalled host). On waking it refuses the inputs queued meanwhile (`backlog` in
/// `dropped`) and goes on at the tick its clock has reached.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct StoodStill {
    /// The schedule's next tick when it stopped.
    pub at_tick: u64,
    /// How long it stood still beyond its planned wake, s.
    pub for_s: f64,
    /// The tick its clock had reached on waking: inputs of earlier ticks were refused.
    pub resumed_at_tick: u64,
}

/// An agent's detector stage (`agent-<robot>.stats.json` → `perception`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DetectorStats {
    /// Frames run through the model.
    pub frames: u64,
    /// Frames not run, by reason.
    pub rejected: BTreeMap<String, u64>,
    /// Boxes returned, all classes.
    pub boxes: u64,
    /// Boxes returned per class id.
    pub boxes_by_class: BTreeMap<u16, u64>,
    /// Frames with at least one box of each class id.
    pub frames_with_class: BTreeMap<u16, u64>,
    /// Median time of one detect call, µs; `null` without a frame.
    pub median_detect_us: Option<u32>,
}

/// An agent's Tello link (`agent-<robot>.stats.json` → `tello`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TelloStats {
    /// The drone's address.
    pub drone: String,
    /// The driver's counters (the agent crate's `DriverStats`, as JSON).
    pub driver: serde_json::Value,
    /// The state listener's counters (`ListenerStats`, as JSON).
    pub state: serde_json::Value,
    /// The video receiver's counters (`VideoStats`, as JSON); `null` without video.
    pub video: Option<serde_json::Value>,
    /// Warnings and landing reasons, in order.
    pub events: Vec<String>,
    /// Whether the drone was landed at exit.
    pub landed: bool,
    /// Camera frames published on `<robot>/camera`, each stamped with the run clock's tick.
    pub camera_frames: u64,
    /// Decoded frames left out: before the first clock tick, or a second frame in one tick.
    pub camera_frames_unticked: u64,
    /// Glass to rc: from the arrival of a frame's last video datagram to its tick's rc handed
    /// to the driver (decode, publish, detect, estimate, control), µs; the driver then sends the
    /// newest rc at most `rc_hz` times a second.
    pub frame_to_rc_us: Option<Percentiles>,
    /// When `takeoff` was sent, UNIX ns (none: the drone never took off). The team's spread
    /// of these is how synchronised its takeoff was.
    pub took_off_unix_ns: Option<u64>,
    /// The drone's preflight checks, in order.
    pub preflight: Vec<advswarm_protocol::PreflightCheck>,
}

/// With `[coordination] resilient`: what W-MSR did and whether its guarantee held.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ResilientStats {
    /// W-MSR's f.
    pub f: usize,
    /// Ticks on which at least one neighbour value was trimmed.
    pub ticks_trimmed: u64,
    /// Values trimmed over the run, x and y together.
    pub values_trimmed: u64,
    /// Per graph of the configured σ(t): whether it is (f+1, f+1)-robust, the condition for
    /// W-MSR's guarantee (agent::coordination::robustness).
    pub graphs: Vec<GraphGuarantee>,
}

/// Whether W-MSR's guarantee holds on a graph: it is (f+1, f+1)-robust, it is not, or it has
/// more robots than the exhaustive check takes (`"holds"`, `"fails"`, `"unchecked"` in JSON).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Guarantee {
    /// The graph is (f+1, f+1)-robust.
    Holds,
    /// It is not ([`GraphGuarantee::witness`] says why).
    Fails,
    /// Not checked: too many robots for the exhaustive check.
    #[default]
    Unchecked,
}

/// One graph of σ(t) and W-MSR's guarantee on it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GraphGuarantee {
    /// The graph's first tick.
    pub from_tick: u64,
    /// Whether the graph is (f+1, f+1)-robust.
    pub robust: Guarantee,
    /// For `"fails"`: the two sets of robots that violate (f+1, f+1)-robustness.
    pub witness: Option<[Vec<String>; 2]>,
}

impl ResilientStats {
    /// Before the run: f, and the guarantee on every graph of `exp`'s σ(t).
    pub fn plan(exp: &crate::Experiment, f: usize) -> Self {
        use advswarm_agent::coordination::Robustness;
        let name = |ids: &[usize]| ids.iter().map(|&i| exp.robots[i].name.clone()).collect();
        let graphs = exp
            .schedule()
            .segments()
            .iter()
            .map(|seg| {
                let g = &seg.graph;
                let verdict = advswarm_agent::coordination::robustness(
                    g.len(),
                    |i, j| g.weight(i, j),
                    f + 1,
                    f + 1,
                );
                let (robust, witness) = match verdict {
                    Robustness::Holds => (Guarantee::Holds, None),
                    Robustness::Fails { s1, s2 } => {
                        (Guarantee::Fails, Some([name(&s1), name(&s2)]))
                    }
                    Robustness::Unchecked { .. } => (Guarantee::Unchecked, None),
                };
                GraphGuarantee { from_tick: seg.from_tick, robust, witness }
            })
            .collect();
        Self { f, graphs, ..Self::default() }
    }

    /// One tick's trimming (values trimmed on x and y).
    pub fn tick(&mut self, trimmed: [usize; 2]) {
        let n = (trimmed[0] + trimmed[1]) as u64;
        if n > 0 {
            self.ticks_trimmed += 1;
            self.values_trimmed += n;
        }
    }
}

/// `sim.stats.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimStats {
    /// Commands dropped, by reason.
    pub dropped: DropCounts,
    /// Lockstep: ticks sent again because a command was late.
    pub resends: u64,
    /// Wall time of the tick loop, s.
    pub loop_s: f64,
    /// Ticks over `loop_s` (0 when the loop did not run).
    pub ticks_per_s: f64,
    /// Realtime: how late the ticks went out, µs; `null` in lockstep.
    pub tick_lateness_us: Option<Percentiles>,
    /// Realtime: ticks so late that the schedule was re-anchored.
    pub late_ticks_reanchored: u64,
    /// The perception the run used, `detector` or `oracle`.
    pub perception: String,
    /// Time the tick loop spent in the cameras, s: rendering the frames (and, in lockstep, where
    /// each render thread publishes its frame as soon as it is painted, handing them to Zenoh).
    pub render_s: f64,
    /// With `[tello] virtual = true`: the virtual fleet; `null` without.
    pub virtual_tellos: Option<VirtualTelloStats>,
    /// Peak resident memory of the process, MiB (`null` where unknown).
    pub peak_rss_mib: Option<f64>,
}

/// The simulator's virtual Tellos (`sim.stats.json` → `virtual_tellos`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct VirtualTelloStats {
    /// The fleet's SDK counters.
    pub stats: FleetStats,
    /// Each drone's UDP address.
    pub addresses: Vec<String>,
    /// Whether every drone was on the ground at exit.
    pub grounded_at_exit: bool,
    /// Each drone's flight phase at exit (its `Debug` form).
    pub phases_at_exit: Vec<String>,
    /// Each drone's battery at exit, %.
    pub battery_at_exit: Vec<f64>,
    /// Per drone: its video encoder's counters; `null` for a drone without video.
    pub video: Vec<Option<VideoOutCounts>>,
}

/// One virtual Tello's video encoder.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct VideoOutCounts {
    /// Frames encoded.
    pub frames: u64,
    /// Frames dropped (encoder busy).
    pub dropped: u64,
    /// Datagrams sent.
    pub datagrams: u64,
    /// Send or encode errors.
    pub errors: u64,
}

/// `attacker.stats.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AttackerStats {
    /// Inputs dropped, by reason.
    pub dropped: DropCounts,
    /// Detections messages tampered with.
    pub messages: u64,
    /// Decode → tamper → encode → publish of one detections message, µs; `null` without one.
    pub per_message_us: Option<Percentiles>,
    /// Peak resident memory of the process, MiB (`null` where unknown).
    pub peak_rss_mib: Option<f64>,
    /// With image models: the camera path; absent without (not `null`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub camera: Option<AttackerCameraStats>,
}

/// The attacker's camera path (`attacker.stats.json` → `camera`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AttackerCameraStats {
    /// Frames answered (resends excluded), by `ImageAttackRow::status`.
    pub frames: BTreeMap<ImageAttackStatus, u64>,
    /// Rejected images, by reason kind.
    pub rejected: BTreeMap<String, u64>,
    /// Frames where occlusion or paste found no target.
    pub no_target: u64,
    /// Decode → attack → encode → publish of one frame, µs; `null` without one.
    pub per_frame_us: Option<Percentiles>,
}

/// `summary.json` → `run`: the launcher's statistics of the run. `advswarm run` writes every
/// field; `advswarm report` (processes started by hand) only `outcome` and `stats`, the others
/// are absent there, not `null`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RunStats {
    /// The run's nonce, carried in every message header of the run (absent: `advswarm
    /// report`, or a launcher before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub run_id: Option<u64>,
    /// Wall time of the whole run, s.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wall_s: Option<f64>,
    /// How the run ended, one line: "completed", "failed: agent-r2 died of SIGKILL at tick
    /// 252", "interrupted by SIGTERM", or how the processes were started.
    pub outcome: Outcome,
    /// Every process that did not do its part, in the order found (the outcome names the
    /// first); absent when none.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub failures: Vec<Failure>,
    /// Every process the launcher started, with its exit status.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub processes: Option<Vec<ProcessStatus>>,
    /// The processes' stats files.
    pub stats: ProcessStats,
    /// `Some(None)`: written as `null`, a run without `[netlab]`; `None`: absent (`advswarm
    /// report`). Two levels because both forms exist in the files.
    #[serde(skip_serializing_if = "Option::is_none", deserialize_with = "present")]
    pub netlab: Option<Option<NetlabStats>>,
}

/// `bus-<robot>.stats.json`: what the launcher saw of the messages of a robot whose agent is
/// another program, judged by the agent contract (docs/wire.md, "Writing an agent").
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ContractStats {
    /// The robot.
    pub robot: String,
    /// Ticks logged: a state and then a command of the same tick.
    pub ticks: u64,
    /// Messages refused as every receiver refuses them, by reason (another run, another
    /// schema, a header naming another robot than the key, bytes that are no such message).
    pub refused: DropCounts,
    /// Breaches of the contract by what was heard: a command with no state of its tick before
    /// it, a state or command of a tick already logged that differs from the first, a
    /// non-finite estimate, a covariance that is not finite, symmetric and with a non-negative
    /// diagonal, a lockstep stamp that is not its tick's.
    pub breaches: BTreeMap<String, u64>,
}

impl ContractStats {
    /// All breaches together.
    pub fn breaches_total(&self) -> u64 {
        self.breaches.values().sum()
    }
}

/// `run.json`: who the run is, for a process or tool that joins it from outside (its messages
/// must carry `run_id` to be heard).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RunIdentity {
    /// The nonce in every header of the run.
    pub run_id: u64,
    /// The run's seed.
    pub seed: u64,
    /// What an agent that the launcher does not build in needs to take its robot's place
    /// (`[[robots]] agent`); absent when every agent is built in.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub join: Option<JoinInfo>,
}

/// `run.json` → `join`: the run as an agent of another program sees it (docs/wire.md,
/// "Writing an agent").
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JoinInfo {
    /// The `<swarm>` key segment.
    pub swarm: String,
    /// The router endpoints to connect to (client mode, scouting off).
    pub connect: Vec<String>,
    /// `lockstep` or `realtime`.
    pub clock: String,
    /// The tick length T_s (lockstep `dt_s`, realtime 1 / `rate_hz`), s.
    pub tick_s: f64,
    /// The run's ticks (the stop clock's tick).
    pub ticks: u64,
    /// The run's copy of the experiment file.
    pub config: String,
    /// The run's output directory.
    pub out: String,
    /// The bus: `none`, `usrpwd` or `tls`.
    pub security: String,
    /// Every robot whose agent is another program.
    pub agents: Vec<JoinAgent>,
}

/// One robot of [`JoinInfo::agents`].
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JoinAgent {
    /// The robot.
    pub robot: String,
    /// `external`, or the command the launcher started.
    pub program: String,
    /// Its liveliness token, `advswarm/<swarm>/<robot>/alive/<run>`, which it declares once it can
    /// hear tick 0.
    pub token: String,
    /// On a secure bus: its role's credentials directory (`agent-<robot>/`, with a whole Zenoh
    /// configuration per mode); absent on an open bus.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub credentials: Option<String>,
    /// The arguments a built-in agent of this robot gets (`--robot R --config …`).
    pub args: Vec<String>,
}

/// A field that is there is `Some`, even when it is `null` (serde alone reads `null` as `None`);
/// with `#[serde(default)]` an absent one stays `None`.
fn present<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<Option<T>, D::Error> {
    T::deserialize(d).map(Some)
}

/// One child process of the launcher (`processes.json`, `summary.json` → `run.processes`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ProcessStatus {
    /// Its name: `sim`, `attacker`, `agent-<robot>`, `router-<name>`, `proxy-<name>`.
    pub process: String,
    /// Its pid.
    pub pid: u32,
    /// Its exit status as text; `null` while it runs.
    pub exit: Option<String>,
    /// Whether it exited successfully; `null` while it runs.
    pub success: Option<bool>,
}

/// The network lab of a run (`summary.json` → `run.netlab`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct NetlabStats {
    /// The lab's namespaces, links and routers (`netlab::Lab::describe`).
    pub lab: serde_json::Value,
    /// Link changes and faults, in order.
    pub events: Vec<serde_json::Value>,
    /// The lab's routers and proxies, with their exit status.
    pub processes: Vec<ProcessStatus>,
    /// What the teardown could not remove; `null` when it removed everything.
    pub teardown_error: Option<String>,
}

/// The stats files of a run's processes (`summary.json` → `run.stats`): in JSON a map keyed by
/// process name (`sim`, `attacker`, `agent-<robot>`), as the files' stems; a process that
/// wrote no file has no key.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(try_from = "BTreeMap<String, serde_json::Value>")]
pub struct ProcessStats {
    /// `sim.stats.json`.
    pub sim: Option<SimStats>,
    /// `attacker.stats.json`.
    pub attacker: Option<AttackerStats>,
    /// `agent-<robot>.stats.json`, by robot name.
    pub agents: BTreeMap<String, AgentStats>,
}

impl Serialize for ProcessStats {
    /// In the order the files sort in a directory listing (how the map was built before).
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(None)?;
        for (robot, a) in &self.agents {
            map.serialize_entry(&role::agent_process(robot), a)?;
        }
        if let Some(a) = &self.attacker {
            map.serialize_entry(ATTACKER, a)?;
        }
        if let Some(sim) = &self.sim {
            map.serialize_entry(SIM, sim)?;
        }
        map.end()
    }
}

impl TryFrom<BTreeMap<String, serde_json::Value>> for ProcessStats {
    type Error = String;

    fn try_from(map: BTreeMap<String, serde_json::Value>) -> Result<Self, String> {
        fn parse<T: serde::de::DeserializeOwned>(
            name: &str,
            v: serde_json::Value,
        ) -> Result<T, String> {
            serde_json::from_value(v).map_err(|e| format!("stats of {name}: {e}"))
        }
        let mut out = ProcessStats::default();
        for (name, value) in map {
            if name == SIM {
                out.sim = Some(parse(&name, value)?);
            } else if name == ATTACKER {
                out.attacker = Some(parse(&name, value)?);
            } else if let Some(robot) = role::agent_robot(&name) {
                out.agents.insert(robot.to_owned(), parse(&name, value)?);
            } else {
                return Err(format!("stats of an unknown process {name:?}"));
            }
        }
        Ok(out)
    }
}

/// `coordinator.stats.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CoordinatorStats {
    /// UNIX time of tick 0 (t = 0 on the run's clock), ns.
    pub start_unix_ns: u64,
    /// Ticks published (the stop not counted).
    pub ticks: u64,
    /// How late each tick went out, µs.
    pub tick_lateness_us: Option<Percentiles>,
    /// Why the run ended: "ticks" (all of them), "signal", `"agent lost: <robot>"`, or
    /// "preflight failed: …" / "preflight only" (nobody took off).
    pub ended_by: String,
    /// Whether the word on `takeoff` was go.
    pub took_off: bool,
    /// Agents lost mid-flight while the others flew on (`on_agent_lost = "fly_on"`), in order.
    pub lost: Vec<String>,
}

#[cfg(test)]
mod tests;
