//! The agent's detector stage: a camera frame in, the frame's [`Detections`] out (paper Fig. 2,
//! "object detector"). A frame that cannot be used (no image, bad bytes, a failed inference)
//! yields an empty detection list — the tick still runs, as a missed measurement — and is
//! counted by reason and logged (rate-limited), never a panic.

use super::frames::{self, FrameError};
use super::PerceptionSection;
use advswarm_agent::perception::{Detector, DetectorConfig};
use advswarm_protocol::{CameraFrame, Detection, Detections};
use std::collections::BTreeMap;
use std::time::Duration;

/// What the stage did over a run (written to the agent's stats).
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct StageStats {
    /// Frames run through the model.
    pub frames: u64,
    /// Frames not run, by reason.
    pub rejected: BTreeMap<String, u64>,
    /// Boxes returned, all classes.
    pub boxes: u64,
    /// Boxes returned per class id (ours, after the class map).
    pub boxes_by_class: BTreeMap<u16, u64>,
    /// Frames with at least one box of each class id.
    pub frames_with_class: BTreeMap<u16, u64>,
    /// Per-frame time of the whole detect call (letterbox, inference, decode, NMS), µs.
    #[serde(skip)]
    pub detect_us: Vec<u32>,
}

impl StageStats {
    /// Median detect time, µs.
    pub fn median_detect_us(&self) -> Option<u32> {
        let mut v = self.detect_us.clone();
        v.sort_unstable();
        v.get(v.len() / 2).copied()
    }
}

/// The loaded detector and its per-run counters.
pub struct DetectorStage {
    detector: Detector,
    scratch: Vec<u8>,
    stats: StageStats,
}

impl DetectorStage {
    /// Loads the configured model (its errors name the file, the shapes and, when ONNX Runtime
    /// is missing, what to run).
    pub fn load(section: &PerceptionSection) -> anyhow::Result<Self> {
        Self::from_config(&section.detector)
    }

    /// Loads a model from a detector configuration.
    pub fn from_config(cfg: &DetectorConfig) -> anyhow::Result<Self> {
        let detector = Detector::load(cfg).map_err(|e| anyhow::anyhow!("perception.detector: {e}"))?;
        tracing::info!("detector {} loaded: {detector:?}", cfg.model.display());
        Ok(Self { detector, scratch: Vec::new(), stats: StageStats::default() })
    }

    /// The counters so far.
    pub fn stats(&self) -> &StageStats {
        &self.stats
    }

    fn reject(&mut self, reason: &str, detail: &dyn std::fmt::Display) {
        let n = self.stats.rejected.entry(reason.to_owned()).or_default();
        *n += 1;
        if n.is_power_of_two() {
            tracing::warn!("detector: frame rejected ({reason}, {n} so far): {detail}");
        }
    }

    /// Runs the model on one frame; the result carries the frame's header.
    pub fn detect(&mut self, frame: &CameraFrame) -> Detections {
        let boxes = match frames::rgb8(frame, &mut self.scratch) {
            Ok(rgb) => match self.detector.detect(rgb, frame.width, frame.height) {
                Ok(out) => {
                    self.stats.frames += 1;
                    self.stats.detect_us.push(saturating_us(out.total));
                    out.detections
                        .iter()
                        .map(|d| Detection { class: d.class, conf: d.conf, xywh: d.xywh })
                        .collect()
                }
                Err(e) => {
                    self.reject("inference", &e);
                    Vec::new()
                }
            },
            Err(e) => {
                let reason = match e {
                    FrameError::NoImage => "no_image",
                    FrameError::RawLength { .. } => "raw_length",
                    FrameError::Jpeg(_) => "jpeg",
                    FrameError::Size(..) => "size",
                };
                self.reject(reason, &e);
                Vec::new()
            }
        };
        self.stats.boxes += boxes.len() as u64;
        let mut seen = std::collections::BTreeSet::new();
        for b in &boxes {
            *self.stats.boxes_by_class.entry(b.class).or_default() += 1;
            if seen.insert(b.class) {
                *self.stats.frames_with_class.entry(b.class).or_default() += 1;
            }
        }
        Detections {
            header: frame.header.clone(),
            image_width: frame.width,
            image_height: frame.height,
            boxes,
        }
    }
}

fn saturating_us(d: Duration) -> u32 {
    u32::try_from(d.as_micros()).unwrap_or(u32::MAX)
}
