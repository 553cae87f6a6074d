//! `perturbation`: replay of an offline (FGSM/PGD) perturbation stored in a PNG.

use std::fs::File;
use std::io::{BufRead, BufReader, Seek};
use std::path::{Path, PathBuf};

use image::{DynamicImage, ImageFormat, ImageReader};

use super::ImageAttackError;
use super::frame::{Change, Meter, RgbFrame};
use super::noise::budget;

/// The stored value of δ = 0: a channel holds 128 + δ.
pub const ZERO_LEVEL: i16 = 128;

/// A perturbation δ, one signed offset per channel per pixel (0–255 units, δ ∈ [−128, 127]),
/// loaded from a PNG whose channels hold 128 + δ.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Perturbation {
    path: PathBuf,
    width: u32,
    height: u32,
    delta: Vec<i16>,
}

impl Perturbation {
    /// Reads the PNG at `path`. Accepted: 8-bit RGB; 8-bit RGBA (alpha ignored, as PIL may
    /// write it); 8-bit grey, with or without alpha (the same δ on all three channels). Any
    /// other file (missing, unreadable, not a PNG, 16-bit) is an error naming `path`.
    pub fn load(path: &Path) -> Result<Perturbation, ImageAttackError> {
        let file = File::open(path).map_err(|e| file_error(path, format!("cannot open: {e}")))?;
        Self::read(BufReader::new(file), path)
    }

    /// [`Self::load`] from PNG bytes in memory; `path` only names them in errors.
    pub fn from_png_bytes(bytes: &[u8], path: &Path) -> Result<Perturbation, ImageAttackError> {
        Self::read(std::io::Cursor::new(bytes), path)
    }

    fn read(reader: impl BufRead + Seek, path: &Path) -> Result<Perturbation, ImageAttackError> {
        // The format is fixed, not guessed: a JPEG's loss would corrupt δ.
        let img = ImageReader::with_format(reader, ImageFormat::Png)
            .decode()
            .map_err(|e| file_error(path, format!("not a readable PNG: {e}")))?;
        let (width, height) = (img.width(), img.height());
        let delta: Vec<i16> = match img {
            DynamicImage::ImageRgb8(b) => b.into_raw().into_iter().map(level).collect(),
            DynamicImage::ImageRgba8(b) => {
                b.into_raw().chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).map(level).collect()
            }
            DynamicImage::ImageLuma8(b) => {
                b.into_raw().into_iter().flat_map(|v| [level(v); 3]).collect()
            }
            DynamicImage::ImageLumaA8(b) => {
                b.into_raw().chunks_exact(2).flat_map(|p| [level(p[0]); 3]).collect()
            }
            other => {
                return Err(file_error(
                    path,
                    format!("is {:?}; 8 bits per channel are needed (128 + δ)", other.color()),
                ));
            }
        };
        Ok(Perturbation { path: path.to_path_buf(), width, height, delta })
    }

    /// A perturbation from δ values directly (`width * height * 3` of them, each in
    /// [−128, 127]; others are clamped); `path` names it in errors.
    pub fn from_delta(
        width: u32,
        height: u32,
        delta: Vec<i16>,
        path: &Path,
    ) -> Result<Perturbation, ImageAttackError> {
        let expected = super::frame::rgb_len(width, height);
        if expected != Some(delta.len()) {
            return Err(file_error(
                path,
                format!("{} values for a {width}x{height} perturbation", delta.len()),
            ));
        }
        let delta = delta.into_iter().map(|d| d.clamp(-ZERO_LEVEL, 255 - ZERO_LEVEL)).collect();
        Ok(Perturbation { path: path.to_path_buf(), width, height, delta })
    }

    /// Where it was read from.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// δ, row-major, three per pixel.
    pub fn delta(&self) -> &[i16] {
        &self.delta
    }

    /// An error unless the perturbation is `width` × `height`.
    pub fn check_size(&self, width: u32, height: u32) -> Result<(), ImageAttackError> {
        if (self.width, self.height) == (width, height) {
            return Ok(());
        }
        Err(ImageAttackError::PerturbationSize {
            path: self.path.clone(),
            got_width: self.width,
            got_height: self.height,
            width,
            height,
        })
    }

    /// Adds δ to every channel, δ first clipped to [−⌊eps⌋, ⌊eps⌋] when `eps` is given, and
    /// clamps to [0, 255]. A frame of another size is an error naming the file, and the frame
    /// is then left as it was.
    pub fn apply(
        &self,
        frame: &mut RgbFrame<'_>,
        eps: Option<f64>,
    ) -> Result<Change, ImageAttackError> {
        self.check_size(frame.width(), frame.height())?;
        let e = eps.map_or(255, budget);
        let mut meter = Meter::default();
        for (px, d) in frame.data_mut().chunks_exact_mut(3).zip(self.delta.chunks_exact(3)) {
            let mut new = [0u8; 3];
            for ((v, &old), &d) in new.iter_mut().zip(px.iter()).zip(d) {
                *v = (i16::from(old) + d.clamp(-e, e)).clamp(0, 255) as u8;
            }
            meter.set(px, new);
        }
        Ok(meter.change)
    }
}

fn level(v: u8) -> i16 {
    i16::from(v) - ZERO_LEVEL
}

fn file_error(path: &Path, reason: String) -> ImageAttackError {
    ImageAttackError::PerturbationFile { path: path.to_path_buf(), reason }
}
