//! `plots/sweep.png`: each metric against the first axis, ± one standard deviation, a line per
//! value of the second axis (the later axes' points are averaged in their line's label order).

use super::Axis;
use super::metrics::{METRICS, SweepRow, show};
use crate::report::{PointsPanel, write_points_figure};
use std::path::Path;

/// The position of a value on the x axis: the number itself, or its index on the axis for a
/// value that is no number (a generator's name).
fn x_of(axis: &Axis, v: &toml::Value) -> f64 {
    match v {
        toml::Value::Integer(i) => *i as f64,
        toml::Value::Float(f) => *f,
        other => axis.values.iter().position(|a| a == other).unwrap_or(0) as f64,
    }
}

/// Writes the figure into `dir`.
pub fn write(dir: &Path, axes: &[Axis], rows: &[SweepRow]) -> anyhow::Result<()> {
    let Some(first) = axes.first() else { return Ok(()) };
    // One line per combination of the other axes' values, in grid order.
    let mut lines: Vec<(String, Vec<&SweepRow>)> = Vec::new();
    for row in rows {
        let rest: Vec<String> = axes
            .iter()
            .zip(&row.values)
            .skip(1)
            .map(|(a, v)| format!("{}={}", a.path, show(v)))
            .collect();
        let label =
            if rest.is_empty() { "mean ± std over seeds".to_owned() } else { rest.join(", ") };
        match lines.iter_mut().find(|(l, _)| *l == label) {
            Some((_, members)) => members.push(row),
            None => lines.push((label, vec![row])),
        }
    }
    let panels = METRICS
        .iter()
        .enumerate()
        .map(|(m, (name, what))| PointsPanel {
            caption: format!("{name}: {what}"),
            y_desc: (*name).to_owned(),
            series: lines
                .iter()
                .map(|(label, members)| {
                    let points = members
                        .iter()
                        .filter_map(|r| {
                            let (mean, std) = r.stats[m]?;
                            Some((x_of(first, &r.values[0]), mean, std))
                        })
                        .collect();
                    (label.clone(), points)
                })
                .collect(),
        })
        .collect();
    write_points_figure(dir, "sweep", &first.path, panels)
}
