//! The detector's configuration (`[perception.detector]`): which ONNX model, its input size and
//! output layout, NMS and the class map. Plain data, so that configs can be read and checked
//! without ONNX Runtime (feature `onnx`), e.g. by the simulator or the launcher.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::{ClassConfig, ClassError, ClassMap, NmsConfig, NmsConfigError, OutputLayout};

/// Largest network input side accepted, px.
pub const MAX_INPUT_SIDE_PX: u32 = 8192;

/// Most ONNX Runtime threads accepted.
pub const MAX_THREADS: usize = 1024;

/// A [`DetectorConfig`] that cannot be used, told without opening the model; the message
/// names the field below `[perception.detector]` (the inner errors are no `source`: the
/// message holds them already, and an error chain would print them twice).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DetectorConfigError {
    /// `nms`.
    #[error("nms.{0}")]
    Nms(NmsConfigError),
    /// `classes`.
    #[error("classes: {0}")]
    Classes(ClassError),
    /// A side of `input_size` is 0 or above [`MAX_INPUT_SIDE_PX`].
    #[error("input_size must have both sides in [1, {MAX_INPUT_SIDE_PX}] px, got {0:?}")]
    InputSize([u32; 2]),
    /// `threads` above [`MAX_THREADS`].
    #[error("threads must be in [0, {MAX_THREADS}], got {0}")]
    Threads(usize),
}

/// The shipped model, relative to the working directory.
pub const DEFAULT_MODEL: &str = "models/landmark-detector.onnx";

/// The detector's configuration (TOML, unknown fields rejected, every field optional).
///
/// For the paper's fine-tuned YOLOv7-tiny (82 classes: COCO 0–79, drone 80, jackal-UGV 81,
/// exported at 640 × 640 by YOLOv7's `export.py`), only the model path needs setting:
///
/// ```toml
/// model = "models/yolov7-tiny-82.onnx"
/// # Everything else as the defaults: input_size from the model (set [640, 640] only for an
/// # export with --dynamic), the layout from the output shape ([1, 25200, 87] is yolov5,
/// # an --end2end --max-wh 640 export's [n, 7] is yolov7_end_to_end), the reference's 82
/// # classes with the model's index as our id, IoU 0.45 and confidence 0.15 as the paper.
/// ```
///
/// The model must be exported in float32 (no `--half`) with batch 1; for YOLOv7's end-to-end
/// export use `--max-wh` (the ONNX Runtime NMS, one output), not the TensorRT four-output one.
/// A model trained on other classes maps them with `classes.model_to_ours`, e.g. `[80, 81]` for
/// a `[drone, jackal]` model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorConfig {
    /// The ONNX model file (default `models/landmark-detector.onnx`, the project's trained one).
    pub model: PathBuf,
    /// Network input `[width, height]` in pixels. Default: the model's static input shape; it is
    /// required when the model's input is dynamic (YOLO exports are usually `[640, 640]`), and
    /// must equal the model's when that is static.
    pub input_size: Option<[u32; 2]>,
    /// Output layout: `auto` (default: told from the output shape), or `yolov5` (also YOLOv7
    /// without NMS), `yolov7_end_to_end` or `yolov8` (also YOLO11) to force one.
    pub layout: LayoutChoice,
    /// Non-maximum suppression: `iou_threshold` (0.45), `conf_threshold` (0.15),
    /// `max_detections` (300).
    pub nms: NmsConfig,
    /// Our class names (default: the reference's 82) and `model_to_ours`, the remap from the
    /// model's class indices (default: the model's index is our id).
    pub classes: ClassConfig,
    /// ONNX Runtime intra-op threads (default 1: results bit-identical from run to run, and one
    /// core left to the rest of the agent; 0 lets ONNX Runtime take one per core).
    pub threads: usize,
}

impl From<NmsConfigError> for DetectorConfigError {
    fn from(e: NmsConfigError) -> Self {
        Self::Nms(e)
    }
}

impl From<ClassError> for DetectorConfigError {
    fn from(e: ClassError) -> Self {
        Self::Classes(e)
    }
}

impl DetectorConfig {
    /// Checks what can be checked without the model (NMS, the class map, the input size, the
    /// threads), so that a bad `[perception.detector]` is refused at load, before any process
    /// starts; `Detector::load` (feature `onnx`) checks the rest against the model.
    ///
    /// # Errors
    /// [`DetectorConfigError`] naming the field.
    pub fn validate(&self) -> Result<(), DetectorConfigError> {
        self.nms.validate()?;
        ClassMap::from_config(&self.classes)?;
        if let Some(size) = self.input_size
            && !size.iter().all(|s| (1..=MAX_INPUT_SIDE_PX).contains(s))
        {
            return Err(DetectorConfigError::InputSize(size));
        }
        if self.threads > MAX_THREADS {
            return Err(DetectorConfigError::Threads(self.threads));
        }
        Ok(())
    }
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            model: PathBuf::from(DEFAULT_MODEL),
            input_size: None,
            layout: LayoutChoice::Auto,
            nms: NmsConfig::default(),
            classes: ClassConfig::default(),
            threads: 1,
        }
    }
}

/// The `layout` setting: told from the shape, or one [`OutputLayout`] forced.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum LayoutChoice {
    /// Told from the output shape ([`OutputLayout::detect`]).
    #[default]
    #[serde(rename = "auto")]
    Auto,
    /// `[1, N, 5+nc]`.
    #[serde(rename = "yolov5")]
    YoloV5,
    /// `[num_det, 7]`.
    #[serde(rename = "yolov7_end_to_end")]
    YoloV7EndToEnd,
    /// `[1, 4+nc, N]`.
    #[serde(rename = "yolov8")]
    YoloV8,
}

impl LayoutChoice {
    /// The forced layout, `None` for `auto`.
    pub fn forced(self) -> Option<OutputLayout> {
        match self {
            Self::Auto => None,
            Self::YoloV5 => Some(OutputLayout::YoloV5),
            Self::YoloV7EndToEnd => Some(OutputLayout::YoloV7EndToEnd),
            Self::YoloV8 => Some(OutputLayout::YoloV8),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every check that needs no model, each naming its field.
    #[test]
    fn validate_names_the_field() {
        DetectorConfig::default().validate().expect("the default is valid");
        let bad = |edit: fn(&mut DetectorConfig)| {
            let mut cfg = DetectorConfig::default();
            edit(&mut cfg);
            cfg.validate().expect_err("refused").to_string()
        };
        assert!(bad(|c| c.nms.conf_threshold = 7.0).starts_with("nms.conf_threshold"));
        assert!(bad(|c| c.nms.iou_threshold = f32::NAN).starts_with("nms.iou_threshold"));
        assert!(bad(|c| c.nms.max_detections = 0).starts_with("nms.max_detections"));
        assert!(bad(|c| c.input_size = Some([640, 0])).starts_with("input_size"));
        assert!(bad(|c| c.threads = 1 << 20).starts_with("threads"));
        assert!(bad(|c| c.classes.model_to_ours = Some(vec![])).starts_with("classes"));
    }
}
