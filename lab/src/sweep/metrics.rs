//! What each run of a sweep measured, and the table of the sweep: per point, mean ± std over
//! its seeds.

use super::{Axis, SweepArgs};
use advswarm_experiment::atomic::write_atomic_with;
use advswarm_experiment::rundir::RunDir;
use advswarm_experiment::runlog::{GraphRow, Reconvergence, read_rows};
use advswarm_experiment::summary::Summary;
use anyhow::Context;
use std::fmt::Write as _;
use std::path::Path;

/// The metrics of a sweep, in the order of [`RunMetrics::values`]: (column, what it is).
pub const METRICS: [(&str, &str); 7] = [
    ("formation_rms_m", "team formation RMS on ground truth from rms_from_s, m"),
    ("disagreement_m2", "mean Σ‖(x_i − p*_i) − (x_j − p*_j)‖² on truth from rms_from_s, m²"),
    ("lambda2_delivered", "mean λ₂ of the graph that delivered"),
    ("delivered_fraction", "links that delivered / links σ(t) gave"),
    ("split_fraction", "fraction of ticks the delivered graph was disconnected"),
    (
        "jointly_connected_fraction",
        "fraction of ticks whose last 1 s of delivered graphs is connected",
    ),
    (
        "reconverge_s",
        "mean time to converge again after a switch or a fault's end (those that did), s",
    ),
];

/// One completed run's metrics (None where the run had nothing to measure).
#[derive(Debug, Clone, PartialEq)]
pub struct RunMetrics {
    /// One per [`METRICS`] entry.
    pub values: [Option<f64>; 7],
}

impl RunMetrics {
    /// Reads a completed run's summary.json and graph.csv.
    ///
    /// # Errors
    /// A file that is missing or does not parse, naming it.
    pub fn read(out: &RunDir) -> anyhow::Result<RunMetrics> {
        let path = out.summary_json();
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("cannot read {}", path.display()))?;
        let summary: Summary = serde_json::from_str(&text)
            .with_context(|| format!("{} is no run summary", path.display()))?;
        let graph: Vec<GraphRow> = read_rows(&out.graph_csv())?;
        let events: Vec<Reconvergence> = read_rows(&out.reconvergence_csv())?;
        let formation = summary
            .formation
            .consensus
            .as_ref()
            .and_then(|c| c.truth.as_ref())
            .and_then(|t| t.rms_m);
        let mut metrics = Self::of(formation, summary.rms_from_s, &graph);
        let took: Vec<f64> = events.iter().filter_map(|e| e.took_s).collect();
        metrics.values[6] =
            (!took.is_empty()).then(|| took.iter().sum::<f64>() / took.len() as f64);
        Ok(metrics)
    }

    /// The metrics of a run: its team formation RMS on truth, and its graph rows (the
    /// disagreement from `rms_from_s` on, like every RMS of the summary); the time to
    /// reconverge is read beside them, from `reconvergence.csv`.
    pub fn of(formation_rms_m: Option<f64>, rms_from_s: f64, graph: &[GraphRow]) -> RunMetrics {
        let late: Vec<f64> =
            graph.iter().filter(|g| g.t >= rms_from_s).filter_map(|g| g.disagreement_m2).collect();
        let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
        let fraction = |f: &dyn Fn(&GraphRow) -> bool| {
            (!graph.is_empty())
                .then(|| graph.iter().filter(|g| f(g)).count() as f64 / graph.len() as f64)
        };
        let configured: u64 = graph.iter().map(|g| u64::from(g.configured_links)).sum();
        let delivered: u64 = graph.iter().map(|g| u64::from(g.delivered_links)).sum();
        let l2: Vec<f64> = graph.iter().map(|g| g.lambda2_delivered).collect();
        RunMetrics {
            values: [
                formation_rms_m,
                mean(&late),
                mean(&l2),
                (configured > 0).then(|| delivered as f64 / configured as f64),
                fraction(&|g| g.components > 1),
                fraction(&|g| g.jointly_connected),
                None,
            ],
        }
    }
}

/// One point of the sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepRow {
    /// The point's value on each axis.
    pub values: Vec<toml::Value>,
    /// Runs that completed (and were read).
    pub completed: usize,
    /// Runs that did not.
    pub failed: usize,
    /// Per metric: mean and sample standard deviation over the completed runs (std 0 for one).
    pub stats: Vec<Option<(f64, f64)>>,
}

impl SweepRow {
    /// The row of a point whose `seeds` runs gave `runs` (the completed ones).
    pub fn of(values: Vec<toml::Value>, runs: &[&RunMetrics], seeds: u64) -> SweepRow {
        let stats = (0..METRICS.len())
            .map(|m| {
                let v: Vec<f64> = runs.iter().filter_map(|r| r.values[m]).collect();
                mean_std(&v)
            })
            .collect();
        let completed = runs.len();
        SweepRow { values, completed, failed: (seeds as usize).saturating_sub(completed), stats }
    }
}

/// Mean and sample standard deviation (n − 1; 0 for one value); None for none.
pub fn mean_std(v: &[f64]) -> Option<(f64, f64)> {
    if v.is_empty() {
        return None;
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 {
        v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    Some((mean, var.sqrt()))
}

/// A value as the tables print it: a string without its quotes.
pub fn show(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// `sweep.csv`: the axes' paths, then `<metric>_mean`, `<metric>_std` and the run counts.
pub fn write_csv(path: &Path, axes: &[Axis], rows: &[SweepRow]) -> anyhow::Result<()> {
    write_atomic_with(path, |w| {
        let mut csv = csv::Writer::from_writer(w);
        let mut header: Vec<String> = axes.iter().map(|a| a.path.clone()).collect();
        for (m, _) in METRICS {
            header.push(format!("{m}_mean"));
            header.push(format!("{m}_std"));
        }
        header.extend(["runs_completed".into(), "runs_failed".into()]);
        csv.write_record(&header)?;
        for row in rows {
            let mut record: Vec<String> = row.values.iter().map(show).collect();
            for s in &row.stats {
                match s {
                    Some((mean, std)) => record.extend([format!("{mean}"), format!("{std}")]),
                    None => record.extend([String::new(), String::new()]),
                }
            }
            record.extend([row.completed.to_string(), row.failed.to_string()]);
            csv.write_record(&record)?;
        }
        Ok(csv.flush()?)
    })
}

/// `sweep.md`: the command, the metrics' meaning and the table.
pub fn markdown(args: &SweepArgs, axes: &[Axis], rows: &[SweepRow]) -> String {
    let mut md = String::new();
    let sets: Vec<String> = args.set.iter().map(|s| format!("--set '{s}'")).collect();
    let _ = writeln!(md, "# Sweep of {}\n", args.config.display());
    let _ = writeln!(
        md,
        "`advswarm sweep {} {} --seeds {}`: {} points × {} seeds; mean ± std over the seeds \
         that completed.\n",
        args.config.display(),
        sets.join(" "),
        args.seeds,
        rows.len(),
        args.seeds
    );
    for (m, what) in METRICS {
        let _ = writeln!(md, "- `{m}`: {what}");
    }
    let mut header: Vec<String> = axes.iter().map(|a| format!("`{}`", a.path)).collect();
    header.extend(METRICS.iter().map(|(m, _)| m.to_string()));
    header.push("runs".into());
    let _ = writeln!(md, "\n| {} |", header.join(" | "));
    let _ = writeln!(md, "|{}", "---|".repeat(header.len()));
    for row in rows {
        let mut cells: Vec<String> = row.values.iter().map(show).collect();
        cells.extend(row.stats.iter().map(|s| match s {
            Some((mean, std)) => format!("{mean:.4} ± {std:.4}"),
            None => "–".into(),
        }));
        cells.push(if row.failed == 0 {
            row.completed.to_string()
        } else {
            format!("{} ({} failed)", row.completed, row.failed)
        });
        let _ = writeln!(md, "| {} |", cells.join(" | "));
    }
    md
}
