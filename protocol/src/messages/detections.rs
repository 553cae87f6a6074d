//! `<robot>/detections`: the detector's (or the attacker's) boxes for one frame.

use serde::{Deserialize, Serialize};

use super::impl_message;
use crate::{Header, Topic};

/// One detected box. Values travel as they are: NaN, infinities, negative sizes and
/// out-of-range confidences survive the wire bit for bit; judging them is the estimator's job.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Detection {
    /// Class index (0-79 COCO, 80 drone, 81 jackal-UGV).
    pub class: u16,
    /// Confidence, nominally in [0, 1].
    pub conf: f64,
    /// Box as `[centre x, centre y, width, height]` in pixels.
    pub xywh: [f64; 4],
}

/// The boxes found in one frame (key `advswarm/<swarm>/<robot>/detections`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Detections {
    /// Common header; `robot` is the robot whose camera saw the frame.
    pub header: Header,
    /// Width in pixels of the image the boxes refer to.
    pub image_width: u32,
    /// Height in pixels of the image the boxes refer to.
    pub image_height: u32,
    /// The boxes, in detector order.
    #[serde(default)]
    pub boxes: Vec<Detection>,
}

impl_message!(Detections, Topic::Detections);
