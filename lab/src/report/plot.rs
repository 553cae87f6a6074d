//! The figures of the report, after the paper's Fig. 5, each as PNG (BitMapBackend) and SVG.
//!
//! Text is rendered through ab_glyph with the bundled DejaVu Sans (assets/fonts/, Bitstream Vera
//! license), registered once as "sans-serif": no system font is needed.
//!
//! Odd data never panics: points with a non-finite coordinate (or one beyond ±[`PLOT_LIMIT`])
//! are left out and break the line there, an axis over no point is 0..1, an axis over a constant
//! gets a non-zero range around it, and a panel without any point says "no data" in its caption.
//! A panic inside plotters is caught and returned as an error naming the file.

use super::ReportInput;
use super::summary::{Indexed, consensus_errors, effective_rms_from, pair_samples};
use advswarm_experiment::atomic::{write_atomic, write_atomic_with};
use advswarm_experiment::runlog::LogRow;
use anyhow::{Context, anyhow, bail};
use nalgebra::Vector2;
use plotters::chart::SeriesAnno;
use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;
use std::collections::BTreeMap;
use std::fmt::Display;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;
use std::sync::OnceLock;

/// The figures, in report order; each is written as plots/<name>.png and plots/<name>.svg.
pub const FIGURES: [&str; 6] =
    ["p_norm", "observability", "positions", "formation_error", "iteration_time", "topology"];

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

fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// One curve: its drawable pieces (split where a point was left out) and its legend entry.
struct Line {
    label: String,
    colour: RGBColor,
    dashed: bool,
    segments: Vec<Vec<(f64, f64)>>,
}

/// A vertical marker across a panel.
struct Marker {
    x: f64,
    label: String,
}

/// A shaded span of t across a panel: a robot's alarms in force.
#[derive(Debug, Clone, PartialEq)]
struct Band {
    x0: f64,
    x1: f64,
    colour: RGBColor,
    label: String,
}

struct Panel {
    caption: String,
    y_desc: String,
    lines: Vec<Line>,
    markers: Vec<Marker>,
    /// Drawn under the lines; each label once in the legend.
    bands: Vec<Band>,
}

struct Figure {
    name: &'static str,
    size: (u32, u32),
    panels: Vec<Panel>,
}

fn plottable(v: f64) -> bool {
    v.is_finite() && v.abs() <= PLOT_LIMIT
}

/// Splits (t, v) points into runs of plottable points.
fn segments(points: impl IntoIterator<Item = (f64, Option<f64>)>) -> Vec<Vec<(f64, f64)>> {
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

/// One robot's column against t, in tick order.
fn column(
    rows: &BTreeMap<u64, &LogRow>,
    f: impl Fn(&LogRow) -> Option<f64>,
) -> Vec<Vec<(f64, f64)>> {
    segments(rows.values().map(|r| (r.t, f(r))))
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

fn draw_panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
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
        .x_desc("t (s)")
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

fn legend<DB: DrawingBackend>(anno: &mut SeriesAnno<'_, DB>, line: &Line, style: ShapeStyle) {
    let anno = anno.label(line.label.as_str());
    if line.dashed {
        anno.legend(move |(x, y)| DashedPathElement::new([(x, y), (x + 24, y)], 6, 4, style));
    } else {
        anno.legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], style));
    }
}

fn draw_figure<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    figure: &Figure,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    root.fill(&WHITE)?;
    let areas = root.split_evenly((figure.panels.len().max(1), 1));
    for (area, panel) in areas.iter().zip(&figure.panels) {
        draw_panel(area, panel)?;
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
fn write_figure(dir: &Path, figure: &Figure) -> anyhow::Result<()> {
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

/// One line per robot of a column against t.
fn per_robot_lines(
    input: &ReportInput,
    index: &Indexed,
    f: impl Fn(&LogRow) -> Option<f64> + Copy,
) -> Vec<Line> {
    input
        .robots
        .iter()
        .zip(&index.per_robot)
        .enumerate()
        .map(|(i, (info, rows))| Line {
            label: info.name.clone(),
            colour: colour(i),
            dashed: false,
            segments: column(rows, f),
        })
        .collect()
}

/// Truth (solid) and estimate (dashed) of one coordinate, per robot.
fn position_lines(
    input: &ReportInput,
    index: &Indexed,
    est: fn(&LogRow) -> f64,
    truth: fn(&LogRow) -> Option<f64>,
) -> Vec<Line> {
    let mut lines = Vec::new();
    for (i, (info, rows)) in input.robots.iter().zip(&index.per_robot).enumerate() {
        let truth_segments = column(rows, truth);
        if !truth_segments.is_empty() {
            lines.push(Line {
                label: format!("{} truth", info.name),
                colour: colour(i),
                dashed: false,
                segments: truth_segments,
            });
        }
        lines.push(Line {
            label: format!("{} estimate", info.name),
            colour: colour(i),
            dashed: true,
            segments: column(rows, |r| Some(est(r))),
        });
    }
    lines
}

fn formation_lines(input: &ReportInput, index: &Indexed) -> Vec<Line> {
    let mut lines = Vec::new();
    let Some((first, rest)) = input.robots.split_first() else { return lines };
    for (i, info) in rest.iter().enumerate() {
        let desired = Vector2::from(info.offset) - Vector2::from(first.offset);
        let (samples, _) =
            pair_samples(&index.per_robot[0], &index.per_robot[i + 1], desired, input.frame_ticks);
        let key = format!("{}-{}", info.name, first.name);
        lines.push(Line {
            label: format!("{key} estimate"),
            colour: colour(i + 1),
            dashed: false,
            segments: segments(samples.iter().map(|s| (s.t, Some(s.est.norm())))),
        });
        if samples.iter().any(|s| s.truth.is_some()) {
            lines.push(Line {
                label: format!("{key} truth"),
                colour: colour(i + 1),
                dashed: true,
                segments: segments(samples.iter().map(|s| (s.t, s.truth.map(|e| e.norm())))),
            });
        }
    }
    lines
}

/// The spans of t during which a robot's monitors had an alarm in force (its log's `alarms`
/// not empty): from the first such row to the first row without one (the last row if none), so
/// that an alarm of one tick still shows.
fn alarm_spans(rows: &BTreeMap<u64, &LogRow>) -> Vec<(f64, f64)> {
    let mut spans = Vec::new();
    let mut open: Option<(f64, f64)> = None;
    for r in rows.values().filter(|r| plottable(r.t)) {
        let raised = !r.alarms.trim().is_empty();
        open = match (open, raised) {
            (Some((t0, _)), true) => Some((t0, r.t)),
            (None, true) => Some((r.t, r.t)),
            (Some((t0, _)), false) => {
                spans.push((t0, r.t));
                None
            }
            (None, false) => None,
        };
    }
    spans.extend(open);
    spans
}

/// Every robot's alarm spans as bands in its colour.
fn alarm_bands(input: &ReportInput, index: &Indexed) -> Vec<Band> {
    let mut bands = Vec::new();
    for (i, (info, rows)) in input.robots.iter().zip(&index.per_robot).enumerate() {
        for (x0, x1) in alarm_spans(rows) {
            bands.push(Band { x0, x1, colour: colour(i), label: format!("{} alarm", info.name) });
        }
    }
    bands
}

fn figures(input: &ReportInput, index: &Indexed) -> Vec<Figure> {
    let rms_from = effective_rms_from(input.rms_from_s);
    let bands = alarm_bands(input, index);
    let wide = (1000, 450);
    let mut formation = formation_lines(input, index);
    // The team's consensus error on truth, when there is one (three robots or more: with two it
    // is half the pair's).
    if input.robots.len() > 2 {
        let mut points = Vec::new();
        let ticks = index.per_robot[0].keys();
        for tick in ticks {
            let rows: Option<Vec<&LogRow>> =
                index.per_robot.iter().map(|m| m.get(tick).copied()).collect();
            let Some(rows) = rows else { continue };
            let truth: Option<Vec<Vector2<f64>>> =
                rows.iter().map(|r| Some(Vector2::new(r.true_x?, r.true_y?))).collect();
            let value = truth.map(|p| {
                let e = consensus_errors(&p, input.robots);
                (e.iter().map(|e| e.norm_squared()).sum::<f64>() / e.len() as f64).sqrt()
            });
            points.push((rows[0].t, value));
        }
        let segs = segments(points);
        if !segs.is_empty() {
            formation.push(Line {
                label: "team consensus (truth, RMS over robots)".into(),
                colour: RGBColor(0, 0, 0),
                dashed: false,
                segments: segs,
            });
        }
    }
    vec![
        Figure {
            name: "p_norm",
            size: wide,
            panels: vec![Panel {
                caption: "Peak-covariance stability: ‖P_k‖₂ (k ≥ 1) of each robot's Kalman filter"
                    .into(),
                y_desc: "‖P_k‖₂".into(),
                // k ≥ 1, as sup_{k≥1}: P_0 (norm 1 in the paper) would flatten the rest.
                lines: per_robot_lines(input, index, |r| (r.tick >= 1).then_some(r.p_norm2)),
                markers: vec![],
                bands: bands.clone(),
            }],
        },
        Figure {
            name: "observability",
            size: wide,
            panels: vec![Panel {
                caption: "Observability degradation: Tr(W_AD)/Tr(W_SD)".into(),
                y_desc: "observability ratio".into(),
                lines: per_robot_lines(input, index, |r| Some(r.obs_ratio)),
                markers: vec![],
                bands: bands.clone(),
            }],
        },
        Figure {
            name: "positions",
            size: (1000, 750),
            panels: vec![
                Panel {
                    caption: "Position x: truth (solid), estimate (dashed)".into(),
                    y_desc: "x (m)".into(),
                    lines: position_lines(input, index, |r| r.est_x, |r| r.true_x),
                    markers: vec![],
                    bands: bands.clone(),
                },
                Panel {
                    caption: "Position y: truth (solid), estimate (dashed)".into(),
                    y_desc: "y (m)".into(),
                    lines: position_lines(input, index, |r| r.est_y, |r| r.true_y),
                    markers: vec![],
                    bands: bands.clone(),
                },
            ],
        },
        Figure {
            name: "formation_error",
            size: wide,
            panels: vec![Panel {
                caption: "Formation error ‖(p_i − p_1) − (p*_i − p*_1)‖ in x-y".into(),
                y_desc: "formation error (m)".into(),
                lines: formation,
                markers: vec![Marker { x: rms_from, label: format!("RMS from t = {rms_from} s") }],
                bands,
            }],
        },
        Figure {
            name: "iteration_time",
            size: wide,
            panels: vec![Panel {
                caption: "Computation time per iteration (estimation and coordination)".into(),
                y_desc: "iteration time (µs)".into(),
                lines: per_robot_lines(input, index, |r| Some(r.iter_us)),
                markers: vec![],
                bands: Vec::new(),
            }],
        },
    ]
}

/// The graph sequence: team agreement inside the components of σ(t), λ₂(t), and one row per
/// edge drawn where the edge is present.
fn topology_figure(input: &ReportInput, index: &Indexed) -> Figure {
    let ticks: Vec<(u64, f64)> = index
        .per_robot
        .first()
        .map(|m| m.iter().map(|(k, r)| (*k, r.t)).collect())
        .unwrap_or_default();
    let mut agreement = Vec::new();
    let mut lambda2 = Vec::new();
    // Per undirected edge, (t, row index where present).
    type EdgeRows = BTreeMap<(usize, usize), Vec<(f64, Option<f64>)>>;
    let mut edges = EdgeRows::new();
    if let Some(schedule) = input.schedule {
        for seg in schedule.segments() {
            for e in seg.graph.edges() {
                edges.entry(e).or_default();
            }
        }
        let rows: Vec<usize> = (0..edges.len()).collect();
        let keys: Vec<(usize, usize)> = edges.keys().copied().collect();
        // λ₂ and the components once per graph, not once per tick.
        let measures: BTreeMap<u64, (f64, Vec<usize>)> = schedule
            .segments()
            .iter()
            .map(|s| (s.from_tick, (s.graph.lambda2(), s.graph.components())))
            .collect();
        for &(k, t) in &ticks {
            let Some(seg) = schedule.at(k) else { continue };
            let Some((l2, labels)) = measures.get(&seg.from_tick) else { continue };
            lambda2.push((t, Some(*l2)));
            let value = super::topology::rows_at(index, k)
                .and_then(|rows| super::topology::component_consensus(labels, input.robots, &rows));
            agreement.push((t, value));
            for (row, key) in rows.iter().zip(&keys) {
                let present =
                    seg.graph.weight(key.0, key.1) > 0.0 || seg.graph.weight(key.1, key.0) > 0.0;
                if let Some(points) = edges.get_mut(key) {
                    points.push((t, present.then_some(*row as f64)));
                }
            }
        }
    }
    let edge_lines = edges
        .into_iter()
        .enumerate()
        .map(|(i, (_, points))| Line {
            label: String::new(),
            colour: colour(i),
            dashed: false,
            segments: segments(points),
        })
        .collect();
    let n_edges = index.per_robot.len();
    Figure {
        name: "topology",
        size: (1000, 1100),
        panels: vec![
            Panel {
                caption: "Agreement under σ(t): truth consensus error inside each component (RMS over robots)"
                    .into(),
                y_desc: "consensus error (m)".into(),
                lines: vec![Line {
                    label: "within components".into(),
                    colour: RGBColor(0, 0, 0),
                    dashed: false,
                    segments: segments(agreement),
                }],
                markers: vec![],
                bands: Vec::new(),
            },
            Panel {
                caption: "Algebraic connectivity λ₂ of the graph in force (0: disconnected)".into(),
                y_desc: "λ₂".into(),
                lines: vec![Line {
                    label: "λ₂(σ(t))".into(),
                    colour: colour(0),
                    dashed: false,
                    segments: segments(lambda2),
                }],
                markers: vec![],
                bands: Vec::new(),
            },
            Panel {
                caption: format!("Graph sequence: one row per edge that ever appears ({n_edges} robots)"),
                y_desc: "edge".into(),
                lines: edge_lines,
                markers: vec![],
                bands: Vec::new(),
            },
        ],
    }
}

/// Writes every figure of [`FIGURES`] into `dir` (which must exist), PNG then SVG.
pub(super) fn write_all(dir: &Path, input: &ReportInput) -> anyhow::Result<()> {
    ensure_font()?;
    let index = Indexed::new(input.robots, input.rows);
    for figure in figures(input, &index).into_iter().chain([topology_figure(input, &index)]) {
        debug_assert!(FIGURES.contains(&figure.name));
        write_figure(dir, &figure)?;
    }
    Ok(())
}

/// One panel of a [`write_series_figure`] figure: caption, y-axis label and named (t, y) series.
pub struct SeriesPanel {
    /// Panel title.
    pub caption: String,
    /// Y-axis label with its unit.
    pub y_desc: String,
    /// (legend label, points); non-finite points are left out as gaps.
    pub series: Vec<(String, Vec<(f64, f64)>)>,
}

/// Writes `<dir>/<name>.png` and `.svg`: stacked panels of line series against time, in the
/// report's style (used by `advswarm reproduce` for its Fig. 5a/5b-style comparison).
pub fn write_series_figure(
    dir: &Path,
    name: &'static str,
    panels: Vec<SeriesPanel>,
) -> anyhow::Result<()> {
    ensure_font()?;
    let height = 80 + 370 * panels.len() as u32;
    let panels = panels
        .into_iter()
        .map(|p| Panel {
            caption: p.caption,
            y_desc: p.y_desc,
            markers: Vec::new(),
            bands: Vec::new(),
            lines: p
                .series
                .into_iter()
                .enumerate()
                .map(|(i, (label, points))| Line {
                    label,
                    colour: colour(i),
                    dashed: false,
                    segments: segments(points.into_iter().map(|(t, y)| (t, Some(y)))),
                })
                .collect(),
        })
        .collect();
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    write_figure(dir, &Figure { name, size: (1000, height), panels })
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
    fn alarm_spans_run_from_the_first_alarm_to_the_first_row_without_one() {
        let mut rows: Vec<LogRow> = (0..8).map(|k| crate::report::tests::row("r1", k)).collect();
        for k in [2, 3, 6] {
            rows[k].alarms = "nis sight:r2".into();
        }
        let by_tick: BTreeMap<u64, &LogRow> = rows.iter().map(|r| (r.tick, r)).collect();
        let times: Vec<f64> = rows.iter().map(|r| r.t).collect();
        let t = |k: usize| times[k];
        // 2-3 clears at 4; 6 is still raised at the last row but one, clears at 7.
        assert_eq!(alarm_spans(&by_tick), vec![(t(2), t(4)), (t(6), t(7))]);
        rows[7].alarms = "misses".into();
        let by_tick: BTreeMap<u64, &LogRow> = rows.iter().map(|r| (r.tick, r)).collect();
        assert_eq!(alarm_spans(&by_tick), vec![(t(2), t(4)), (t(6), t(7))], "open at the end");
        let quiet: Vec<LogRow> = (0..3).map(|k| crate::report::tests::row("r1", k)).collect();
        let by_tick: BTreeMap<u64, &LogRow> = quiet.iter().map(|r| (r.tick, r)).collect();
        assert!(alarm_spans(&by_tick).is_empty());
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
