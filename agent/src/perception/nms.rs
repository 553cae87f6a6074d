//! Class-aware greedy non-maximum suppression, YOLO's defaults (IoU 0.45, confidence 0.15 as in
//! the paper's reference, at most 300 boxes).
//!
//! Greedy in descending score: a box is kept unless a kept box of the same class overlaps it
//! with IoU strictly greater than the threshold. IoU exactly at the threshold is *not*
//! suppressed, as `torchvision.ops.nms` ("discards all boxes with IoU > iou_threshold"), which
//! YOLO's `non_max_suppression` calls. Equal scores keep their input order (stable sort), so the
//! result is deterministic. Boxes of different classes never suppress each other.
//!
//! Boxes with a non-finite score or coordinate, or zero or negative width or height, are
//! dropped and counted before anything else (a YOLOv5 row with w < 0 decodes to one). The
//! confidence threshold is applied before the O(n·kept) suppression, so a frame of low scores
//! costs one pass.

use super::decode::RawDetection;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// NMS parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NmsConfig {
    /// Same-class boxes overlapping a kept one with IoU above this are suppressed (0.45).
    pub iou_threshold: f32,
    /// Boxes scoring at or below this are dropped first (0.15, the paper's reference).
    pub conf_threshold: f32,
    /// At most this many boxes are kept per frame (300, YOLO's `max_det`).
    pub max_detections: usize,
}

impl Default for NmsConfig {
    fn default() -> Self {
        Self { iou_threshold: 0.45, conf_threshold: 0.15, max_detections: 300 }
    }
}

/// Most boxes a frame may keep (`max_detections`).
pub const MAX_DETECTIONS: usize = 1_000_000;

/// An [`NmsConfig`] that cannot be used; the message names the field.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum NmsConfigError {
    /// The IoU threshold is not in [0, 1].
    #[error("iou_threshold must be in [0, 1], got {0}")]
    IouThreshold(f32),
    /// The confidence threshold is not in [0, 1] (scores are probabilities: outside, it would
    /// keep every box or none).
    #[error("conf_threshold must be in [0, 1], got {0}")]
    ConfThreshold(f32),
    /// `max_detections` is 0 (nothing would ever be kept) or above [`MAX_DETECTIONS`].
    #[error("max_detections must be in [1, {MAX_DETECTIONS}], got {0}")]
    MaxDetections(usize),
}

impl NmsConfig {
    /// Checks the thresholds (at config load; [`nms`] itself never fails).
    pub fn validate(&self) -> Result<(), NmsConfigError> {
        if !(0.0..=1.0).contains(&self.iou_threshold) {
            return Err(NmsConfigError::IouThreshold(self.iou_threshold));
        }
        if !(0.0..=1.0).contains(&self.conf_threshold) {
            return Err(NmsConfigError::ConfThreshold(self.conf_threshold));
        }
        if !(1..=MAX_DETECTIONS).contains(&self.max_detections) {
            return Err(NmsConfigError::MaxDetections(self.max_detections));
        }
        Ok(())
    }
}

/// What NMS did with its input; every box is counted once.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct NmsStats {
    /// Boxes given.
    pub input: usize,
    /// Non-finite, zero-area or inverted boxes, dropped.
    pub invalid: usize,
    /// Valid boxes at or below the confidence threshold.
    pub below_threshold: usize,
    /// Boxes suppressed by a kept box of the same class.
    pub suppressed: usize,
    /// Boxes not examined because `max_detections` were already kept.
    pub over_cap: usize,
    /// Boxes returned.
    pub kept: usize,
}

/// Whether a box has finite numbers and positive width and height.
pub fn is_valid(d: &RawDetection) -> bool {
    // `>` is false for NaN, so this also rejects NaN coordinates; infinities are checked apart
    // because inf > -inf would pass.
    [d.score, d.x0, d.y0, d.x1, d.y1].iter().all(|v| v.is_finite()) && d.x1 > d.x0 && d.y1 > d.y0
}

/// Intersection over union of two boxes; 0 when they only touch or one has no area.
pub fn iou(a: &RawDetection, b: &RawDetection) -> f32 {
    let iw = (a.x1.min(b.x1) - a.x0.max(b.x0)).max(0.0);
    let ih = (a.y1.min(b.y1) - a.y0.max(b.y0)).max(0.0);
    let inter = iw * ih;
    if inter <= 0.0 {
        return 0.0;
    }
    let area = |d: &RawDetection| (d.x1 - d.x0) * (d.y1 - d.y0);
    // Computed in f32 like the threshold, so that e.g. 9/20 compares equal to 0.45f32.
    inter / (area(a) + area(b) - inter)
}

/// Class-aware greedy NMS. Returns the kept boxes in descending score (input order on ties).
/// An out-of-range `iou_threshold` is not checked here (see [`NmsConfig::validate`]): NaN
/// suppresses nothing.
pub fn nms(dets: &[RawDetection], cfg: &NmsConfig) -> (Vec<RawDetection>, NmsStats) {
    let mut stats = NmsStats { input: dets.len(), ..NmsStats::default() };
    let mut cands: Vec<RawDetection> = Vec::with_capacity(dets.len().min(4096));
    for d in dets {
        if !is_valid(d) {
            stats.invalid += 1;
        } else if d.score <= cfg.conf_threshold {
            stats.below_threshold += 1;
        } else {
            cands.push(*d);
        }
    }
    // Stable, and scores are finite here, so total_cmp is the plain order.
    cands.sort_by(|a, b| b.score.total_cmp(&a.score));

    let mut kept = Vec::new();
    // Kept boxes per class: a candidate is only compared with its own class.
    let mut by_class: HashMap<u32, Vec<RawDetection>> = HashMap::new();
    for (i, c) in cands.iter().enumerate() {
        if kept.len() >= cfg.max_detections {
            stats.over_cap = cands.len() - i;
            break;
        }
        let same = by_class.entry(c.class).or_default();
        if same.iter().any(|k| iou(k, c) > cfg.iou_threshold) {
            stats.suppressed += 1;
        } else {
            same.push(*c);
            kept.push(*c);
        }
    }
    stats.kept = kept.len();
    (kept, stats)
}

#[cfg(test)]
#[path = "nms_tests.rs"]
mod tests;
