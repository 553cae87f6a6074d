//! `paste`: resized copies of the target pasted at boxes derived from its own, so that the
//! detector itself reports spurious targets.

use advswarm_protocol::Detection;
use rand::{Rng, RngCore};

use super::frame::{Change, PixelRect, RgbFrame, corners, target_box};

/// What [`paste`] did to one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PasteReport {
    /// The pixels written.
    pub change: Change,
    /// The target's box as pixels (the source of the copies); `None` = no usable target.
    pub source: Option<PixelRect>,
    /// Where copies were pasted, in drawing order (later ones over earlier ones).
    pub pasted: Vec<PixelRect>,
    /// Derived boxes skipped as degenerate (x2 ≤ x1, y2 ≤ y1, or no pixel centre inside).
    pub skipped: u32,
    /// No box of the target class among the oracle boxes, or one that is not finite or lies
    /// outside the frame: nothing was done.
    pub no_target: bool,
}

/// Pastes `b` copies of the target's box region. The target is the first box of `class` in
/// `boxes`; its region is copied out first, so copies never contain earlier copies. Each copy's
/// box is derived as the detection-level spurious model derives its boxes: every corner c of
/// (x1, y1, x2, y2) becomes clamp(c + q·c·(2u − 1), 0, W or H) with u uniform on [0, 1), four
/// draws per box in that order whether or not the box is kept, so a skipped box does not shift
/// the next. Degenerate boxes are skipped and counted; the others get the region resized into
/// them with bilinear interpolation (pixel centres aligned, as OpenCV's `INTER_LINEAR`). Only
/// pixels inside the pasted boxes are written.
pub fn paste(
    frame: &mut RgbFrame<'_>,
    boxes: &[Detection],
    class: u16,
    b: u32,
    q: f64,
    rng: &mut impl RngCore,
) -> PasteReport {
    let mut report = PasteReport {
        change: Change::default(),
        source: None,
        pasted: Vec::new(),
        skipped: 0,
        no_target: true,
    };
    let (w, h) = (frame.width(), frame.height());
    let Some((target, source)) = target_box(boxes, class)
        .and_then(|d| PixelRect::from_xywh(d.xywh, w, h).map(|r| (corners(d.xywh), r)))
    else {
        return report;
    };
    report.source = Some(source);
    report.no_target = false;
    let crop = Crop::copy(frame, source);
    let (wf, hf) = (f64::from(w), f64::from(h));
    let bounds = [wf, hf, wf, hf];
    for _ in 0..b {
        let mut k = [0.0f64; 4];
        for ((k, c), hi) in k.iter_mut().zip(target).zip(bounds) {
            let u: f64 = rng.random();
            *k = (c + q * c * (2.0 * u - 1.0)).clamp(0.0, hi);
        }
        let dest = if k[2] > k[0] && k[3] > k[1] { PixelRect::from_corners(k, w, h) } else { None };
        match dest {
            Some(dest) => report.pasted.push(dest),
            None => report.skipped += 1,
        }
    }
    // Copies may overlap: the change is measured on the region they span, before against
    // after, so a pixel written twice counts once, with its final value.
    let Some(span) = report.pasted.iter().copied().reduce(|a, b| PixelRect {
        x0: a.x0.min(b.x0),
        y0: a.y0.min(b.y0),
        x1: a.x1.max(b.x1),
        y1: a.y1.max(b.y1),
    }) else {
        return report;
    };
    let before = Crop::copy(frame, span);
    for dest in &report.pasted {
        crop.resize_into(frame, *dest);
    }
    let after = Crop::copy(frame, span);
    report.change = Change::between(&before.data, &after.data);
    report
}

/// A copy of a rectangle of a frame, RGB8.
struct Crop {
    data: Vec<u8>,
    width: u32,
    height: u32,
}

/// Per output column (or row): the two source indices and the weight of the second.
fn taps(out_len: u32, src_len: u32) -> Vec<(usize, usize, f32)> {
    let scale = src_len as f32 / out_len as f32;
    let last = src_len as f32 - 1.0;
    (0..out_len)
        .map(|i| {
            let s = ((i as f32 + 0.5) * scale - 0.5).clamp(0.0, last);
            let i0 = s.floor();
            let i1 = (i0 + 1.0).min(last);
            (i0 as usize, i1 as usize, s - i0)
        })
        .collect()
}

impl Crop {
    fn copy(frame: &RgbFrame<'_>, r: PixelRect) -> Crop {
        let mut data = Vec::with_capacity(r.area() as usize * 3);
        for y in r.y0..r.y1 {
            data.extend_from_slice(frame.span(y, r.x0, r.x1));
        }
        Crop { data, width: r.width(), height: r.height() }
    }

    fn px(&self, x: usize, y: usize) -> [f32; 3] {
        let i = (y * self.width as usize + x) * 3;
        [f32::from(self.data[i]), f32::from(self.data[i + 1]), f32::from(self.data[i + 2])]
    }

    /// Bilinear resize of the crop into `dest` of `frame`.
    fn resize_into(&self, frame: &mut RgbFrame<'_>, dest: PixelRect) {
        let cols = taps(dest.width(), self.width);
        let rows = taps(dest.height(), self.height);
        for (y, &(r0, r1, fy)) in (dest.y0..dest.y1).zip(&rows) {
            let span = frame.span_mut(y, dest.x0, dest.x1);
            for (px, &(c0, c1, fx)) in span.chunks_exact_mut(3).zip(&cols) {
                let (a, b) = (self.px(c0, r0), self.px(c1, r0));
                let (c, d) = (self.px(c0, r1), self.px(c1, r1));
                let mut new = [0u8; 3];
                for (ch, v) in new.iter_mut().enumerate() {
                    let top = a[ch] + (b[ch] - a[ch]) * fx;
                    let bottom = c[ch] + (d[ch] - c[ch]) * fx;
                    *v = (top + (bottom - top) * fy).round().clamp(0.0, 255.0) as u8;
                }
                px.copy_from_slice(&new);
            }
        }
    }
}
