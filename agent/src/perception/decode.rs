//! Decoders for the common YOLO ONNX output layouts, into boxes in network input pixels.
//!
//! | layout | shape | row / column |
//! |---|---|---|
//! | [`OutputLayout::YoloV5`] (YOLOv5, YOLOv7 without NMS) | `[1, N, 5+nc]` | cx, cy, w, h, objectness, nc class scores |
//! | [`OutputLayout::YoloV8`] (YOLOv8, YOLO11) | `[1, 4+nc, N]` | the same without objectness, transposed |
//! | [`OutputLayout::YoloV7EndToEnd`] (`export.py --end2end --max-wh …`) | `[num_det, 7]` | batch, x0, y0, x1, y1, class, score, already NMSed |
//!
//! N (anchors / grid cells: 25 200 or 8 400 at 640 × 640) is always far larger than the channel
//! count 4+nc or 5+nc, which is what [`OutputLayout::detect`] decides on when it is not told the
//! number of classes: `[1, 84, 8400]` is YOLOv8 (8400 ≫ 84), `[1, 25200, 85]` is YOLOv5.
//! A 2-D `[n, 7]` is always end-to-end, and a 3-D shape whose last side is 7 is a two-class
//! YOLOv5/v7 (`[1, 25200, 7]`), never end-to-end. Shapes this cannot settle (`[1, 85, 85]`, or a
//! class-count hint that fits both) are an error or need the layout forced in the config
//! ([`OutputLayout::resolve`]). Not handled: batch > 1, the TensorRT end-to-end export (four
//! outputs), and NMS-free `[1, 300, 6]` heads (YOLOv10/26), which a 1-class YOLOv5 resembles.
//!
//! Bad numbers are never fatal: a row with any NaN or infinite value is dropped and counted in
//! [`DecodeStats`]. A tensor whose size disagrees with its shape is a typed error.

use serde::{Deserialize, Serialize};
use std::fmt;

/// Which YOLO output layout a tensor has. Config names: `yolov5`, `yolov7_end_to_end`, `yolov8`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum OutputLayout {
    /// `[1, N, 5+nc]`: cx, cy, w, h, objectness, class scores (YOLOv5, YOLOv7 without NMS).
    #[serde(rename = "yolov5")]
    YoloV5,
    /// `[num_det, 7]`: batch, x0, y0, x1, y1, class, score, already NMSed (YOLOv7 end-to-end).
    #[serde(rename = "yolov7_end_to_end")]
    YoloV7EndToEnd,
    /// `[1, 4+nc, N]`: cx, cy, w, h, class scores, one column per candidate (YOLOv8, YOLO11).
    #[serde(rename = "yolov8")]
    YoloV8,
}

impl fmt::Display for OutputLayout {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::YoloV5 => "yolov5 [1, N, 5+nc]",
            Self::YoloV7EndToEnd => "yolov7_end_to_end [num_det, 7]",
            Self::YoloV8 => "yolov8 [1, 4+nc, N]",
        })
    }
}

/// Why an output tensor could not be decoded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DecodeError {
    /// The shape fits none of the layouts (or is ambiguous without a forced layout).
    #[error(
        "output shape {shape:?} is none of the YOLO layouts: {reason} (known: [1, N, 5+nc] \
         YOLOv5/v7, [1, 4+nc, N] YOLOv8/11, [num_det, 7] YOLOv7 end-to-end; the layout can be \
         set in the config)"
    )]
    UnknownLayout {
        /// The tensor's shape.
        shape: Vec<usize>,
        /// What did not fit.
        reason: String,
    },
    /// The shape does not fit the layout that was asked for.
    #[error("output shape {shape:?} does not fit layout {layout}: {reason}")]
    LayoutMismatch {
        /// The layout asked for.
        layout: OutputLayout,
        /// The tensor's shape.
        shape: Vec<usize>,
        /// What did not fit.
        reason: String,
    },
    /// The data length is not the product of the shape.
    #[error("output shape {shape:?} holds {expected} values, but the tensor has {got}")]
    SizeMismatch {
        /// The tensor's shape.
        shape: Vec<usize>,
        /// Product of the shape (`usize::MAX` when it overflows).
        expected: usize,
        /// `data.len()`.
        got: usize,
    },
    /// The confidence threshold is NaN or infinite.
    #[error("confidence threshold {0} is not a finite number")]
    BadThreshold(f32),
}

/// One candidate box as the network gave it, in network input pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawDetection {
    /// Class index (the model's until remapped, see `ClassMap::remap`).
    pub class: u32,
    /// Score: objectness × class score (YOLOv5), class score (YOLOv8), or the exported score.
    pub score: f32,
    /// Left.
    pub x0: f32,
    /// Top.
    pub y0: f32,
    /// Right.
    pub x1: f32,
    /// Bottom.
    pub y1: f32,
}

/// What decoding did with the rows of one tensor; every row is counted once.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DecodeStats {
    /// Candidate rows in the tensor.
    pub rows: usize,
    /// Rows with a NaN or infinite value, dropped.
    pub non_finite: usize,
    /// Rows at or below the confidence threshold.
    pub below_threshold: usize,
    /// End-to-end rows of an image other than batch 0.
    pub other_batch: usize,
    /// End-to-end rows whose class is not a whole number in `u32`.
    pub bad_class: usize,
    /// Rows returned.
    pub kept: usize,
}

impl OutputLayout {
    /// The layout of an output of this shape. `num_classes_hint` (the class count the config
    /// expects the model to have) settles the YOLOv5/YOLOv8 choice exactly; without it the
    /// larger of the last two sides is taken as N (see the module docs).
    pub fn detect(shape: &[usize], num_classes_hint: Option<usize>) -> Result<Self, DecodeError> {
        // Re-checked so that what `detect` accepts `decode` accepts (a hint of 0 classes).
        Self::guess(shape, num_classes_hint).and_then(|l| l.check(shape).map(|_| l))
    }

    fn guess(shape: &[usize], num_classes_hint: Option<usize>) -> Result<Self, DecodeError> {
        let unknown = |reason: String| DecodeError::UnknownLayout { shape: shape.to_vec(), reason };
        match *shape {
            [_, 7] => Ok(Self::YoloV7EndToEnd),
            [_, c] => Err(unknown(format!("a 2-D output must be [num_det, 7], not {c} columns"))),
            [1, a, b] => {
                let (v5, v8) = match num_classes_hint {
                    Some(nc) => (Some(b) == nc.checked_add(5), Some(a) == nc.checked_add(4)),
                    // N (the larger side) must exceed the channels, and there is ≥ 1 class.
                    None => (b >= 6 && a > b, a >= 5 && b > a),
                };
                match (v5, v8) {
                    (true, false) => Ok(Self::YoloV5),
                    (false, true) => Ok(Self::YoloV8),
                    (true, true) if a > b => Ok(Self::YoloV5),
                    (true, true) if b > a => Ok(Self::YoloV8),
                    _ => Err(unknown(match num_classes_hint {
                        Some(nc) => format!(
                            "with {nc} classes expected [1, N, {}] or [1, {}, N]",
                            nc.saturating_add(5),
                            nc.saturating_add(4)
                        ),
                        None if a == b => "both sides are equal, so N cannot be told from \
                                           the channels"
                            .to_string(),
                        None => format!(
                            "taking the larger side {} as N leaves {} channels, too few for a \
                             box and one class",
                            a.max(b),
                            a.min(b)
                        ),
                    })),
                }
            }
            [b, _, _] => Err(unknown(format!("batch of {b}; only batch 1 is supported"))),
            _ => Err(unknown(format!("rank {}; expected 2 or 3", shape.len()))),
        }
    }

    /// The layout forced by the config, checked against the shape, or else [`Self::detect`].
    pub fn resolve(
        forced: Option<Self>,
        shape: &[usize],
        num_classes_hint: Option<usize>,
    ) -> Result<Self, DecodeError> {
        match forced {
            Some(layout) => layout.check(shape).map(|_| layout),
            None => Self::detect(shape, num_classes_hint),
        }
    }

    /// Checks that a shape fits this layout; returns (candidates, classes), classes 0 for
    /// end-to-end (the class is in each row).
    pub fn check(self, shape: &[usize]) -> Result<(usize, usize), DecodeError> {
        let mismatch = |reason: String| DecodeError::LayoutMismatch {
            layout: self,
            shape: shape.to_vec(),
            reason,
        };
        match (self, shape) {
            (Self::YoloV7EndToEnd, &[n, 7]) => Ok((n, 0)),
            (Self::YoloV7EndToEnd, _) => Err(mismatch("expected [num_det, 7]".into())),
            (Self::YoloV5 | Self::YoloV8, &[b, _, _]) if b != 1 => {
                Err(mismatch(format!("batch of {b}; only batch 1 is supported")))
            }
            (Self::YoloV5, &[1, n, c]) if c >= 6 => Ok((n, c - 5)),
            (Self::YoloV8, &[1, c, n]) if c >= 5 => Ok((n, c - 4)),
            (Self::YoloV5 | Self::YoloV8, &[1, _, _]) => {
                Err(mismatch("too few channels for a box and one class".into()))
            }
            _ => Err(mismatch(format!("rank {}; expected 3", shape.len()))),
        }
    }
}

/// Decodes one output tensor (`data` row-major in `shape`) into the candidates whose score is
/// above `conf_threshold` (strictly, as YOLO's `non_max_suppression`), in tensor order. Per
/// candidate only the best class is kept (lowest index on ties), YOLO's `multi_label=False`.
pub fn decode(
    layout: OutputLayout,
    data: &[f32],
    shape: &[usize],
    conf_threshold: f32,
) -> Result<(Vec<RawDetection>, DecodeStats), DecodeError> {
    if !conf_threshold.is_finite() {
        return Err(DecodeError::BadThreshold(conf_threshold));
    }
    let (n, nc) = layout.check(shape)?;
    let expected = shape.iter().try_fold(1usize, |p, &s| p.checked_mul(s)).unwrap_or(usize::MAX);
    if data.len() != expected {
        return Err(DecodeError::SizeMismatch { shape: shape.to_vec(), expected, got: data.len() });
    }
    let mut stats = DecodeStats { rows: n, ..DecodeStats::default() };
    let mut out = Vec::new();
    match layout {
        OutputLayout::YoloV5 => {
            let stride = 5 + nc;
            for row in data.chunks_exact(stride) {
                let (obj, classes) = (row[4], &row[5..]);
                let best = best_class(classes.iter().copied());
                let cand = best.map(|(c, s)| (c, obj * s, [row[0], row[1], row[2], row[3]]));
                push(&mut out, &mut stats, row.iter().all(|v| v.is_finite()), cand, conf_threshold);
            }
        }
        OutputLayout::YoloV8 => {
            // Channel-major: value of channel k for candidate i is data[k·N + i].
            let at = |k: usize, i: usize| data[k * n + i];
            for i in 0..n {
                let finite = (0..4 + nc).all(|k| at(k, i).is_finite());
                let best = best_class((4..4 + nc).map(|k| at(k, i)));
                let cand = best.map(|(c, s)| (c, s, [at(0, i), at(1, i), at(2, i), at(3, i)]));
                push(&mut out, &mut stats, finite, cand, conf_threshold);
            }
        }
        OutputLayout::YoloV7EndToEnd => {
            for row in data.chunks_exact(7) {
                let &[batch, x0, y0, x1, y1, class, score] = row else { continue };
                if !row.iter().all(|v| v.is_finite()) {
                    stats.non_finite += 1;
                } else if batch != 0.0 {
                    stats.other_batch += 1;
                } else if class < 0.0 || class.fract() != 0.0 || class >= u32::MAX as f32 {
                    stats.bad_class += 1;
                } else if score <= conf_threshold {
                    stats.below_threshold += 1;
                } else {
                    // A whole number in range by the test above.
                    out.push(RawDetection { class: class as u32, score, x0, y0, x1, y1 });
                }
            }
        }
    }
    stats.kept = out.len();
    Ok((out, stats))
}

/// Index and value of the largest score, first on ties; `None` for no classes.
fn best_class(scores: impl Iterator<Item = f32>) -> Option<(usize, f32)> {
    scores.enumerate().fold(None, |best, (i, s)| match best {
        Some((_, b)) if s <= b => best,
        _ => Some((i, s)),
    })
}

/// Counts a YOLOv5/v8 candidate (class, score, cx cy w h) and keeps it when it passes.
fn push(
    out: &mut Vec<RawDetection>,
    stats: &mut DecodeStats,
    finite: bool,
    cand: Option<(usize, f32, [f32; 4])>,
    conf_threshold: f32,
) {
    // `check` guarantees ≥ 1 class, so `cand` is only `None` for a class-less row, counted as
    // below threshold (it has no score at all).
    match cand {
        _ if !finite => stats.non_finite += 1,
        Some((class, score, [cx, cy, w, h])) if score > conf_threshold => {
            out.push(RawDetection {
                class: u32::try_from(class).unwrap_or(u32::MAX),
                score,
                x0: cx - w / 2.0,
                y0: cy - h / 2.0,
                x1: cx + w / 2.0,
                y1: cy + h / 2.0,
            });
        }
        _ => stats.below_threshold += 1,
    }
}

#[cfg(test)]
#[path = "decode_tests.rs"]
mod tests;
