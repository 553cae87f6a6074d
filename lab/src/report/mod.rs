//! The run report: `summary.json`, `report.md` and Fig. 5-style plots (PNG and SVG) of one run.
//!
//! After an experiment the launcher holds one [`LogRow`] per robot per tick (the merged
//! `log.csv`, truth filled in). [`summarize`] turns them into a [`Summary`], the numbers of the
//! paper's Tables I–III per robot and per pair plus data-quality counts; [`write_report`] writes
//! that summary, a Markdown report and the figures into a run directory:
//!
//! ```text
//! out_dir/summary.json          Summary (serde_json, pretty)
//! out_dir/report.md             headline table, team metrics, figures, run statistics
//! out_dir/plots/<name>.png      BitMapBackend
//! out_dir/plots/<name>.svg      SVGBackend
//! ```
//!
//! Figures ([`FIGURES`]): `p_norm` (Fig. 5a), `observability` (Fig. 5b), `positions` (Fig. 5c/d),
//! `formation_error`, `iteration_time`, `topology` (agreement inside components, λ₂ and the
//! graph sequence).
//!
//! Robustness: rows are matched across robots by tick, never by position in the slice; rows of a
//! robot that is not in [`ReportInput::robots`] and repeated (robot, tick) rows are skipped and
//! counted; non-finite numbers are skipped and counted, so every number in the summary is finite
//! or `null`. Degenerate inputs (no rows, one robot, one row) give `Ok`, with `null` statistics
//! and figures whose caption says "no data"; the only errors are I/O and drawing errors, each
//! naming its file.

// until the launcher calls it

mod alarms;
mod coverage;
mod draw;
mod markdown;
mod plot;
mod rows;
mod summary;
#[cfg(test)]
mod tests;
mod topology;

// Re-exported for the launcher (unused until it calls the report).
#[allow(unused_imports)]
pub use plot::{FIGURES, PointsPanel, SeriesPanel, write_points_figure, write_series_figure};

use advswarm_experiment::atomic::write_atomic;
use advswarm_experiment::rundir::RunDir;
use advswarm_experiment::runlog::{LogRow, TruthRow};
use advswarm_experiment::stats::RunStats;
use advswarm_experiment::summary::Summary;
use anyhow::Context;
use std::path::Path;

/// A robot of the run, in config order.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotInfo {
    /// Robot name, as in the log rows' `robot` column.
    pub name: String,
    /// Formation offset p*_i in world x-y, m.
    pub offset: [f64; 2],
    /// Ticks [from, until) the run planned its agent away (`[[faults]]` crash or pause): its
    /// log lacks them on purpose, which makes no run partial.
    pub absent: Vec<[u64; 2]>,
}

/// Everything the report is made from.
#[derive(Debug, Clone)]
pub struct ReportInput<'a> {
    /// Experiment name, e.g. "exp01".
    pub experiment: &'a str,
    /// One line from the config.
    pub description: &'a str,
    /// Path of the config file the run was made from.
    pub config_path: &'a str,
    /// Seed of the run.
    pub seed: u64,
    /// "lockstep" or "realtime".
    pub clock: &'a str,
    /// The bus's `[security] mode`: "usrpwd", "tls" or "none" (an open bus).
    pub bus: &'a str,
    /// The robots in config order; `robots[0]` is "robot 1" of the paper, the reference of the
    /// pair metrics.
    pub robots: &'a [RobotInfo],
    /// One row per robot per tick, in any order.
    pub rows: &'a [LogRow],
    /// The simulator's truth (`truth.csv`), in any order: the formation metrics on truth use
    /// it where the rows have none (a robot whose agent stopped); may be empty.
    pub truth: &'a [TruthRow],
    /// The experiment's ticks, when known: ticks of `0..expected_ticks` missing from a robot's
    /// rows or the truth make the summary `partial`.
    pub expected_ticks: Option<u64>,
    /// The longest run of ticks a robot's log may skip and lack nothing: 1 when every tick has
    /// its row; a camera frame's clock ticks when a robot's ticks are its frames (drones
    /// streaming to the detector). The pair metrics then pair a robot's row with the other's
    /// latest row within that many ticks.
    pub frame_ticks: u64,
    /// RMS metrics use only samples with t ≥ this (s); the paper's 10 s, "to exclude the effects
    /// of initial conditions". A non-finite value is taken as 0 (all samples count).
    pub rms_from_s: f64,
    /// σ(t) of the run, when known (the topology figure and summary section need it).
    pub schedule: Option<&'a advswarm_experiment::topology::Schedule>,
    /// Run statistics from the launcher (wall time, the processes' stats files, per-process
    /// exit status …), copied into `summary.json` under "run".
    pub run: RunStats,
}

/// Computes the summary of a run; never panics, every number in it is finite or `None`.
pub fn summarize(input: &ReportInput) -> Summary {
    summary::summarize(input)
}

/// Writes `out_dir/summary.json`, then `out_dir/plots/<name>.png` and `.svg` for every figure of
/// [`FIGURES`], then `out_dir/report.md`, creating the directories as needed, and returns the
/// summary. Each file is written atomically ([`write_atomic`]: complete or not at all, an earlier
/// run's file left as it was). An error names the file that could not be written (a drawing
/// error stops at that figure; `summary.json` is written first so that it survives a plotting
/// failure).
pub fn write_report(out_dir: &Path, input: &ReportInput) -> anyhow::Result<Summary> {
    let summary = summarize(input);
    let run = RunDir::new(out_dir);
    let plots = run.plots();
    std::fs::create_dir_all(&plots)
        .with_context(|| format!("cannot create {}", plots.display()))?;

    advswarm_experiment::rundir::write_json(&run.summary_json(), &summary)?;
    plot::write_all(&plots, input)?;
    write_atomic(&run.report_md(), markdown::render(input, &summary).as_bytes())?;
    Ok(summary)
}
