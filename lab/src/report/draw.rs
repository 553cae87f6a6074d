//! How the report's figures are drawn: figures of stacked panels of curves, markers and bands,
//! each drawn in memory and written as PNG (BitMapBackend) and SVG.
//!
//! Text is rendered through ab_glyph with the bundled DejaVu Sans (assets/fonts/, Bitstream Vera
//! license), registered once as "sans-serif": no system font is needed.
//!
//! Odd data never panics: points with a non-finite coordinate (or one beyond ±[`PLOT_LIMIT`])
//! are left out and break the line there, an axis over no point is 0..1, an axis over a constant
//! gets a non-zero range around it, and a panel without any point says "no data" in its caption.
//! A panic inside plotters is caught and returned as an error naming the file.

use advswarm_experiment::atomic::{write_atomic, write_atomic_with};
use anyhow::{anyhow, bail};
use plotters::chart::SeriesAnno;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use std::fmt::Display;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;
use std::sync::OnceLock;

/// The x axis of figures against time.
pub const T_AXIS: &str = "t (s)";

/// Values beyond this magnitude are not drawn (they would only flatten everything else).
pub const PLOT_LIMIT: f64 = 1e12;

static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

/// Registers the bundled font as "sans-serif" (once per process).
pub(super) fn ensure_font() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok()
    });
    if !ok {
        bail!("the bundled font assets/fonts/DejaVuSans.ttf could not be loaded");
    }
    Ok(())
}

/// Colours of the robots, in config order (cycled): the "tab10" palette.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The colour of robot (or series) `i`.
pub(super) fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// One curve: its drawable pieces (split where a point was left out) and its legend entry.
pub(super) struct Line {
    pub(super) label: String,
    pub(super) colour: RGBColor,
    pub(super) dashed: bool,
    pub(super) segments: Vec<Vec<(f64, f64)>>,
}

/// A vertical marker across a panel.
pub(super) struct Marker {
    pub(super) x: f64,
    pub(super) label: String,
}

/// A shaded span of t across a panel: a robot's alarms in force.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Band {
    pub(super) x0: f64,
    pub(super) x1: f64,
    pub(super) colour: RGBColor,
    pub(super) label: String,
}

/// One panel of a figure: its caption, y-axis label, curves, markers and bands.
pub(super) struct Panel {
    pub(super) caption: String,
    pub(super) y_desc: String,
    pub(super) lines: Vec<Line>,
    pub(super) markers: Vec<Marker>,
    /// Drawn under the lines; each label once in the legend.
    pub(super) bands: Vec<Band>,
}

/// One figure: its file stem, its size in pixels, and its panels stacked top to bottom.
pub(super) struct Figure {
    pub(super) name: &'static str,
    pub(super) size: (u32, u32),
    /// The x axis of every panel.
    pub(super) x_desc: String,
    pub(super) panels: Vec<Panel>,
}

/// Whether a value is drawn: finite and within ±[`PLOT_LIMIT`].
pub(super) fn plottable(v: f64) -> bool {
    v.is_finite() && v.abs() <= PLOT_LIMIT
}

/// Splits (t, v) points into runs of plottable points.
pub(super) fn segments(
    points: impl IntoIterator<Item = (f64, Option<f64>)>,
) -> Vec<Vec<(f64, f64)>> {
    let mut out = Vec::new();
    let mut current = Vec::new();
    for (t, v) in points {
        match v {
            Some(v) if plottable(t) && plottable(v) => current.push((t, v)),
            _ => {
                if !current.is_empty() {
                    out.push(std::mem::take(&mut current));
                }
            }
        }
    }
    if !current.is_empty() {
        out.push(current);
    }
    out
}

/// A range for an axis over `values` (plottable ones only), with 5 % margins; never empty.
pub(super) fn axis_range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| plottable(*v))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if lo > hi {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(hi.abs()).max(1.0) {
        let mid = 0.5 * (lo + hi);
        let pad = (0.05 * mid.abs()).max(0.5e-9).max(if mid == 0.0 { 0.5 } else { 0.0 });
        return (mid - pad, mid + pad);
    }
    (lo - 0.05 * span, hi + 0.05 * span)
}

/// Draws one panel into `area`: axes over its points and markers, bands, curves, markers and
/// the legend.
fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    x_desc: &str,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let points = || panel.lines.iter().flat_map(|l| l.segments.iter().flatten());
    let empty = points().next().is_none();
    let (x0, x1) = axis_range(points().map(|p| p.0).chain(panel.markers.iter().map(|m| m.x)));
    let (y0, y1) = axis_range(points().map(|p| p.1));
    let caption =
        if empty { format!("{} (no data)", panel.caption) } else { panel.caption.clone() };
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70)
        .build_cartesian_2d(x0..x1, y0..y1)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .y_desc(panel.y_desc.as_str())
        .label_style(("sans-serif", 12))
        .axis_desc_style(("sans-serif", 14))
        .draw()?;

    let mut labelled_bands: Vec<&str> = Vec::new();
    for band in &panel.bands {
        let fill = band.colour.mix(0.15).filled();
        let drawn = chart
            .draw_series(std::iter::once(Rectangle::new([(band.x0, y0), (band.x1, y1)], fill)))?;
        if !labelled_bands.contains(&band.label.as_str()) {
            labelled_bands.push(&band.label);
            drawn
                .label(band.label.as_str())
                .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 24, y + 5)], fill));
        }
    }
    for line in &panel.lines {
        let style = ShapeStyle { color: line.colour.to_rgba(), filled: false, stroke_width: 2 };
        let mut labelled = false;
        for seg in &line.segments {
            let anno = if seg.len() == 1 {
                chart.draw_series(std::iter::once(Circle::new(seg[0], 3, style.filled())))?
            } else if line.dashed {
                chart.draw_series(DashedLineSeries::new(seg.iter().copied(), 8, 5, style))?
            } else {
                chart.draw_series(LineSeries::new(seg.iter().copied(), style))?
            };
            if !labelled && !line.label.is_empty() {
                legend(anno, line, style);
                labelled = true;
            }
        }
        if !labelled && !line.label.is_empty() {
            // Keep the legend entry of a curve without any point.
            let anno = chart.draw_series(std::iter::empty::<PathElement<(f64, f64)>>())?;
            legend(anno, line, style);
        }
    }
    for marker in &panel.markers {
        let style = ShapeStyle { color: BLACK.mix(0.5), filled: false, stroke_width: 1 };
        chart
            .draw_series(DashedLineSeries::new([(marker.x, y0), (marker.x, y1)], 4, 4, style))?
            .label(marker.label.as_str())
            .legend(move |(x, y)| DashedPathElement::new([(x, y), (x + 24, y)], 4, 4, style));
    }
    if panel.lines.iter().any(|l| !l.label.is_empty())
        || !panel.markers.is_empty()
        || !panel.bands.is_empty()
    {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .label_font(("sans-serif", 13))
            .draw()?;
    }
    Ok(())
}

/// The legend entry of a curve: a short solid or dashed line in its style.
fn legend<DB: DrawingBackend>(anno: &mut SeriesAnno<'_, DB>, line: &Line, style: ShapeStyle) {
    let anno = anno.label(line.label.as_str());
    if line.dashed {
        anno.legend(move |(x, y)| DashedPathElement::new([(x, y), (x + 24, y)], 6, 4, style));
    } else {
        anno.legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], style));
    }
}

/// Draws a figure's panels, stacked, on a white `root`.
fn draw_figure<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    figure: &Figure,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let areas = root.split_evenly((figure.panels.len().max(1), 1));
    for (area, panel) in areas.iter().zip(&figure.panels) {
        draw_panel(area, panel, &figure.x_desc)?;
    }
    root.present()
}

/// Runs a drawing, turning its error or a panic into an error naming `path`.
fn guarded<E: Display>(path: &Path, draw: impl FnOnce() -> Result<(), E>) -> anyhow::Result<()> {
    match catch_unwind(AssertUnwindSafe(draw)) {
        Ok(Ok(())) => Ok(()),
        Ok(Err(e)) => Err(anyhow!("cannot draw {}: {e}", path.display())),
        Err(_) => Err(anyhow!("drawing {} panicked", path.display())),
    }
}

/// Draws a figure in memory, then writes its PNG and SVG atomically (plotters' file backends
/// would leave a truncated image on a full disk).
pub(super) fn write_figure(dir: &Path, figure: &Figure) -> anyhow::Result<()> {
    let (w, h) = figure.size;
    let png = dir.join(format!("{}.png", figure.name));
    let mut rgb = vec![0u8; w as usize * h as usize * 3];
    guarded(&png, || {
        draw_figure(BitMapBackend::with_buffer(&mut rgb, figure.size).into_drawing_area(), figure)
    })?;
    write_atomic_with(&png, |out| {
        let encoder = image::codecs::png::PngEncoder::new(out);
        Ok(image::ImageEncoder::write_image(encoder, &rgb, w, h, image::ExtendedColorType::Rgb8)?)
    })?;
    let svg = dir.join(format!("{}.svg", figure.name));
    let mut text = String::new();
    guarded(&svg, || {
        draw_figure(SVGBackend::with_string(&mut text, figure.size).into_drawing_area(), figure)
    })?;
    write_atomic(&svg, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bundled_font_loads() {
        ensure_font().expect("DejaVu Sans registers");
        ensure_font().expect("and a second call is fine");
    }

    #[test]
    fn axis_ranges_are_never_empty() {
        assert_eq!(axis_range(std::iter::empty()), (0.0, 1.0));
        assert_eq!(axis_range([f64::NAN, f64::INFINITY].into_iter()), (0.0, 1.0));
        let (lo, hi) = axis_range([0.0, 0.0].into_iter());
        assert!(lo < 0.0 && hi > 0.0);
        let (lo, hi) = axis_range([3.0; 10].into_iter());
        assert!(lo < 3.0 && hi > 3.0 && hi - lo < 1.0, "{lo}..{hi}");
        let (lo, hi) = axis_range([1e-20, 1e-20].into_iter());
        assert!(lo < 1e-20 && hi > 1e-20);
        let (lo, hi) = axis_range([-2.0, 1.0, f64::NAN, 1e300].into_iter());
        assert!((lo + 2.15).abs() < 1e-12 && (hi - 1.15).abs() < 1e-12, "{lo}..{hi}");
    }
}
