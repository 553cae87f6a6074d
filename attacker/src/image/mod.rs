//! Image-level attacks: the pixels of a target's camera frames are changed so that the agent's
//! own learned detector misses the landmark or hallucinates copies of it (DESIGN.md, "Attack
//! model", image-level).
//!
//! The attacks are pure functions on an RGB8 buffer ([`RgbFrame`]) and the frame's oracle boxes,
//! each returning what it did ([`Change`]: pixels changed, L∞ and L2 of the change, plus its own
//! counts) for the attack log:
//! - [`apply_noise`]: bounded noise, L∞ ≤ ⌊eps⌋ (uniform or sign), clamped to [0, 255];
//! - [`occlude`]: a grey or noise patch over a fraction of the target's box;
//! - [`paste`]: b bilinear-resized copies of the target's box region at boxes derived as the
//!   detection-level spurious model derives its boxes;
//! - [`Perturbation::apply`]: an offline FGSM/PGD δ replayed from a PNG (128 + δ per channel).
//!
//! [`ImageTamper`] runs the configured ones (`[attack.image.*]`, see
//! [`ImageConfig`](crate::ImageConfig)) on one target's frames, each with its own Bin(n, p)
//! schedule and window; [`decode_rgb`] and [`encode_rgb`] convert the protocol's
//! [`Image`](advswarm_protocol::Image) (raw RGB8 or JPEG) to and from the buffer.
//!
//! Randomness: each image model has its own ChaCha8 generator keyed by (seed, robot index,
//! model), positioned per tick at ChaCha stream = tick, exactly as the detection-level models
//! are (see [`crate::schedule`]); a tick replayed therefore changes the same pixels by the same
//! amounts, whatever happened at earlier ticks.

mod codec;
mod frame;
mod noise;
mod occlusion;
mod paste;
mod perturbation;
mod pipeline;

pub use codec::{JPEG_QUALITY, decode_rgb, encode_rgb};
pub use frame::{Change, PixelRect, RgbFrame, target_box};
pub use noise::apply_noise;
pub use occlusion::{OcclusionReport, occlude};
pub use paste::{PasteReport, paste};
pub use perturbation::Perturbation;
pub use pipeline::{ActiveImageModels, ImageOutcome, ImageTamper};

use std::path::PathBuf;

use crate::AttackError;

/// Model ids of the image models' random streams (see `schedule::model_rng`). They start at
/// 0x100, well clear of the detection-level ids (1, 2, ...), so that adding a model of either
/// kind never makes two models share a stream.
pub(crate) mod image_model_id {
    pub const NOISE_SCHEDULE: u64 = 0x100;
    pub const NOISE_DRAWS: u64 = 0x101;
    pub const OCCLUSION_SCHEDULE: u64 = 0x102;
    pub const OCCLUSION_DRAWS: u64 = 0x103;
    pub const PASTE_SCHEDULE: u64 = 0x104;
    pub const PASTE_CORNERS: u64 = 0x105;
    pub const PERTURBATION_SCHEDULE: u64 = 0x106;
}

/// What can go wrong with an image attack: a bad configuration, the perturbation file, or an
/// image that does not decode into the size its frame announces.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageAttackError {
    /// A bad `[attack]` value (the message names the field).
    #[error(transparent)]
    Config(#[from] AttackError),
    /// The perturbation PNG is missing, unreadable, not a PNG or not 8-bit.
    #[error("attack.image.perturbation.file {}: {reason}", path.display())]
    PerturbationFile {
        /// The file as configured.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// The perturbation PNG's size is not the frame's.
    #[error(
        "attack.image.perturbation.file {}: the perturbation is {got_width}x{got_height} pixels \
         but the camera frame is {width}x{height}",
        path.display()
    )]
    PerturbationSize {
        /// The file as configured.
        path: PathBuf,
        /// The PNG's width.
        got_width: u32,
        /// The PNG's height.
        got_height: u32,
        /// The frame's width.
        width: u32,
        /// The frame's height.
        height: u32,
    },
    /// An RGB8 buffer whose length is not width × height × 3.
    #[error("an RGB8 image of {width}x{height} needs {expected} bytes, got {got}")]
    BufferSize {
        /// Announced width.
        width: u32,
        /// Announced height.
        height: u32,
        /// width × height × 3 (`u64::MAX` when that overflows).
        expected: u64,
        /// Bytes present.
        got: u64,
    },
    /// A JPEG that does not decode, or decodes to another size than its frame announces.
    #[error("undecodable {encoding} image: {reason}")]
    Decode {
        /// `"jpeg"` or `"rgb8"`.
        encoding: &'static str,
        /// Why.
        reason: String,
    },
    /// The attacked image could not be encoded again.
    #[error("cannot encode the attacked image as {encoding}: {reason}")]
    Encode {
        /// `"jpeg"` or `"rgb8"`.
        encoding: &'static str,
        /// Why.
        reason: String,
    },
}
