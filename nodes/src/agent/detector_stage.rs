//! The loaded detector and its per-run counters: one frame in, its detections out, every
//! failure counted by reason ([`DetectorStats`]). The agent runs it on a thread of its own
//! (`detector_thread`) and puts what it finds on the bus (`perception`).

use crate::perception::frames::{self, FrameError};
use advswarm_agent::perception::{Detector, DetectorConfig};
use advswarm_experiment::stats::DetectorStats;
use advswarm_protocol::{CameraFrame, Detection, Detections};
use anyhow::Context;
use std::collections::BTreeSet;
use std::time::Duration;

/// The loaded detector and its per-run counters.
pub struct DetectorStage {
    detector: Detector,
    scratch: Vec<u8>,
    /// The counters of the agent's stats file (its median filled in by [`Self::stats`]).
    counts: DetectorStats,
    /// Per-frame time of the whole detect call (letterbox, inference, decode, NMS), µs.
    detect_us: Vec<u32>,
}

impl DetectorStage {
    /// Loads a model (its errors name the file, the shapes and, when ONNX Runtime is missing,
    /// what to run).
    pub fn load(cfg: &DetectorConfig) -> anyhow::Result<Self> {
        let detector = Detector::load(cfg).context("perception.detector")?;
        tracing::info!("detector {} loaded: {detector:?}", cfg.model.display());
        Ok(Self {
            detector,
            scratch: Vec::new(),
            counts: DetectorStats::default(),
            detect_us: Vec::new(),
        })
    }

    /// The counters so far, with the median detect time.
    pub fn stats(&self) -> DetectorStats {
        let mut us = self.detect_us.clone();
        us.sort_unstable();
        DetectorStats { median_detect_us: us.get(us.len() / 2).copied(), ..self.counts.clone() }
    }

    fn reject(&mut self, reason: &str, detail: &dyn std::fmt::Display) {
        let n = self.counts.rejected.entry(reason.to_owned()).or_default();
        *n += 1;
        if n.is_power_of_two() {
            tracing::warn!("detector: frame rejected ({reason}, {n} so far): {detail}");
        }
    }

    /// Whether the model finds `class` in a decoded frame of the drone's video (preflight: not
    /// published, not counted in the run's detector stats).
    pub fn sees(&mut self, frame: &advswarm_tello::video::Frame, class: u32) -> bool {
        match self.detector.detect(frame.rgb.as_ref(), frame.width, frame.height) {
            Ok(out) => out.detections.iter().any(|d| u32::from(d.class) == class),
            Err(e) => {
                tracing::warn!("preflight: the detector failed on a frame: {e:#}");
                false
            }
        }
    }

    /// Runs the model on one frame; the result carries the frame's header.
    pub fn detect(&mut self, frame: &CameraFrame) -> Detections {
        let boxes = match frames::rgb8(frame, &mut self.scratch) {
            Ok(rgb) => match self.detector.detect(rgb, frame.width, frame.height) {
                Ok(out) => {
                    self.counts.frames += 1;
                    self.detect_us.push(saturating_us(out.total));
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
        self.counts.boxes += boxes.len() as u64;
        let mut seen = BTreeSet::new();
        for b in &boxes {
            *self.counts.boxes_by_class.entry(b.class).or_default() += 1;
            if seen.insert(b.class) {
                *self.counts.frames_with_class.entry(b.class).or_default() += 1;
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

/// A duration in whole µs, saturating at u32::MAX.
fn saturating_us(d: Duration) -> u32 {
    u32::try_from(d.as_micros()).unwrap_or(u32::MAX)
}
