//! Why an input was not used, and how often: the `dropped` counts of every process's stats.

use advswarm_protocol::DecodeError;
use std::collections::BTreeMap;

/// Why an input was dropped (the keys of a process's `dropped` counts in its stats file).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum DropReason {
    /// The payload is not a message of the expected type.
    Undecodable,
    /// A message of another schema version.
    WrongSchema,
    /// The header names a robot the experiment does not know.
    UnknownRobot,
    /// The header names another robot than the one this input is for.
    WrongRobot,
    /// The header's robot is not the robot the key names (one robot speaking for another).
    KeyMismatch,
    /// Lockstep: a tick beyond the window ahead of the next tick.
    FutureTick,
    /// A tick already had this input.
    DuplicateTick,
    /// A tick already done or overtaken.
    StaleTick,
    /// Realtime: older than what was already used.
    Late,
    /// A camera frame of a tick already answered.
    StaleCameraTick,
    /// Non-finite numbers where they would be used.
    NonFinite,
    /// Realtime: detections before any VIO.
    NoVioYet,
    /// A topology whose robots are not the experiment's.
    TopologyMismatch,
    /// A topology with invalid weights.
    BadWeights,
    /// A message of another run (its header's run nonce is not this run's): a stray process of
    /// an older run, or a second run on the same router.
    OtherRun,
    /// A stamp that cannot be the tick's: lockstep, not the tick's exact time; realtime, too far
    /// from the clock or the local time.
    BadStamp,
    /// Realtime: a stamp older than the tick already run (time would go backwards).
    StaleStamp,
    /// The estimator refused the tick's time (a last line of defence behind the stamp checks).
    EstimatorTime,
    /// Boxes of an image whose aspect ratio is not the calibrated camera's (a crop cannot be
    /// rescaled into its pixels): the tick runs without them.
    ImageSize,
    /// A control input the experiment's plan contradicts: a graph σ(t) does not have at its
    /// tick, a clock naming another graph.
    OffPlan,
    /// Realtime: an input queued while the process stood still (stopped, or its host stalled
    /// for over a second), older than the tick the clock has reached since.
    Backlog,
    /// A stop before the plan's last tick while the clock's source is still there: held, not
    /// obeyed (obeyed once the source leaves).
    EarlyStop,
}

impl DropReason {
    /// The name in stats files and logs.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Undecodable => "undecodable",
            Self::WrongSchema => "wrong_schema",
            Self::UnknownRobot => "unknown_robot",
            Self::WrongRobot => "wrong_robot",
            Self::KeyMismatch => "key_mismatch",
            Self::FutureTick => "future_tick",
            Self::DuplicateTick => "duplicate_tick",
            Self::StaleTick => "stale_tick",
            Self::Late => "late",
            Self::StaleCameraTick => "stale_camera_tick",
            Self::NonFinite => "non_finite",
            Self::NoVioYet => "no_vio_yet",
            Self::TopologyMismatch => "topology_mismatch",
            Self::BadWeights => "bad_weights",
            Self::OtherRun => "other_run",
            Self::BadStamp => "bad_stamp",
            Self::StaleStamp => "stale_stamp",
            Self::EstimatorTime => "estimator_time",
            Self::ImageSize => "image_size",
            Self::OffPlan => "off_plan",
            Self::Backlog => "backlog",
            Self::EarlyStop => "early_stop",
        }
    }
}

impl std::fmt::Display for DropReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Counts of inputs that were dropped, by reason — never fatal, always reported.
#[derive(Debug, Default, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DropCounts {
    counts: BTreeMap<DropReason, u64>,
}

impl DropCounts {
    /// Counts one dropped input under `reason` and logs it at debug level.
    pub fn count(&mut self, reason: DropReason, key: &str) {
        tracing::debug!(%key, %reason, "input dropped");
        *self.counts.entry(reason).or_default() += 1;
    }

    /// Counts a decode failure under a reason derived from the error kind.
    pub fn count_decode(&mut self, err: &DecodeError, key: &str) {
        let reason = match err {
            DecodeError::SchemaMismatch { .. } => DropReason::WrongSchema,
            _ => DropReason::Undecodable,
        };
        tracing::debug!(%key, %err, "undecodable input");
        *self.counts.entry(reason).or_default() += 1;
    }

    /// Total dropped inputs.
    pub fn total(&self) -> u64 {
        self.counts.values().sum()
    }
}
