//! The learned detector: a YOLO ONNX model run by ONNX Runtime, between [`Letterbox`] and
//! [`postprocess`].
//!
//! [`Detector::load`] checks what can be checked before the first frame: the file, that ONNX
//! Runtime can load it, one float image input `[1, 3, H, W]`, and that the first output resolves
//! to one of the YOLO layouts (see [`decode`](mod@super::decode)) with no more classes than the
//! class map covers. An output whose shape is dynamic (`-1` dims, e.g. an `export.py --dynamic`
//! model, or the end-to-end `[num_det, 7]`) is resolved by running the model once at load on a
//! grey frame, so that a bad model fails at load rather than on the first camera frame.
//!
//! [`Detector::detect`] letterboxes an RGB frame into a reused input buffer (CHW float in
//! [0, 1], R plane first, as YOLO's training pipeline feeds it), runs the session, decodes and
//! post-processes, and returns boxes in the frame's pixels with our class ids.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::config::DetectorConfig;
use super::letterbox::{DEFAULT_INPUT_SIZE, PAD_VALUE};
use super::runtime::{RuntimeError, runtime};
use super::{
    ClassMap, Detection, Letterbox, NmsConfig, OutputLayout, PerceptionError, PostprocessStats,
    postprocess,
};
use ort::session::Session;
use ort::value::{TensorElementType, TensorRef, ValueType};

/// The layouts as every message lists them.
const KNOWN_LAYOUTS: &str =
    "[1, N, 5+nc] (yolov5/v7), [n, 7] (yolov7 end-to-end) or [1, 4+nc, N] (yolov8)";

/// Why a detector could not be loaded or could not process a frame. Every model error names the
/// model file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DetectorError {
    /// ONNX Runtime is not available.
    #[error(transparent)]
    Runtime(#[from] RuntimeError),
    /// The configuration or a frame is invalid (NMS, classes, letterbox geometry, buffer size).
    #[error(transparent)]
    Perception(#[from] PerceptionError),
    /// The model file does not exist.
    #[error("model {model}: no such file (set the detector's `model` path)")]
    ModelNotFound {
        /// The path as configured.
        model: PathBuf,
    },
    /// ONNX Runtime could not load the model (not ONNX, unsupported operator or opset, …).
    #[error("model {model}: ONNX Runtime could not load it: {message}")]
    ModelLoad {
        /// The model file.
        model: PathBuf,
        /// ONNX Runtime's message.
        message: String,
    },
    /// The model's input is not one float image `[1, 3, H, W]`, or its size does not fit the
    /// configured `input_size`.
    #[error("model {model}: {reason}")]
    Input {
        /// The model file.
        model: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The model's output fits none of the YOLO layouts (or not the forced one).
    #[error(
        "model {model}: output \"{output}\" has shape {shape:?}, expected {expected}; {reason}"
    )]
    OutputShape {
        /// The model file.
        model: PathBuf,
        /// The output's name.
        output: String,
        /// Its shape, -1 for a dynamic dimension.
        shape: Vec<i64>,
        /// The layouts it could have had.
        expected: String,
        /// What did not fit.
        reason: String,
    },
    /// The model's output is not a float tensor, or the model has no output.
    #[error("model {model}: {reason}")]
    Output {
        /// The model file.
        model: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The model has more classes than the class map covers.
    #[error(
        "model {model}: output \"{output}\" of shape {shape:?} has {model_classes} classes, but the \
         class map covers {mapped}; set classes.names or classes.model_to_ours"
    )]
    ModelClasses {
        /// The model file.
        model: PathBuf,
        /// The output's name.
        output: String,
        /// Its shape.
        shape: Vec<i64>,
        /// Classes in the output.
        model_classes: usize,
        /// Model classes the map covers.
        mapped: usize,
    },
    /// ONNX Runtime failed while running the model.
    #[error("model {model}: inference failed: {message}")]
    Inference {
        /// The model file.
        model: PathBuf,
        /// ONNX Runtime's message.
        message: String,
    },
    /// The output of a run could not be decoded (its shape changed from what load saw, …).
    #[error("model {model}: output \"{output}\": {source}")]
    Postprocess {
        /// The model file.
        model: PathBuf,
        /// The output's name.
        output: String,
        /// What went wrong.
        source: PerceptionError,
    },
}

/// What one [`Detector::detect`] call found.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectOutput {
    /// Detections in the frame's pixels with our class ids, descending confidence.
    pub detections: Vec<Detection>,
    /// What decoding and NMS did with the candidates.
    pub stats: PostprocessStats,
    /// Time in `Session::run` alone.
    pub inference: Duration,
    /// Time of the whole call: letterbox, inference, decode and NMS.
    pub total: Duration,
}

/// A loaded model, ready to run frames. One session, run from one thread at a time (`detect`
/// takes `&mut self`, as ONNX Runtime's `run` does in `ort`).
pub struct Detector {
    session: Session,
    model: PathBuf,
    input_name: String,
    output_name: String,
    /// Network input (width, height).
    input_size: (u32, u32),
    layout: OutputLayout,
    /// Classes per candidate for YOLOv5/v8, `None` for end-to-end (the class is in each row).
    model_classes: Option<usize>,
    classes: ClassMap,
    nms: NmsConfig,
    /// The letterbox of the last frame size; frames rarely change size.
    letterbox: Option<Letterbox>,
    /// The network input, reused from frame to frame (4.9 MB at 640 × 640).
    input: Vec<f32>,
    /// The last output's shape, reused.
    shape: Vec<usize>,
}

impl std::fmt::Debug for Detector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Detector")
            .field("model", &self.model)
            .field("input", &(&self.input_name, self.input_size))
            .field("output", &(&self.output_name, self.layout, self.model_classes))
            .finish_non_exhaustive()
    }
}

impl Detector {
    /// Loads and checks a model (see the module docs). Starts ONNX Runtime on first use.
    pub fn load(cfg: &DetectorConfig) -> Result<Self, DetectorError> {
        cfg.nms.validate().map_err(PerceptionError::from)?;
        let classes = ClassMap::from_config(&cfg.classes).map_err(PerceptionError::from)?;
        let model = cfg.model.clone();
        if !model.is_file() {
            return Err(DetectorError::ModelNotFound { model });
        }
        let rt = runtime()?;
        let load_err = |message: String| DetectorError::ModelLoad { model: model.clone(), message };
        let session = Session::builder(rt.environment())
            .map_err(|e| load_err(e.to_string()))?
            .with_intra_threads(cfg.threads)
            .map_err(|e| load_err(e.to_string()))?
            // Between frames the pool would spin on a core the rest of the agent needs.
            .with_intra_op_spinning(false)
            .map_err(|e| load_err(e.to_string()))?
            .commit_from_file(&model)
            .map_err(|e| load_err(e.to_string()))?;

        let (input_name, input_size) = check_input(&session, &model, cfg.input_size)?;
        let output = session.outputs().first().ok_or_else(|| DetectorError::Output {
            model: model.clone(),
            reason: "it has no outputs".into(),
        })?;
        let output_name = output.name().to_string();
        let dims = match output.dtype() {
            ValueType::Tensor { ty: TensorElementType::Float32, shape, .. } => shape.to_vec(),
            other => {
                return Err(DetectorError::Output {
                    model,
                    reason: format!(
                        "output \"{output_name}\" is {other}, expected a float32 tensor \
                         (export without --half)"
                    ),
                });
            }
        };
        let mut det = Self {
            session,
            model,
            input_name,
            output_name,
            input_size,
            layout: OutputLayout::YoloV5,
            model_classes: None,
            classes,
            nms: cfg.nms,
            letterbox: None,
            input: Vec::new(),
            shape: Vec::new(),
        };
        let static_shape: Option<Vec<usize>> =
            dims.iter().map(|&d| usize::try_from(d).ok()).collect();
        let shape = match static_shape {
            Some(shape) => shape,
            None => {
                // Rank is known even when sides are not; a rank no layout has fails now.
                if !(2..=3).contains(&dims.len()) {
                    return Err(det.shape_error(&dims, cfg.layout.forced(), "rank must be 2 or 3"));
                }
                det.probe_output_shape()?
            }
        };
        det.resolve_layout(&shape, cfg.layout.forced())?;
        tracing::debug!(model = %det.model.display(), ?det, "detector loaded");
        Ok(det)
    }

    /// Detects objects in one interleaved RGB frame (`width` × `height` × 3 bytes, row-major).
    /// Frames of any size; a buffer of the wrong length is an error.
    pub fn detect(
        &mut self,
        rgb: &[u8],
        width: u32,
        height: u32,
    ) -> Result<DetectOutput, DetectorError> {
        let start = Instant::now();
        let letterbox = match self.letterbox {
            Some(lb) if lb.image_size() == (width, height) => lb,
            _ => {
                let (w, h) = self.input_size;
                let lb = Letterbox::new(width, height, w, h).map_err(PerceptionError::from)?;
                self.letterbox = Some(lb);
                lb
            }
        };
        letterbox.apply_into(rgb, width, height, &mut self.input).map_err(PerceptionError::from)?;
        let (post, inference) = infer(
            &mut self.session,
            &self.model,
            &self.output_name,
            &self.input,
            self.input_size,
            &mut self.shape,
            |shape, data| {
                postprocess(self.layout, data, shape, &letterbox, &self.classes, &self.nms)
            },
        )?;
        let (detections, stats) = post.map_err(|source| DetectorError::Postprocess {
            model: self.model.clone(),
            output: self.output_name.clone(),
            source,
        })?;
        Ok(DetectOutput { detections, stats, inference, total: start.elapsed() })
    }

    /// The model file.
    pub fn model(&self) -> &Path {
        &self.model
    }

    /// Network input `(width, height)`.
    pub fn input_size(&self) -> (u32, u32) {
        self.input_size
    }

    /// The output layout in use.
    pub fn layout(&self) -> OutputLayout {
        self.layout
    }

    /// The model's class count (YOLOv5/v8), `None` for end-to-end outputs (classes per row).
    pub fn model_classes(&self) -> Option<usize> {
        self.model_classes
    }

    /// The class map.
    pub fn classes(&self) -> &ClassMap {
        &self.classes
    }

    /// Names of the model's image input and of the output decoded.
    pub fn io_names(&self) -> (&str, &str) {
        (&self.input_name, &self.output_name)
    }

    /// Runs a grey frame (all padding) to learn a dynamic output's actual shape.
    fn probe_output_shape(&mut self) -> Result<Vec<usize>, DetectorError> {
        let (w, h) = (self.input_size.0 as usize, self.input_size.1 as usize);
        self.input.clear();
        self.input.resize(3 * w * h, f32::from(PAD_VALUE) / 255.0);
        let (shape, _) = infer(
            &mut self.session,
            &self.model,
            &self.output_name,
            &self.input,
            self.input_size,
            &mut self.shape,
            |shape, _| shape.to_vec(),
        )?;
        Ok(shape)
    }

    /// Sets the layout and class count from an actual output shape.
    fn resolve_layout(
        &mut self,
        shape: &[usize],
        forced: Option<OutputLayout>,
    ) -> Result<(), DetectorError> {
        let dims: Vec<i64> = shape.iter().map(|&s| i64::try_from(s).unwrap_or(i64::MAX)).collect();
        // The N ≫ channels rule first; the class map's count only settles what it cannot (a
        // square [1, 85, 85]), since a model may well have fewer classes than the map covers.
        let hint = self.classes.model_classes();
        let layout = OutputLayout::resolve(forced, shape, None)
            .or_else(|e| OutputLayout::resolve(forced, shape, Some(hint)).map_err(|_| e))
            .map_err(|e| self.shape_error(&dims, forced, &decode_reason(&e)))?;
        let (_, nc) =
            layout.check(shape).map_err(|e| self.shape_error(&dims, forced, &decode_reason(&e)))?;
        let model_classes = (layout != OutputLayout::YoloV7EndToEnd).then_some(nc);
        if let Some(nc) = model_classes
            && self.classes.check_model(nc).is_err()
        {
            return Err(DetectorError::ModelClasses {
                model: self.model.clone(),
                output: self.output_name.clone(),
                shape: dims,
                model_classes: nc,
                mapped: self.classes.model_classes(),
            });
        }
        self.layout = layout;
        self.model_classes = model_classes;
        Ok(())
    }

    fn shape_error(
        &self,
        dims: &[i64],
        forced: Option<OutputLayout>,
        reason: &str,
    ) -> DetectorError {
        DetectorError::OutputShape {
            model: self.model.clone(),
            output: self.output_name.clone(),
            shape: dims.to_vec(),
            expected: match forced {
                Some(layout) => format!("{layout} (the layout set in the config)"),
                None => KNOWN_LAYOUTS.to_string(),
            },
            reason: reason.to_string(),
        }
    }
}

/// Runs the session on `input` (CHW, `size` = (width, height)) and hands the output's shape and
/// data to `use_output` while ONNX Runtime still owns them (no copy of what can be 25 200 × 87
/// floats); returns its result and the time in `Session::run`. A free function over the
/// detector's fields, so that `use_output` can borrow the others.
fn infer<R>(
    session: &mut Session,
    model: &Path,
    output_name: &str,
    input: &[f32],
    size: (u32, u32),
    shape_buf: &mut Vec<usize>,
    use_output: impl FnOnce(&[usize], &[f32]) -> R,
) -> Result<(R, Duration), DetectorError> {
    let (w, h) = (size.0 as usize, size.1 as usize);
    let fail = |e: ort::Error| DetectorError::Inference {
        model: model.to_path_buf(),
        message: e.to_string(),
    };
    // A view of the reused buffer: ONNX Runtime reads it in place.
    let tensor = TensorRef::from_array_view(([1usize, 3, h, w], input)).map_err(fail)?;
    let t0 = Instant::now();
    let outputs = session.run(ort::inputs![tensor]).map_err(fail)?;
    let elapsed = t0.elapsed();
    let output_err = |reason: String| DetectorError::Output { model: model.to_path_buf(), reason };
    let value = outputs
        .get(output_name)
        .ok_or_else(|| output_err(format!("the run returned no output \"{output_name}\"")))?;
    let (shape, data) = value
        .try_extract_tensor::<f32>()
        .map_err(|e| output_err(format!("output \"{output_name}\": {e}")))?;
    shape_buf.clear();
    // Actual values' sides are never negative; should one be, 0 makes decode's size check fail.
    shape_buf.extend(shape.iter().map(|&d| usize::try_from(d).unwrap_or(0)));
    Ok((use_output(shape_buf, data), elapsed))
}

/// The reason part of a decode error, without its shape and list of layouts (the detector's
/// message has both already).
fn decode_reason(e: &super::DecodeError) -> String {
    match e {
        super::DecodeError::UnknownLayout { reason, .. }
        | super::DecodeError::LayoutMismatch { reason, .. } => reason.clone(),
        other => other.to_string(),
    }
}

/// Checks for one float32 input `[1 or -1, 3 or -1, H, W]`; returns its name and the network
/// input size (width, height), from the model or, when dynamic, from the config.
fn check_input(
    session: &Session,
    model: &Path,
    configured: Option<[u32; 2]>,
) -> Result<(String, (u32, u32)), DetectorError> {
    let fail = |reason: String| DetectorError::Input { model: model.to_path_buf(), reason };
    let inputs = session.inputs();
    let [input] = inputs else {
        let names: Vec<&str> = inputs.iter().map(|i| i.name()).collect();
        return Err(fail(format!(
            "it has {} inputs {names:?}, expected one image input [1, 3, H, W]",
            inputs.len()
        )));
    };
    let name = input.name().to_string();
    let dims = match input.dtype() {
        ValueType::Tensor { ty: TensorElementType::Float32, shape, .. } => shape.to_vec(),
        other => {
            return Err(fail(format!(
                "input \"{name}\" is {other}, expected a float32 tensor [1, 3, H, W] (export without --half)"
            )));
        }
    };
    let fits = |d: i64, want: i64| d == want || d < 0;
    let &[b, c, h, w] = dims.as_slice() else {
        return Err(fail(format!(
            "input \"{name}\" has shape {dims:?}, expected [1, 3, H, W] (NCHW RGB)"
        )));
    };
    if !fits(b, 1) || !fits(c, 3) {
        return Err(fail(format!(
            "input \"{name}\" has shape {dims:?}, expected [1, 3, H, W] (batch 1, NCHW RGB)"
        )));
    }
    let side = |d: i64| u32::try_from(d).ok().filter(|&s| s > 0);
    let size = match (side(w), side(h), configured) {
        (Some(w), Some(h), None) => (w, h),
        (mw, mh, Some([cw, ch])) => {
            if mw.is_some_and(|m| m != cw) || mh.is_some_and(|m| m != ch) {
                return Err(fail(format!(
                    "input \"{name}\" has shape {dims:?}, but input_size is [{cw}, {ch}] (width, height)"
                )));
            }
            (cw, ch)
        }
        _ => {
            return Err(fail(format!(
                "input \"{name}\" has dynamic shape {dims:?}: set input_size = [width, height] in the \
                 detector config (YOLO exports are usually [{DEFAULT_INPUT_SIZE}, {DEFAULT_INPUT_SIZE}])"
            )));
        }
    };
    // The letterbox's own size check, so that a bad input_size fails at load.
    Letterbox::new(size.0, size.1, size.0, size.1).map_err(PerceptionError::from)?;
    Ok((name, size))
}

#[cfg(test)]
#[path = "detector_tests.rs"]
mod tests;
