//! `<robot>/camera`: one camera frame, with an optional image and the oracle camera's boxes.

use serde::{Deserialize, Serialize};

use super::{Detection, impl_message};
use crate::{Header, Topic};

/// How [`Image::data`] is encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImageEncoding {
    /// Raw 8-bit RGB, row-major, `width * height * 3` bytes, no padding (`"rgb8"` on the wire).
    Rgb8,
    /// A JPEG file (`"jpeg"` on the wire).
    Jpeg,
}

/// Image bytes and their encoding.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Image {
    /// Encoding of `data`.
    pub encoding: ImageEncoding,
    /// The encoded image, a CBOR byte string on the wire. A shared buffer: a frame cloned to be
    /// kept, resent or handed to another task costs a reference count, not a megabyte.
    #[serde(with = "super::shared_bytes")]
    pub data: bytes::Bytes,
}

/// A camera frame (key `advswarm/<swarm>/<robot>/camera`), from the simulator or a Tello bridge.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraFrame {
    /// Common header; `robot` is the robot whose camera this is.
    pub header: Header,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// The image, if rendered (the oracle-only simulation sends none).
    pub image: Option<Image>,
    /// Boxes projected by the simulator's oracle camera (empty for a real camera).
    #[serde(default)]
    pub oracle_boxes: Vec<Detection>,
}

impl_message!(CameraFrame, Topic::Camera);
