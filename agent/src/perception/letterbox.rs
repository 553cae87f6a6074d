//! Letterbox preprocessing: an image of any size into the detector's fixed input, aspect ratio kept.
//!
//! The geometry is YOLOv5/v7/v8's `letterbox(auto=False, scaleFill=False, scaleup=True)`: one
//! scale r = min(W/w, H/h) for both axes, the resized image (round(w·r) × round(h·r), Python's
//! round-half-to-even) centred, and the remainder filled with grey 114. When the padding of an
//! axis is odd, the extra pixel goes right/bottom, as YOLO's `round(d ∓ 0.1)` does.
//!
//! The resize is bilinear with half-pixel centres, the sampling of OpenCV's `INTER_LINEAR`
//! (what YOLO uses), computed in floating point: values differ from cv2's by at most cv2's
//! rounding to 8 bits (½/255). Like cv2, it does not low-pass when shrinking.
//!
//! Boxes go back with [`Letterbox::unmap`], which uses the scales the resize really applied
//! (round(w·r)/w and round(h·r)/h, not r) and the integer pads the pixels were really placed at,
//! so a box maps back to exactly where it was drawn; YOLO's `scale_boxes` uses r and the
//! fractional pad, up to half a pixel away.

/// YOLO's usual network input side (640 × 640).
pub const DEFAULT_INPUT_SIZE: u32 = 640;

/// YOLO's padding grey, per channel, before normalisation to [0, 1].
pub const PAD_VALUE: u8 = 114;

/// Sides above this are rejected: they would be a misconfiguration, and they keep every buffer
/// size product far from overflow.
const MAX_SIDE: u32 = 1 << 15;

/// A letterbox geometry or input buffer that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LetterboxError {
    /// A side is 0 or larger than 32768.
    #[error("letterbox {what} size {width}x{height} is invalid: each side must be in 1..=32768")]
    BadSize {
        /// "image" or "network input".
        what: &'static str,
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
    /// `apply` got an image of another size than the letterbox was built for.
    #[error(
        "letterbox built for a {expected_w}x{expected_h} image was given a {got_w}x{got_h} one"
    )]
    ImageSize {
        /// Width the letterbox was built for.
        expected_w: u32,
        /// Height the letterbox was built for.
        expected_h: u32,
        /// Width given.
        got_w: u32,
        /// Height given.
        got_h: u32,
    },
    /// The RGB buffer is not width × height × 3 bytes.
    #[error("RGB buffer of a {width}x{height} image must be {expected} bytes, got {got}")]
    BufferLength {
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
        /// width × height × 3.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
}

/// How an image of one size is fitted into the network input, and back.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Letterbox {
    image_w: u32,
    image_h: u32,
    input_w: u32,
    input_h: u32,
    scale: f64,
    resized_w: u32,
    resized_h: u32,
    pad_left: u32,
    pad_top: u32,
}

fn check_size(what: &'static str, width: u32, height: u32) -> Result<(), LetterboxError> {
    let ok = |s: u32| (1..=MAX_SIDE).contains(&s);
    if ok(width) && ok(height) {
        Ok(())
    } else {
        Err(LetterboxError::BadSize { what, width, height })
    }
}

impl Letterbox {
    /// The geometry that fits an `image_w` × `image_h` image into an `input_w` × `input_h`
    /// network input.
    pub fn new(
        image_w: u32,
        image_h: u32,
        input_w: u32,
        input_h: u32,
    ) -> Result<Self, LetterboxError> {
        check_size("image", image_w, image_h)?;
        check_size("network input", input_w, input_h)?;
        let scale =
            (f64::from(input_w) / f64::from(image_w)).min(f64::from(input_h) / f64::from(image_h));
        // Python's round() is half-to-even; the clamp only guards against the product landing a
        // hair outside [1, input] (it cannot exceed input by more than rounding).
        let side =
            |s: u32, max: u32| ((f64::from(s) * scale).round_ties_even() as u32).clamp(1, max);
        let resized_w = side(image_w, input_w);
        let resized_h = side(image_h, input_h);
        Ok(Self {
            image_w,
            image_h,
            input_w,
            input_h,
            scale,
            resized_w,
            resized_h,
            pad_left: (input_w - resized_w) / 2,
            pad_top: (input_h - resized_h) / 2,
        })
    }

    /// The geometry for YOLO's default 640 × 640 input.
    pub fn with_default_input(image_w: u32, image_h: u32) -> Result<Self, LetterboxError> {
        Self::new(image_w, image_h, DEFAULT_INPUT_SIZE, DEFAULT_INPUT_SIZE)
    }

    /// The uniform scale r = min(W/w, H/h) (network pixels per image pixel).
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// (left, top) padding in network pixels; right and bottom get the rest.
    pub fn pad(&self) -> (u32, u32) {
        (self.pad_left, self.pad_top)
    }

    /// Size of the resized image inside the network input.
    pub fn resized_size(&self) -> (u32, u32) {
        (self.resized_w, self.resized_h)
    }

    /// Size of the image this letterbox was built for.
    pub fn image_size(&self) -> (u32, u32) {
        (self.image_w, self.image_h)
    }

    /// Size of the network input.
    pub fn input_size(&self) -> (u32, u32) {
        (self.input_w, self.input_h)
    }

    /// The network input for an interleaved RGB image (`w` × `h` × 3 bytes, row-major): CHW
    /// float32 in [0, 1], channel order kept (R plane first for RGB input).
    pub fn apply(&self, rgb: &[u8], w: u32, h: u32) -> Result<Vec<f32>, LetterboxError> {
        let mut out = Vec::new();
        self.apply_into(rgb, w, h, &mut out)?;
        Ok(out)
    }

    /// [`Letterbox::apply`] into a buffer that is reused from frame to frame (one 640 × 640 input
    /// is 4.9 MB). On error `out` is left unchanged.
    pub fn apply_into(
        &self,
        rgb: &[u8],
        w: u32,
        h: u32,
        out: &mut Vec<f32>,
    ) -> Result<(), LetterboxError> {
        if (w, h) != (self.image_w, self.image_h) {
            return Err(LetterboxError::ImageSize {
                expected_w: self.image_w,
                expected_h: self.image_h,
                got_w: w,
                got_h: h,
            });
        }
        // Sides are ≤ 2^15, so these products fit in usize on 64-bit (and 32-bit: 3·2^30).
        let (iw, ih) = (w as usize, h as usize);
        let expected = iw * ih * 3;
        if rgb.len() != expected {
            return Err(LetterboxError::BufferLength {
                width: w,
                height: h,
                expected,
                got: rgb.len(),
            });
        }
        let (nw, nh) = (self.input_w as usize, self.input_h as usize);
        let plane = nw * nh;
        out.clear();
        out.resize(3 * plane, f32::from(PAD_VALUE) / 255.0);

        let xs = taps(self.resized_w, iw);
        let ys = taps(self.resized_h, ih);
        let (left, top) = (self.pad_left as usize, self.pad_top as usize);
        let halving = |t: &[(usize, usize, f32)]| {
            t.iter().enumerate().all(|(d, &(i0, i1, f))| i0 == 2 * d && i1 == i0 + 1 && f == 0.5)
        };
        if halving(&xs) && halving(&ys) {
            halve(rgb, iw, (nw, nh), (left, top), (xs.len(), ys.len()), out);
            return Ok(());
        }
        for (dy, &(y0, y1, fy)) in ys.iter().enumerate() {
            let row0 = &rgb[y0 * iw * 3..(y0 + 1) * iw * 3];
            let row1 = &rgb[y1 * iw * 3..(y1 + 1) * iw * 3];
            let base = (top + dy) * nw + left;
            for (dx, &(x0, x1, fx)) in xs.iter().enumerate() {
                for c in 0..3 {
                    let p = |row: &[u8], x: usize| f32::from(row[x * 3 + c]);
                    let top_v = p(row0, x0) + (p(row0, x1) - p(row0, x0)) * fx;
                    let bot_v = p(row1, x0) + (p(row1, x1) - p(row1, x0)) * fx;
                    out[c * plane + base + dx] = (top_v + (bot_v - top_v) * fy) / 255.0;
                }
            }
        }
        Ok(())
    }

    /// A box `[x0, y0, x1, y1]` in image pixels to network input pixels (no clipping).
    pub fn map(&self, xyxy: [f64; 4]) -> [f64; 4] {
        let (rw, rh, iw, ih) = self.sides();
        let (l, t) = (f64::from(self.pad_left), f64::from(self.pad_top));
        // Multiply before dividing so that whole pixels map exactly (96 · 640 / 960 = 64).
        let x = |v: f64| v * rw / iw + l;
        let y = |v: f64| v * rh / ih + t;
        [x(xyxy[0]), y(xyxy[1]), x(xyxy[2]), y(xyxy[3])]
    }

    /// A box `[x0, y0, x1, y1]` in network input pixels back to image pixels: the padding and
    /// scale undone, then clipped to the image (`[0, w] × [0, h]`, as YOLO's `clip_boxes`). A box
    /// wholly inside the padding comes back with zero width or height; NaN stays NaN.
    pub fn unmap(&self, xyxy: [f32; 4]) -> [f64; 4] {
        let (rw, rh, iw, ih) = self.sides();
        let (l, t) = (f64::from(self.pad_left), f64::from(self.pad_top));
        // f64::clamp passes NaN through and panics only for a NaN or inverted range, which
        // [0, w] with w ≥ 1 never is.
        let x = |v: f32| ((f64::from(v) - l) * iw / rw).clamp(0.0, iw);
        let y = |v: f32| ((f64::from(v) - t) * ih / rh).clamp(0.0, ih);
        [x(xyxy[0]), y(xyxy[1]), x(xyxy[2]), y(xyxy[3])]
    }

    /// Resized and image sides as f64: the resize really scales by resized / image per axis.
    fn sides(&self) -> (f64, f64, f64, f64) {
        (
            f64::from(self.resized_w),
            f64::from(self.resized_h),
            f64::from(self.image_w),
            f64::from(self.image_h),
        )
    }
}

/// Bilinear taps for each of `dst` output positions along one axis of `src` pixels: (lower source
/// index, upper source index, weight of the upper). Half-pixel centres, clamped at the borders
/// as cv2 does; the scale is dst / src, what the resize really applies.
/// The bilinear taps of an exact halving (every output pixel the mean of a 2 × 2 block: the
/// shipped model's 640 × 480 → 320 × 240), without the per-tap weights. Bit-identical to the
/// general loop: with weights of ½ every intermediate value there is a multiple of ¼ below
/// 1 024, exact in f32, so `(a + b + c + d) · ¼` is the very number it computes before dividing
/// by 255 the same way. The general loop's strided per-channel reads were a seventh of an agent's
/// CPU in a detector run.
fn halve(
    rgb: &[u8],
    iw: usize,
    (nw, nh): (usize, usize),
    (left, top): (usize, usize),
    (cols, rows): (usize, usize),
    out: &mut [f32],
) {
    let plane = nw * nh;
    let (r_plane, rest) = out.split_at_mut(plane);
    let (g_plane, b_plane) = rest.split_at_mut(plane);
    let stride = iw * 3;
    for dy in 0..rows {
        let row0 = &rgb[2 * dy * stride..][..2 * cols * 3];
        let row1 = &rgb[(2 * dy + 1) * stride..][..2 * cols * 3];
        let base = (top + dy) * nw + left;
        let (r, g, b) = (
            &mut r_plane[base..][..cols],
            &mut g_plane[base..][..cols],
            &mut b_plane[base..][..cols],
        );
        for (dx, (top6, bottom6)) in row0.chunks_exact(6).zip(row1.chunks_exact(6)).enumerate() {
            let mean = |c: usize| {
                let sum = u16::from(top6[c])
                    + u16::from(top6[c + 3])
                    + u16::from(bottom6[c])
                    + u16::from(bottom6[c + 3]);
                f32::from(sum) * 0.25 / 255.0
            };
            r[dx] = mean(0);
            g[dx] = mean(1);
            b[dx] = mean(2);
        }
    }
}

fn taps(dst: u32, src: usize) -> Vec<(usize, usize, f32)> {
    let last = src - 1;
    let ratio = src as f64 / f64::from(dst);
    (0..dst)
        .map(|d| {
            let s = ((f64::from(d) + 0.5) * ratio - 0.5).max(0.0);
            let i0 = (s.floor() as usize).min(last);
            let i1 = (i0 + 1).min(last);
            // At the far border i0 == i1 and the weight is irrelevant; keep it in [0, 1].
            let f = if i0 == i1 { 0.0 } else { (s - i0 as f64) as f32 };
            (i0, i1, f)
        })
        .collect()
}

#[cfg(test)]
#[path = "letterbox_tests.rs"]
mod tests;
