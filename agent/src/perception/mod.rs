//! The learned detector. Its model-free half is everything around the network, pure and
//! testable without a model; [`Detector`] runs an ONNX model through ONNX Runtime between
//! [`Letterbox::apply_into`] and [`postprocess`].
//!
//! Files, one role each:
//! - [`detector`]: [`DetectorConfig`] and [`Detector`] (load and check a YOLO ONNX model, detect
//!   in RGB frames);
//! - [`runtime`]: finding the ONNX Runtime library (`ORT_DYLIB_PATH`, or the project's `.venv`
//!   that `scripts/python-env` makes) and the process's one ONNX Runtime environment;
//! - [`letterbox`]: an image into the network input (YOLO letterbox, bilinear, grey 114, CHW
//!   float in [0, 1]) and boxes back to image pixels;
//! - [`decode`](mod@decode): the YOLOv5/v7 `[1, N, 5+nc]`, YOLOv8/11 `[1, 4+nc, N]` and YOLOv7 end-to-end
//!   `[num_det, 7]` output layouts, told apart by shape or forced by config, into raw boxes;
//! - [`nms`](mod@nms): class-aware greedy NMS (IoU 0.45, confidence 0.15, at most 300 boxes);
//! - [`classes`]: our class ids and names (COCO 80, drone 80, jackal-UGV 81) and the remap from
//!   a model's class indices.
//!
//! [`postprocess`] chains decode → class remap → NMS → unmap into [`Detection`]s, which have
//! the fields of the protocol's `Detection` (this crate does not depend on the protocol crate).
//! Bad numbers are never fatal and never panic: they are dropped and counted in
//! [`PostprocessStats`]; only a tensor whose shape or size is wrong is an error.

pub mod classes;
pub mod config;
pub mod decode;
#[cfg(feature = "onnx")]
pub mod detector;
pub mod letterbox;
pub mod nms;
#[cfg(feature = "onnx")]
pub mod runtime;

pub use classes::{ClassConfig, ClassError, ClassMap};
pub use config::{DEFAULT_MODEL, DetectorConfig, DetectorConfigError, LayoutChoice};
pub use decode::{DecodeError, DecodeStats, OutputLayout, RawDetection, decode};
#[cfg(feature = "onnx")]
pub use detector::{DetectOutput, Detector, DetectorError};
pub use letterbox::{Letterbox, LetterboxError};
pub use nms::{NmsConfig, NmsConfigError, NmsStats, nms};
#[cfg(feature = "onnx")]
pub use runtime::{Runtime, RuntimeError};

use serde::{Deserialize, Serialize};

/// One detected box in image pixels, field for field the protocol's `Detection`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// Our class id (see [`ClassMap`]).
    pub class: u16,
    /// Confidence in [0, 1] as the model scored it.
    pub conf: f64,
    /// Box as `[centre x, centre y, width, height]` in image pixels.
    pub xywh: [f64; 4],
}

/// Any error of the perception layer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PerceptionError {
    /// The output tensor could not be decoded.
    #[error(transparent)]
    Decode(#[from] DecodeError),
    /// The NMS configuration is invalid.
    #[error(transparent)]
    Nms(#[from] NmsConfigError),
    /// The letterbox geometry or image is invalid.
    #[error(transparent)]
    Letterbox(#[from] LetterboxError),
    /// The class configuration is invalid.
    #[error(transparent)]
    Classes(#[from] ClassError),
}

/// What [`postprocess`] did with one output tensor; each candidate row ends in exactly one count
/// (decode's, `unmapped_class`, NMS's, `outside_image`, or the output).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PostprocessStats {
    /// Decoding (non-finite rows, below threshold, …).
    pub decode: DecodeStats,
    /// Decoded boxes whose model class has no id in the class map.
    pub unmapped_class: usize,
    /// NMS (invalid, suppressed, over the cap, …).
    pub nms: NmsStats,
    /// Kept boxes with no area left once clipped to the image (wholly in the padding).
    pub outside_image: usize,
}

/// Network output → detections in image pixels: decode (with the NMS confidence threshold),
/// remap model classes to ours, class-aware NMS, undo the letterbox and clip, and convert to
/// centre/size boxes. Output in descending confidence.
///
/// The remap comes before NMS, not after: boxes of unmapped classes would otherwise take
/// places under `max_detections` and then be thrown away; since the remap is one-to-one, NMS
/// per our class is NMS per model class.
pub fn postprocess(
    layout: OutputLayout,
    data: &[f32],
    shape: &[usize],
    letterbox: &Letterbox,
    classes: &ClassMap,
    nms_cfg: &NmsConfig,
) -> Result<(Vec<Detection>, PostprocessStats), PerceptionError> {
    nms_cfg.validate()?;
    let (raw, decode_stats) = decode(layout, data, shape, nms_cfg.conf_threshold)?;
    let mut stats = PostprocessStats { decode: decode_stats, ..PostprocessStats::default() };
    let mapped: Vec<RawDetection> = raw
        .into_iter()
        .filter_map(|d| {
            // Our ids are < 65536 (ClassMap checks), so the u16 conversion below cannot fail.
            let class = classes.remap(d.class).filter(|&c| u16::try_from(c).is_ok());
            if class.is_none() {
                stats.unmapped_class += 1;
            }
            class.map(|class| RawDetection { class, ..d })
        })
        .collect();
    let (kept, nms_stats) = nms(&mapped, nms_cfg);
    stats.nms = nms_stats;
    let mut out = Vec::with_capacity(kept.len());
    for d in kept {
        let [x0, y0, x1, y1] = letterbox.unmap([d.x0, d.y0, d.x1, d.y1]);
        // Finite by NMS's validity check; clipping can only shrink a box to zero.
        if x1 <= x0 || y1 <= y0 {
            stats.outside_image += 1;
            continue;
        }
        out.push(Detection {
            class: u16::try_from(d.class).unwrap_or(u16::MAX),
            conf: f64::from(d.score),
            xywh: [(x0 + x1) / 2.0, (y0 + y1) / 2.0, x1 - x0, y1 - y0],
        });
    }
    Ok((out, stats))
}

#[cfg(test)]
mod tests;
