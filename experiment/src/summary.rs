//! `summary.json`: what a run came to, as types (computed by the report, read by every tool).
//!
//! Conventions: every float in a [`Summary`] is finite; a statistic over no sample, or over
//! samples that are all invalid, is `None` (JSON `null`), never NaN.

use crate::stats::RunStats;
use advswarm_agent::metrics::FormationSummary;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The whole `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Experiment name, e.g. "exp01".
    pub experiment: String,
    /// One-line description from the config.
    pub description: String,
    /// Path of the config file.
    pub config: String,
    /// Seed of the run.
    pub seed: u64,
    /// Clock mode, "lockstep" or "realtime".
    pub clock: String,
    /// The bus's `[security] mode`: "usrpwd", "tls", or "none" for an open bus (empty in a
    /// summary from before it was recorded).
    #[serde(default)]
    pub bus: String,
    /// Robot names in config order; the first is the reference ("robot 1") of the pair metrics.
    pub robots: Vec<String>,
    /// Largest tick of any (kept) row + 1; 0 when there is no row.
    pub ticks: u64,
    /// Largest finite t of any (kept) row, s; `null` when there is none.
    pub duration_s: Option<f64>,
    /// The t ≥ threshold of every RMS metric, s (a non-finite input is written as 0).
    pub rms_from_s: f64,
    /// What was skipped while reading the rows.
    pub data: DataQuality,
    /// Whether the numbers come from less than the whole run: some tick of the experiment is
    /// missing from an agent's log or the truth (`missing` says which), or the run failed or
    /// was interrupted. Every metric is still computed from the rows that exist.
    #[serde(default)]
    pub partial: bool,
    /// Per robot and log, the ticks of the experiment that are missing; empty when the run's
    /// length is unknown (a summary of rows alone) or nothing is missing.
    #[serde(default)]
    pub missing: Vec<MissingTicks>,
    /// One entry per robot, in config order.
    pub per_robot: Vec<RobotSummary>,
    /// Formation metrics: each robot against the reference, and the team's consensus error.
    pub formation: FormationReport,
    /// The communication graph σ(t) and whether the agents followed it; null without one.
    #[serde(default)]
    pub topology: Option<TopologySummary>,
    /// The launcher's run statistics, copied unchanged.
    pub run: RunStats,
}

/// Rows and values that did not enter the metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DataQuality {
    /// Rows given to the report, all robots together.
    pub rows: usize,
    /// Rows whose robot is not in the config's robot list (ignored).
    pub unknown_robot_rows: usize,
    /// Rows repeating a (robot, tick) already seen; the first row of a (robot, tick) is kept.
    pub duplicate_rows: usize,
    /// Non-finite (NaN or infinite) numbers in the kept rows, all robots and columns together;
    /// each is left out of the statistics it would have entered.
    pub non_finite_values: usize,
}

/// One robot's numbers (Tables I–III columns and diagnostics).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotSummary {
    /// Robot name.
    pub name: String,
    /// Formation offset p*_i, world x-y, m; `null` if the config gave a non-finite one.
    pub offset_m: Option<[f64; 2]>,
    /// Which ticks its log holds.
    #[serde(flatten)]
    pub log: LogCoverage,
    /// What its boxes gave the filter.
    #[serde(flatten)]
    pub measurements: Measurements,
    /// P_k over the run (the paper's Table columns) and its health.
    #[serde(flatten)]
    pub covariance: CovarianceReport,
    /// Observability ratio Tr(W_AD)/Tr(W_SD) (eq. obs_quality).
    #[serde(flatten)]
    pub observability: ObservabilityReport,
    /// The agent's computation time per tick.
    #[serde(flatten)]
    pub timing: TimingReport,
    /// Neighbours that the topology gave but whose data was missing or too old, all ticks.
    pub neighbours_stale_total: u64,
    /// Error of the position estimate against ground truth, t ≥ `rms_from_s`.
    pub position_error: PositionError,
}

/// Which ticks a robot's log holds (`summary.json` → `per_robot[]`, flat).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogCoverage {
    /// Ticks with a row of this robot.
    pub ticks_logged: usize,
    /// First logged tick; `null` without rows.
    pub first_tick: Option<u64>,
    /// Last logged tick; `null` without rows.
    pub last_tick: Option<u64>,
    /// Non-finite numbers in this robot's rows (skipped).
    pub non_finite_values: usize,
}

/// What a robot's boxes gave its filter (`per_robot[]`, flat).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Measurements {
    /// Missed measurements: rows with `accepted` = false (β̄_k = 0).
    pub missed: usize,
    /// `missed / ticks_logged`; `null` without rows.
    pub missed_rate: Option<f64>,
    /// The first tick with an associated position; `null` without one.
    #[serde(default)]
    pub first_fix_tick: Option<u64>,
    /// Mean normalised innovation squared over accepted rows with a finite NIS.
    pub nis_mean: Option<f64>,
    /// Number of NIS values in `nis_mean`.
    pub nis_samples: usize,
    /// Boxes received, all ticks together.
    pub candidates_total: u64,
    /// Boxes rejected, all ticks together.
    pub rejected_total: u64,
}

/// ‖P_k‖₂ over a run, and whether P_k stayed positive definite (`per_robot[]`, flat).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CovarianceReport {
    /// sup_{k≥1} ‖P_k‖₂ and Σ_{k≥1} ‖P_k‖₂ over the tick index k (the paper's Table columns).
    pub p_norm: PNormSummary,
    /// The same from the first fix on (k ≥ 1 and k ≥ `first_fix_tick`): the window that leaves
    /// out the ticks before the filter locked on; empty without a fix.
    #[serde(default)]
    pub p_norm_from_fix: PNormSummary,
    /// Rows (ticks) at which P_k was not positive definite.
    pub positive_definite_losses: usize,
}

/// The observability ratio over a run (`per_robot[]`, flat).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObservabilityReport {
    /// At the last tick with a finite value.
    pub obs_ratio_final: Option<f64>,
    /// The smallest finite value.
    pub obs_ratio_min: Option<f64>,
}

/// The agent's computation time per tick (`per_robot[]`, flat).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingReport {
    /// Statistics of it, µs; `null` without a valid value.
    pub iteration_us: Option<IterationSummary>,
    /// Iteration times skipped as NaN, infinite or negative.
    pub iteration_invalid: usize,
}

/// sup and Σ of ‖P_k‖₂ over ticks k ≥ 1 (k = 0, the initial P_0, is excluded), from
/// `CovarianceStats`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PNormSummary {
    /// sup_{k≥1} ‖P_k‖₂; `null` when no tick k ≥ 1 had a valid norm.
    pub sup: Option<f64>,
    /// Σ_{k≥1} ‖P_k‖₂; `null` when no tick k ≥ 1 had a valid norm (or the sum overflowed).
    pub sum: Option<f64>,
    /// Ticks k ≥ 1 counted.
    pub count: usize,
    /// Norms skipped as NaN, infinite or negative.
    pub invalid: usize,
}

/// Iteration-time statistics, µs (linear-interpolation quantiles, from `IterationTimes`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IterationSummary {
    /// Number of valid times.
    pub count: usize,
    /// Mean, µs.
    pub mean: f64,
    /// Minimum, µs.
    pub min: f64,
    /// Maximum, µs.
    pub max: f64,
    /// Median, µs.
    pub p50: f64,
    /// 99th percentile, µs.
    pub p99: f64,
}

/// RMS of p̂_i − p_i (estimate minus truth) over the rows with t ≥ `rms_from_s` and truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PositionError {
    /// sqrt(mean ‖p̂ − p‖²) in 3-D, m; `null` without a sample (e.g. no truth).
    pub rms_xyz_m: Option<f64>,
    /// The same in the x-y plane, m.
    pub rms_xy_m: Option<f64>,
    /// Rows in `rms_xy_m`.
    pub samples: usize,
    /// Rows with truth skipped because t < `rms_from_s`.
    pub before_start: usize,
    /// Rows without truth (x or y missing).
    pub truth_missing: usize,
    /// Rows skipped because t, the estimate or the truth was non-finite.
    pub invalid: usize,
}

/// Formation metrics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FormationReport {
    /// Name of the reference robot (`robots[0]`, "robot 1"); `null` without robots.
    pub reference: Option<String>,
    /// One entry per robot i ≠ reference, keyed [`pair_key`] `"<robot i>-<reference>"` (e.g.
    /// "r2-r1").
    pub pairs: BTreeMap<String, PairSummary>,
    /// The team's consensus error; `null` with fewer than two robots.
    pub consensus: Option<ConsensusSummary>,
}

/// RMS(p*_i1, p̂_i1) of Tables I–III for one robot i against the reference robot 1: with
/// e_k = (p̂_i − p̂_1) − (p*_i − p*_1) in the x-y plane, sqrt(mean ‖e_k‖²) over the ticks k
/// with t_k ≥ `rms_from_s` at which both robots have a row (t_k: the reference's row).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairSummary {
    /// Robot i.
    pub robot: String,
    /// The reference robot 1.
    pub reference: String,
    /// p*_i − p*_1, m; `null` if an offset was non-finite (then every sample is invalid).
    pub desired_offset_m: Option<[f64; 2]>,
    /// Ticks at which both robots have a row.
    pub paired_ticks: usize,
    /// Ticks at which only one of the two has a row (skipped).
    pub unpaired_ticks: usize,
    /// RMS on the estimates p̂ (`rms_m`, `samples`, `before_start`, `invalid`, as in the agent's
    /// `FormationSummary`).
    pub estimate: FormationSummary,
    /// The same on ground truth, over every tick with the truth of both robots (whether or not
    /// their agents logged it: a robot whose agent died still has a position); `null` when
    /// there is none.
    pub truth: Option<FormationSummary>,
    /// Ticks with the x-y truth of both robots (the ticks of `truth`, before `rms_from_s`
    /// included).
    #[serde(default)]
    pub truth_ticks: usize,
    /// Paired ticks without the x-y truth of both robots.
    pub truth_missing: usize,
}

/// Consensus (formation) error of the whole team: at each tick at which every robot has a row,
/// d_i = p_i − p*_i (x-y) and e_i = d_i − mean_j d_j; RMS = sqrt(mean ‖e_i‖²) over robots and
/// ticks with t ≥ `rms_from_s` (t: the reference's row). Samples are robot-ticks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConsensusSummary {
    /// Ticks at which every robot has a row.
    pub complete_ticks: usize,
    /// Ticks at which some robot, not all, has a row (skipped).
    pub incomplete_ticks: usize,
    /// On the estimates p̂.
    pub estimate: FormationSummary,
    /// On ground truth, over every tick with the truth of every robot (whether or not their
    /// agents logged it); `null` when there is none.
    pub truth: Option<FormationSummary>,
    /// Ticks with the truth of every robot (the ticks of `truth`).
    #[serde(default)]
    pub truth_ticks: usize,
    /// Complete ticks without the truth of every robot.
    pub truth_missing: usize,
}

/// The key of robot `robot`'s pair against `reference` in [`FormationReport::pairs`], e.g.
/// "r2-r1": the one place that spells it, for the writer and every reader.
pub fn pair_key(robot: &str, reference: &str) -> String {
    format!("{robot}-{reference}")
}

impl FormationReport {
    /// Robot `robot`'s pair against the reference; `None` for the reference itself, or a robot
    /// the run did not have.
    pub fn pair_of(&self, robot: &str) -> Option<&PairSummary> {
        self.pairs.get(&pair_key(robot, self.reference.as_deref()?))
    }
}

impl Summary {
    /// Robot `name`'s entry.
    pub fn robot(&self, name: &str) -> Option<&RobotSummary> {
        self.per_robot.iter().find(|r| r.name == name)
    }
}

/// One segment of σ(t) in `summary.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentSummary {
    /// First tick of the graph.
    pub from_tick: u64,
    /// Run time of that tick (robot 1's row), s.
    pub from_t_s: Option<f64>,
    /// Undirected edges.
    pub edges: usize,
    /// Connected components.
    pub components: usize,
    /// Algebraic connectivity of (A + Aᵀ)/2.
    pub lambda2: f64,
    /// At the segment's last tick: RMS over robots of the truth consensus error measured inside
    /// each robot's component (‖(p_i − p*_i) − mean over its component‖), m.
    pub component_consensus_end_m: Option<f64>,
}

/// Whether one agent used the graph σ(t) gave it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FollowSummary {
    /// Robot name.
    pub name: String,
    /// Ticks run on the graph in force.
    pub on_schedule: u64,
    /// Ticks run on another graph (realtime: a switch not received yet).
    pub off_schedule: u64,
    /// Ticks run with no graph at all (nothing published or received yet).
    pub without_graph: u64,
    /// Over the switches: the most ticks between a switch and this agent's first tick on it.
    pub max_switch_lag_ticks: Option<u64>,
}

/// `summary.json` → `topology`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopologySummary {
    /// σ(t), segment by segment.
    pub segments: Vec<SegmentSummary>,
    /// Smallest λ₂ over the segments.
    pub min_lambda2: f64,
    /// Per robot, in config order.
    pub per_robot: Vec<FollowSummary>,
}

/// Which log lacks ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MissingLog {
    /// The robot's agent log (`agent-<robot>.csv`): no estimate at those ticks.
    Agent,
    /// The simulator's truth (`truth.csv`): no ground truth at those ticks.
    Truth,
}

impl MissingLog {
    /// What the report calls it: `agent log` or `truth`.
    pub fn name(self) -> &'static str {
        match self {
            MissingLog::Agent => "agent log",
            MissingLog::Truth => "truth",
        }
    }
}

/// Ticks of the experiment missing from one robot's log (`summary.json` → `missing`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct MissingTicks {
    /// The log.
    pub log: MissingLog,
    /// The robot.
    pub robot: String,
    /// How many ticks are missing.
    pub count: u64,
    /// The missing ticks as inclusive [first, last] ranges in order; at most the first 16
    /// (`count` counts them all).
    pub ranges: Vec<[u64; 2]>,
}
