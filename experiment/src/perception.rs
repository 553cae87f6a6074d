//! `[perception]`: where the agents' boxes come from (rendered images through the ONNX detector,
//! or the oracle's boxes) and how frames are rendered and encoded.

use advswarm_agent::perception::DetectorConfig;
use advswarm_agent::perception::classes::{DRONE, JACKAL_UGV};
use advswarm_sim::render::RenderConfig;
use serde::{Deserialize, Serialize};

/// Where the agents' boxes come from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum PerceptionSource {
    /// The simulator renders each robot's camera; the agent runs the ONNX detector on it (the
    /// paper's pipeline, the default).
    #[default]
    Detector,
    /// The simulator's oracle camera: projected boxes with noise, no images (large N, quick runs).
    Oracle,
}

impl PerceptionSource {
    /// The name used in configs and reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Detector => "detector",
            Self::Oracle => "oracle",
        }
    }
}

/// How camera frames travel on the bus.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FrameEncoding {
    /// Raw RGB8 (0.9 MB a 640×480 frame; no coding cost, exact pixels).
    #[default]
    Rgb8,
    /// JPEG through the `image` crate (about 30–60 kB a frame; for detectors on other hosts).
    Jpeg,
}

/// `[perception]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionSection {
    /// `detector` (default) or `oracle`.
    pub source: PerceptionSource,
    /// Camera frames on `<robot>/camera`: `rgb8` (default) or `jpeg`.
    pub encoding: FrameEncoding,
    /// JPEG quality, 1–100 (default 90).
    pub jpeg_quality: u8,
    /// `[perception.detector]`: the ONNX model and its decoding (agent/src/perception/detector.rs
    /// documents every field). Default: the shipped models/landmark-detector.onnx with its two
    /// classes mapped to ours (`model_to_ours = [80, 81]`).
    pub detector: DetectorConfig,
    /// `[perception.render]`: the renderer's room and look (sim/src/render/mod.rs).
    pub render: RenderConfig,
}

impl Default for PerceptionSection {
    fn default() -> Self {
        let mut detector = DetectorConfig::default();
        detector.classes.model_to_ours = Some(vec![DRONE, JACKAL_UGV]);
        Self {
            source: PerceptionSource::Detector,
            encoding: FrameEncoding::Rgb8,
            jpeg_quality: 90,
            detector,
            render: RenderConfig::default(),
        }
    }
}

impl PerceptionSection {
    /// Checks the values that can be checked without loading the model: the JPEG quality, the
    /// detector's NMS, class map, input size and threads, the renderer's room and look. Each
    /// error names its field (`perception.detector.nms.conf_threshold must be …`).
    pub fn validate(&self) -> anyhow::Result<()> {
        advswarm_agent::range::count("perception.jpeg_quality", self.jpeg_quality, 1, 100)?;
        // The detector's own error names the field below [perception.detector].
        self.detector.validate().map_err(|e| anyhow::anyhow!("perception.detector.{e}"))?;
        self.render.validate().map_err(anyhow::Error::from)?;
        Ok(())
    }

    /// Whether the simulator renders frames and the agents detect on them.
    pub fn uses_detector(&self) -> bool {
        self.source == PerceptionSource::Detector
    }
}
