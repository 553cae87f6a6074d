//! The figures of the report, after the paper's Fig. 5: which curves, markers and bands each
//! panel shows, from the rows of one run. [`draw`](super::draw) draws them and writes each as
//! PNG and SVG.

use super::ReportInput;
use super::draw::{
    Band, Figure, Line, Marker, Panel, T_AXIS, colour, ensure_font, plottable, segments,
    write_figure,
};
use super::rows::{Indexed, consensus_errors, effective_rms_from, pair_samples};
use advswarm_experiment::runlog::LogRow;
use anyhow::Context;
use nalgebra::Vector2;
use plotters::style::RGBColor;
use std::collections::BTreeMap;
use std::path::Path;

/// The figures, in report order; each is written as `plots/<name>.png` and `plots/<name>.svg`.
pub const FIGURES: [&str; 6] =
    ["p_norm", "observability", "positions", "formation_error", "iteration_time", "topology"];

/// One robot's column against t, in tick order.
fn column(
    rows: &BTreeMap<u64, &LogRow>,
    f: impl Fn(&LogRow) -> Option<f64>,
) -> Vec<Vec<(f64, f64)>> {
    segments(rows.values().map(|r| (r.t, f(r))))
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
        let raised = !r.alarms.is_empty();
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

/// The figures of [`FIGURES`] but the topology's ([`topology_figure`]), in report order.
fn figures(input: &ReportInput, index: &Indexed) -> Vec<Figure> {
    let rms_from = effective_rms_from(input.rms_from_s);
    let bands = alarm_bands(input, index);
    let wide = (1000, 450);
    let mut formation = formation_lines(input, index);
    // The team's consensus error on truth, when there is one (three robots or more: with two it
    // is half the pair's).
    if input.robots.len() > 2 {
        formation.extend(team_consensus_line(input, index));
    }
    vec![
        Figure {
            x_desc: T_AXIS.into(),
            name: "p_norm",
            size: wide,
            panels: vec![Panel {
                caption: "Peak-covariance stability: ‖P_k‖₂ (k ≥ 1) of each robot's Kalman filter"
                    .into(),
                y_desc: "‖P_k‖₂".into(),
                // k ≥ 1, as sup_{k≥1}: P_0 (norm 1 in the paper) would flatten the rest.
                lines: per_robot_lines(input, index, |r| {
                    (r.tick >= 1).then_some(r.uncertainty.norm2)
                }),
                markers: vec![],
                bands: bands.clone(),
            }],
        },
        Figure {
            x_desc: T_AXIS.into(),
            name: "observability",
            size: wide,
            panels: vec![Panel {
                caption: "Observability degradation: Tr(W_AD)/Tr(W_SD)".into(),
                y_desc: "observability ratio".into(),
                lines: per_robot_lines(input, index, |r| Some(r.uncertainty.obs_ratio)),
                markers: vec![],
                bands: bands.clone(),
            }],
        },
        Figure {
            x_desc: T_AXIS.into(),
            name: "positions",
            size: (1000, 750),
            panels: vec![
                Panel {
                    caption: "Position x: truth (solid), estimate (dashed)".into(),
                    y_desc: "x (m)".into(),
                    lines: position_lines(input, index, |r| r.estimate.x, |r| r.truth.x),
                    markers: vec![],
                    bands: bands.clone(),
                },
                Panel {
                    caption: "Position y: truth (solid), estimate (dashed)".into(),
                    y_desc: "y (m)".into(),
                    lines: position_lines(input, index, |r| r.estimate.y, |r| r.truth.y),
                    markers: vec![],
                    bands: bands.clone(),
                },
            ],
        },
        Figure {
            x_desc: T_AXIS.into(),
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
            x_desc: T_AXIS.into(),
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

/// The team's consensus error on truth against t (RMS over robots), over the ticks every robot
/// logged; None without a tick where every robot's truth is known.
fn team_consensus_line(input: &ReportInput, index: &Indexed) -> Option<Line> {
    let mut points = Vec::new();
    let ticks = index.per_robot[0].keys();
    for tick in ticks {
        let rows: Option<Vec<&LogRow>> =
            index.per_robot.iter().map(|m| m.get(tick).copied()).collect();
        let Some(rows) = rows else { continue };
        let truth: Option<Vec<Vector2<f64>>> =
            rows.iter().map(|r| Some(Vector2::new(r.truth.x?, r.truth.y?))).collect();
        let value = truth.map(|p| {
            let e = consensus_errors(&p, input.robots);
            (e.iter().map(|e| e.norm_squared()).sum::<f64>() / e.len() as f64).sqrt()
        });
        points.push((rows[0].t, value));
    }
    let segs = segments(points);
    (!segs.is_empty()).then(|| Line {
        label: "team consensus (truth, RMS over robots)".into(),
        colour: RGBColor(0, 0, 0),
        dashed: false,
        segments: segs,
    })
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
        x_desc: T_AXIS.into(),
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
    /// Shaded spans of t (from, to, legend label): faults, alarms.
    pub bands: Vec<(f64, f64, String)>,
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
            bands: p
                .bands
                .into_iter()
                .map(|(x0, x1, label)| Band { x0, x1, colour: RGBColor(214, 39, 40), label })
                .collect(),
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
    write_figure(dir, &Figure { name, size: (1000, height), x_desc: T_AXIS.into(), panels })
}

/// A point of a [`write_points_figure`]: x, the mean, its standard deviation.
pub type MeanPoint = (f64, f64, f64);

/// One panel of a [`write_points_figure`]: caption, y-axis label and named series of
/// (x, mean, standard deviation) points.
pub struct PointsPanel {
    /// Panel title.
    pub caption: String,
    /// Y-axis label with its unit.
    pub y_desc: String,
    /// (legend label, points); a point with a non-finite value is left out.
    pub series: Vec<(String, Vec<MeanPoint>)>,
}

/// Writes `<dir>/<name>.png` and `.svg`: stacked panels of means joined by lines, each with a
/// vertical bar of ± one standard deviation, against `x_desc` (`advswarm sweep`'s figure).
pub fn write_points_figure(
    dir: &Path,
    name: &'static str,
    x_desc: &str,
    panels: Vec<PointsPanel>,
) -> anyhow::Result<()> {
    ensure_font()?;
    let height = 80 + 300 * panels.len() as u32;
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
                .flat_map(|(i, (label, points))| {
                    let means = segments(points.iter().map(|&(x, m, _)| (x, Some(m))));
                    let bars: Vec<Vec<(f64, f64)>> = points
                        .iter()
                        .filter(|&&(x, m, s)| {
                            s > 0.0 && plottable(x) && plottable(m - s) && plottable(m + s)
                        })
                        .map(|&(x, m, s)| vec![(x, m - s), (x, m + s)])
                        .collect();
                    [
                        Line { label, colour: colour(i), dashed: false, segments: means },
                        Line {
                            label: String::new(),
                            colour: colour(i),
                            dashed: false,
                            segments: bars,
                        },
                    ]
                })
                .collect(),
        })
        .collect();
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    write_figure(dir, &Figure { name, size: (1000, height), x_desc: x_desc.to_owned(), panels })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alarm_spans_run_from_the_first_alarm_to_the_first_row_without_one() {
        let mut rows: Vec<LogRow> = (0..8).map(|k| crate::report::tests::row("r1", k)).collect();
        for k in [2, 3, 6] {
            rows[k].alarms = vec!["nis".into(), "sight:r2".into()];
        }
        let by_tick: BTreeMap<u64, &LogRow> = rows.iter().map(|r| (r.tick, r)).collect();
        let times: Vec<f64> = rows.iter().map(|r| r.t).collect();
        let t = |k: usize| times[k];
        // 2-3 clears at 4; 6 is still raised at the last row but one, clears at 7.
        assert_eq!(alarm_spans(&by_tick), vec![(t(2), t(4)), (t(6), t(7))]);
        rows[7].alarms = vec!["misses".into()];
        let by_tick: BTreeMap<u64, &LogRow> = rows.iter().map(|r| (r.tick, r)).collect();
        assert_eq!(alarm_spans(&by_tick), vec![(t(2), t(4)), (t(6), t(7))], "open at the end");
        let quiet: Vec<LogRow> = (0..3).map(|k| crate::report::tests::row("r1", k)).collect();
        let by_tick: BTreeMap<u64, &LogRow> = quiet.iter().map(|r| (r.tick, r)).collect();
        assert!(alarm_spans(&by_tick).is_empty());
    }
}
