//! The RGB8 buffer the attacks work on, pixel rectangles, and the measure of a change.

use advswarm_protocol::Detection;

use super::ImageAttackError;

/// A mutable view of a raw RGB8 image: row-major, `width * height * 3` bytes, no padding (the
/// protocol's `Rgb8` layout).
#[derive(Debug)]
pub struct RgbFrame<'a> {
    data: &'a mut [u8],
    width: u32,
    height: u32,
}

/// width × height × 3, or `None` when that does not fit a `usize`.
pub(crate) fn rgb_len(width: u32, height: u32) -> Option<usize> {
    usize::try_from(width).ok()?.checked_mul(usize::try_from(height).ok()?)?.checked_mul(3)
}

impl<'a> RgbFrame<'a> {
    /// Wraps `data`; an error unless it holds exactly `width * height * 3` bytes.
    pub fn new(data: &'a mut [u8], width: u32, height: u32) -> Result<Self, ImageAttackError> {
        match rgb_len(width, height) {
            Some(n) if n == data.len() => Ok(Self { data, width, height }),
            expected => Err(ImageAttackError::BufferSize {
                width,
                height,
                expected: expected.map_or(u64::MAX, |n| n as u64),
                got: data.len() as u64,
            }),
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The bytes.
    pub fn data(&self) -> &[u8] {
        self.data
    }

    /// The bytes, mutable.
    pub fn data_mut(&mut self) -> &mut [u8] {
        self.data
    }

    /// The bytes of row `y`, columns `x0..x1` (in range: callers pass clipped rectangles).
    pub(crate) fn span_mut(&mut self, y: u32, x0: u32, x1: u32) -> &mut [u8] {
        let row = y as usize * self.width as usize * 3;
        &mut self.data[row + x0 as usize * 3..row + x1 as usize * 3]
    }

    /// The bytes of row `y`, columns `x0..x1`.
    pub(crate) fn span(&self, y: u32, x0: u32, x1: u32) -> &[u8] {
        let row = y as usize * self.width as usize * 3;
        &self.data[row + x0 as usize * 3..row + x1 as usize * 3]
    }
}

/// A half-open pixel rectangle `[x0, x1) × [y0, y1)` inside a frame, never empty.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PixelRect {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// Column after the last.
    pub x1: u32,
    /// Row after the last.
    pub y1: u32,
}

impl PixelRect {
    /// The pixels whose centres lie in the box with corners (x1, y1), (x2, y2) (pixel i spans
    /// [i, i + 1), so its centre is i + 0.5), clipped to a `width` × `height` frame. `None` when
    /// a corner is not finite or no pixel centre is inside.
    pub fn from_corners(corners: [f64; 4], width: u32, height: u32) -> Option<PixelRect> {
        if !corners.iter().all(|c| c.is_finite()) {
            return None;
        }
        // ceil(c − 0.5) is the first pixel whose centre is ≥ c; clamping in f64 first keeps the
        // cast in range.
        let edge = |c: f64, max: u32| (c - 0.5).ceil().clamp(0.0, f64::from(max)) as u32;
        let r = PixelRect {
            x0: edge(corners[0], width),
            y0: edge(corners[1], height),
            x1: edge(corners[2], width),
            y1: edge(corners[3], height),
        };
        (r.x1 > r.x0 && r.y1 > r.y0).then_some(r)
    }

    /// [`Self::from_corners`] of a box in the protocol's `[centre x, centre y, width, height]`.
    pub fn from_xywh(xywh: [f64; 4], width: u32, height: u32) -> Option<PixelRect> {
        Self::from_corners(corners(xywh), width, height)
    }

    /// Width in pixels (≥ 1).
    pub fn width(&self) -> u32 {
        self.x1 - self.x0
    }

    /// Height in pixels (≥ 1).
    pub fn height(&self) -> u32 {
        self.y1 - self.y0
    }

    /// Number of pixels.
    pub fn area(&self) -> u64 {
        u64::from(self.width()) * u64::from(self.height())
    }

    /// Whether pixel (x, y) is inside.
    pub fn contains(&self, x: u32, y: u32) -> bool {
        (self.x0..self.x1).contains(&x) && (self.y0..self.y1).contains(&y)
    }
}

/// `[xc, yc, w, h]` → `[x1, y1, x2, y2]`.
pub(crate) fn corners(xywh: [f64; 4]) -> [f64; 4] {
    let [xc, yc, w, h] = xywh;
    [xc - w / 2.0, yc - h / 2.0, xc + w / 2.0, yc + h / 2.0]
}

/// The target: the first box of `class` (the detection-level models' "nominal" box too).
pub fn target_box(boxes: &[Detection], class: u16) -> Option<&Detection> {
    boxes.iter().find(|d| d.class == class)
}

/// What an attack changed in a frame, in 0–255 units over all channels.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Change {
    /// Pixels with at least one channel changed.
    pub pixels_changed: u64,
    /// Largest |new − old| of any channel (the L∞ norm of the change).
    pub linf: u8,
    /// Σ (new − old)² over every channel of every pixel (exact; see [`Change::l2`]).
    pub sum_sq: u64,
}

impl Change {
    /// The L2 norm of the change, √[`sum_sq`](Self::sum_sq).
    pub fn l2(&self) -> f64 {
        (self.sum_sq as f64).sqrt()
    }

    /// The change from `before` to `after` (same length; extra bytes of the longer are
    /// ignored). Pixels are read three bytes at a time.
    pub fn between(before: &[u8], after: &[u8]) -> Change {
        let mut m = Meter::default();
        for (old, new) in before.chunks_exact(3).zip(after.chunks_exact(3)) {
            m.record(old, new);
        }
        m.change
    }
}

/// Accumulates a [`Change`] as an attack writes pixels.
#[derive(Debug, Default)]
pub(crate) struct Meter {
    pub(crate) change: Change,
}

impl Meter {
    /// Counts one pixel going from `old` to `new` (three bytes each).
    pub(crate) fn record(&mut self, old: &[u8], new: &[u8]) {
        let mut changed = false;
        for (&o, &n) in old.iter().zip(new) {
            let d = o.abs_diff(n);
            if d != 0 {
                changed = true;
                self.change.linf = self.change.linf.max(d);
                self.change.sum_sq += u64::from(d) * u64::from(d);
            }
        }
        self.change.pixels_changed += u64::from(changed);
    }

    /// Writes `new` over the pixel `px` (three bytes), counting the change.
    pub(crate) fn set(&mut self, px: &mut [u8], new: [u8; 3]) {
        self.record(px, &new);
        px.copy_from_slice(&new);
    }
}
