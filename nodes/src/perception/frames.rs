//! Camera frames on the bus: an RGB8 buffer into a [`CameraFrame`]'s [`Image`] (raw or JPEG)
//! and back, with errors that say what was wrong with a frame from outside.

use super::FrameEncoding;
use advswarm_protocol::{CameraFrame, Image, ImageEncoding};

/// Why a frame's image could not be used.
#[derive(Debug, thiserror::Error)]
pub enum FrameError {
    /// The frame carries no image (an oracle-only simulator, or a camera without video).
    #[error("the frame has no image")]
    NoImage,
    /// Raw RGB8 bytes of the wrong length for the frame's size.
    #[error("rgb8 image of {width}x{height} needs {expected} bytes, got {got}")]
    RawLength {
        /// Frame width.
        width: u32,
        /// Frame height.
        height: u32,
        /// width × height × 3.
        expected: usize,
        /// Bytes received.
        got: usize,
    },
    /// The JPEG did not decode, or decoded to another size than the frame says.
    #[error("jpeg image: {0}")]
    Jpeg(String),
    /// The frame's size is zero or absurd.
    #[error("frame size {0}x{1} is out of range")]
    Size(u32, u32),
}

/// Largest frame side accepted from the bus, pixels (a 4K camera fits).
pub const MAX_SIDE: u32 = 8192;

/// Wraps an RGB8 buffer as an [`Image`] in the chosen encoding.
pub fn encode(
    rgb: Vec<u8>,
    width: u32,
    height: u32,
    enc: FrameEncoding,
    quality: u8,
) -> Result<Image, FrameError> {
    match enc {
        FrameEncoding::Rgb8 => Ok(Image { encoding: ImageEncoding::Rgb8, data: rgb.into() }),
        FrameEncoding::Jpeg => {
            let mut out = Vec::with_capacity(rgb.len() / 10);
            image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
                .encode(&rgb, width, height, image::ExtendedColorType::Rgb8)
                .map_err(|e| FrameError::Jpeg(e.to_string()))?;
            Ok(Image { encoding: ImageEncoding::Jpeg, data: out.into() })
        }
    }
}

/// The frame's pixels as RGB8 of the frame's size: borrowed when raw, decoded into `scratch`
/// when JPEG.
pub fn rgb8<'a>(frame: &'a CameraFrame, scratch: &'a mut Vec<u8>) -> Result<&'a [u8], FrameError> {
    let (w, h) = (frame.width, frame.height);
    if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
        return Err(FrameError::Size(w, h));
    }
    let image = frame.image.as_ref().ok_or(FrameError::NoImage)?;
    let expected = w as usize * h as usize * 3;
    match image.encoding {
        ImageEncoding::Rgb8 => {
            if image.data.len() != expected {
                return Err(FrameError::RawLength {
                    width: w,
                    height: h,
                    expected,
                    got: image.data.len(),
                });
            }
            Ok(&image.data)
        }
        ImageEncoding::Jpeg => {
            let decoded =
                image::load_from_memory_with_format(&image.data, image::ImageFormat::Jpeg)
                    .map_err(|e| FrameError::Jpeg(e.to_string()))?
                    .into_rgb8();
            if decoded.dimensions() != (w, h) {
                let (dw, dh) = decoded.dimensions();
                return Err(FrameError::Jpeg(format!("decoded {dw}x{dh}, the frame says {w}x{h}")));
            }
            *scratch = decoded.into_raw();
            Ok(scratch)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use advswarm_protocol::{Header, RobotId, SwarmName};

    fn frame(image: Option<Image>, w: u32, h: u32) -> CameraFrame {
        let header = Header::new(
            SwarmName::new("s").expect("name"),
            RobotId::new("r1").expect("name"),
            3,
            0,
        );
        CameraFrame { header, width: w, height: h, image, oracle_boxes: Vec::new() }
    }

    fn gradient(w: u32, h: u32) -> Vec<u8> {
        (0..w * h * 3).map(|i| ((i / 3) % w * 255 / w) as u8).collect()
    }

    #[test]
    fn raw_round_trip_is_exact_and_jpeg_is_close() {
        let rgb = gradient(64, 48);
        let raw = encode(rgb.clone(), 64, 48, FrameEncoding::Rgb8, 90).expect("raw");
        let f = frame(Some(raw), 64, 48);
        let mut scratch = Vec::new();
        assert_eq!(rgb8(&f, &mut scratch).expect("decodes"), &rgb[..]);
        let jpeg = encode(rgb.clone(), 64, 48, FrameEncoding::Jpeg, 90).expect("jpeg");
        assert!(jpeg.data.len() < rgb.len() / 4, "compressed: {}", jpeg.data.len());
        let f = frame(Some(jpeg), 64, 48);
        let back = rgb8(&f, &mut scratch).expect("decodes");
        let worst = back.iter().zip(&rgb).map(|(a, b)| a.abs_diff(*b)).max().unwrap_or(0);
        assert!(worst <= 12, "jpeg at quality 90 stays within 12 levels, got {worst}");
    }

    #[test]
    fn bad_frames_are_errors() {
        let mut scratch = Vec::new();
        let short = Image { encoding: ImageEncoding::Rgb8, data: vec![0; 10].into() };
        let err = rgb8(&frame(Some(short), 64, 48), &mut scratch).unwrap_err();
        assert!(err.to_string().contains("needs 9216 bytes, got 10"), "{err}");
        assert!(matches!(rgb8(&frame(None, 64, 48), &mut scratch), Err(FrameError::NoImage)));
        let junk = Image { encoding: ImageEncoding::Jpeg, data: b"not a jpeg".to_vec().into() };
        assert!(matches!(rgb8(&frame(Some(junk), 64, 48), &mut scratch), Err(FrameError::Jpeg(_))));
        let jpeg = encode(gradient(64, 48), 64, 48, FrameEncoding::Jpeg, 90).expect("jpeg");
        let err = rgb8(&frame(Some(jpeg), 32, 48), &mut scratch).unwrap_err();
        assert!(err.to_string().contains("decoded 64x48"), "{err}");
        assert!(matches!(rgb8(&frame(None, 0, 48), &mut scratch), Err(FrameError::Size(0, 48))));
    }
}
