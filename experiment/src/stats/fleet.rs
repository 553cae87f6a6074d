//! What the simulator's virtual Tellos did (its stats' `fleet`), and the image models' outcome per frame.

use serde::{Deserialize, Serialize};

/// Counters of one fleet, written to the simulator's stats.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)] // a counter added later reads as 0 from an earlier run
pub struct FleetStats {
    /// Datagrams received.
    pub datagrams: u64,
    /// Of those, refused with an `error` or `unknown command` reply.
    pub refused: u64,
    /// Longer than the longest command.
    pub oversized: u64,
    /// Replies sent.
    pub replies: u64,
    /// State datagrams sent.
    pub states: u64,
    /// Sends that failed (buffer full, no route).
    pub send_errors: u64,
    /// Landings the drones made by themselves (15 s without a command, battery).
    pub auto_landings: u64,
    /// Video frames queued to the encoders (after `streamon`).
    pub video_frames: u64,
}

/// What the image models did with one frame (the `status` column of `image-attack-<robot>.csv`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImageAttackStatus {
    /// Pixels changed, the image re-encoded.
    Attacked,
    /// No model changed a pixel: none active, or no target for occlusion or paste.
    Unchanged,
    /// The frame carried no image.
    NoImage,
    /// The image could not be decoded or re-encoded (see the row's `reason`).
    Rejected,
}

/// p50 and p99 of samples (sorted in place), or None when empty.
pub fn percentiles(samples: &mut [f64]) -> Option<(f64, f64)> {
    if samples.is_empty() {
        return None;
    }
    samples.sort_by(f64::total_cmp);
    let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
    Some((at(0.5), at(0.99)))
}
