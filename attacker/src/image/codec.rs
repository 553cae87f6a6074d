//! The protocol's camera images ([`Image`]: raw RGB8 or JPEG) to and from an RGB8 buffer.

use std::io::Cursor;

use advswarm_protocol::{Image, ImageEncoding};
use image::codecs::jpeg::JpegEncoder;
use image::{ExtendedColorType, ImageFormat, ImageReader};

use super::ImageAttackError;
use super::frame::rgb_len;

/// JPEG quality of re-encoded frames (a JPEG input is sent on as a JPEG).
pub const JPEG_QUALITY: u8 = 90;

fn name(encoding: ImageEncoding) -> &'static str {
    match encoding {
        ImageEncoding::Rgb8 => "rgb8",
        ImageEncoding::Jpeg => "jpeg",
    }
}

/// Decodes `image` into `width * height * 3` RGB8 bytes. Raw RGB8 must have exactly that
/// length; a JPEG must decode to `width` × `height` (grey or CMYK JPEGs are converted to RGB).
/// The image crate's default limits apply, so a forged header cannot ask for gigabytes.
pub fn decode_rgb(image: &Image, width: u32, height: u32) -> Result<Vec<u8>, ImageAttackError> {
    let bad = |reason: String| ImageAttackError::Decode { encoding: name(image.encoding), reason };
    let expected = rgb_len(width, height);
    match image.encoding {
        ImageEncoding::Rgb8 => {
            if expected != Some(image.data.len()) {
                return Err(bad(format!(
                    "{} bytes for a {width}x{height} frame ({} expected)",
                    image.data.len(),
                    expected.map_or("too many".to_string(), |n| n.to_string())
                )));
            }
            Ok(image.data.to_vec())
        }
        ImageEncoding::Jpeg => {
            let img = ImageReader::with_format(Cursor::new(&image.data), ImageFormat::Jpeg)
                .decode()
                .map_err(|e| bad(e.to_string()))?;
            if (img.width(), img.height()) != (width, height) {
                return Err(bad(format!(
                    "the JPEG is {}x{} but its frame says {width}x{height}",
                    img.width(),
                    img.height()
                )));
            }
            Ok(img.into_rgb8().into_raw())
        }
    }
}

/// Encodes RGB8 bytes of a `width` × `height` frame as `encoding` (JPEG at [`JPEG_QUALITY`]).
/// Deterministic: the same pixels give the same bytes.
pub fn encode_rgb(
    rgb: &[u8],
    width: u32,
    height: u32,
    encoding: ImageEncoding,
) -> Result<Image, ImageAttackError> {
    let bad = |reason: String| ImageAttackError::Encode { encoding: name(encoding), reason };
    if rgb_len(width, height) != Some(rgb.len()) {
        return Err(bad(format!("{} bytes for a {width}x{height} frame", rgb.len())));
    }
    let data = match encoding {
        ImageEncoding::Rgb8 => rgb.to_vec(),
        ImageEncoding::Jpeg => {
            let mut out = Vec::new();
            JpegEncoder::new_with_quality(&mut out, JPEG_QUALITY)
                .encode(rgb, width, height, ExtendedColorType::Rgb8)
                .map_err(|e| bad(e.to_string()))?;
            out
        }
    };
    Ok(Image { encoding, data: data.into() })
}
