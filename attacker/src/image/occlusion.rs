//! `occlusion`: a patch over part of the target's box.

use advswarm_protocol::Detection;
use rand::{Rng, RngCore};

use super::frame::{Change, Meter, PixelRect, RgbFrame, target_box};
use crate::config::{OcclusionConfig, OcclusionFill};

/// What [`occlude`] did to one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct OcclusionReport {
    /// The pixels written.
    pub change: Change,
    /// The target's box as pixels (clipped to the frame); `None` = no usable target.
    pub target: Option<PixelRect>,
    /// The patch; `None` = nothing was painted.
    pub patch: Option<PixelRect>,
    /// Patch pixels / box pixels: the fraction achieved (0 when nothing was painted).
    pub covered_fraction: f64,
    /// No box of the target class among the oracle boxes, or one that is not finite or lies
    /// outside the frame: nothing was done.
    pub no_target: bool,
}

/// The patch size for a `bw` × `bh` box and `fraction` of its area: the box's aspect ratio
/// scaled by √fraction, the height then chosen so that the pixel count is as near the asked
/// area as whole pixels allow; at least 1 × 1, at most the box.
pub(crate) fn patch_size(bw: u32, bh: u32, fraction: f64) -> (u32, u32) {
    let f = if fraction.is_finite() { fraction.clamp(0.0, 1.0) } else { 0.0 };
    let want = f * f64::from(bw) * f64::from(bh);
    let pw = (f64::from(bw) * f.sqrt()).round().clamp(1.0, f64::from(bw)) as u32;
    let ph = (want / f64::from(pw)).round().clamp(1.0, f64::from(bh)) as u32;
    (pw, ph)
}

/// Covers `cfg.fraction` of the target's box (grown by `cfg.margin` on each side) with a patch of the box's aspect ratio (scaled by
/// √fraction; its height then set so that the pixel count is as near the asked area as whole
/// pixels allow; at least 1 × 1) at a uniform position inside the box, painted solid `cfg.grey` or with
/// uniform random bytes (`cfg.fill`). The target is the first box of `class` in `boxes`; without
/// one nothing is done and [`OcclusionReport::no_target`] says so. Pixels outside the patch
/// are never written. `cfg.schedule` and `cfg.window` are not looked at here (see
/// [`crate::image::ImageTamper`]).
///
/// Draws from `rng`: two u32 for the position, then (noise fill) the patch's bytes row by row.
pub fn occlude(
    frame: &mut RgbFrame<'_>,
    boxes: &[Detection],
    class: u16,
    cfg: &OcclusionConfig,
    rng: &mut impl RngCore,
) -> OcclusionReport {
    let mut report = OcclusionReport {
        change: Change::default(),
        target: None,
        patch: None,
        covered_fraction: 0.0,
        no_target: true,
    };
    let grow = 1.0 + 2.0 * cfg.margin;
    let Some(target) = target_box(boxes, class).and_then(|d| {
        let [x, y, w, h] = d.xywh;
        PixelRect::from_xywh([x, y, w * grow, h * grow], frame.width(), frame.height())
    }) else {
        return report;
    };
    report.target = Some(target);
    report.no_target = false;
    let (pw, ph) = patch_size(target.width(), target.height(), cfg.fraction);
    let ox = target.x0 + rng.random_range(0..=target.width() - pw);
    let oy = target.y0 + rng.random_range(0..=target.height() - ph);
    let patch = PixelRect { x0: ox, y0: oy, x1: ox + pw, y1: oy + ph };

    let mut meter = Meter::default();
    let mut noise = vec![0u8; pw as usize * 3];
    for y in patch.y0..patch.y1 {
        if cfg.fill == OcclusionFill::Noise {
            rng.fill_bytes(&mut noise);
        }
        let row = frame.span_mut(y, patch.x0, patch.x1);
        for (i, px) in row.chunks_exact_mut(3).enumerate() {
            let new = match cfg.fill {
                OcclusionFill::Grey => [cfg.grey; 3],
                OcclusionFill::Noise => [noise[i * 3], noise[i * 3 + 1], noise[i * 3 + 2]],
            };
            meter.set(px, new);
        }
    }
    report.change = meter.change;
    report.covered_fraction = patch.area() as f64 / target.area() as f64;
    report.patch = Some(patch);
    report
}
