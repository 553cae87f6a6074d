//! The launcher's last step: the processes' logs joined into `log.csv` and the report written
//! from it (also `advswarm report`, for runs started by hand).

use crate::report::{self, ReportInput, RobotInfo};
use advswarm_experiment::Experiment;
use advswarm_experiment::rundir::RunDir;
use advswarm_experiment::runlog::{self, LogRow, TruthRow};
use advswarm_experiment::stats::RunStats;
use advswarm_experiment::summary::Summary;
use anyhow::Context;
use std::path::Path;

/// Joins the logs into `log.csv` and writes the report; returns a one-paragraph summary.
pub(super) fn gather_and_report(
    exp: &Experiment,
    out: &RunDir,
    seed: u64,
    config: &Path,
    run: RunStats,
) -> anyhow::Result<String> {
    let mut rows: Vec<LogRow> = Vec::new();
    for r in &exp.robots {
        let path = out.agent_csv(&r.name);
        if path.exists() {
            rows.extend(runlog::read_rows::<LogRow>(&path)?);
        } else {
            tracing::warn!("no log from agent {}", r.name);
        }
    }
    let truth_path = out.truth_csv();
    let truth: Vec<TruthRow> =
        if truth_path.exists() { runlog::read_rows(&truth_path)? } else { Vec::new() };
    runlog::fill_truth(&mut rows, &truth);
    rows.sort_by(|a, b| {
        a.tick.cmp(&b.tick).then_with(|| {
            let ia = exp.robot_index(&a.robot);
            let ib = exp.robot_index(&b.robot);
            ia.cmp(&ib)
        })
    });
    // Whole and atomic: a full disk leaves no half log.csv for a later `advswarm report`.
    runlog::write_rows(&out.log_csv(), &rows)?;
    let delivered = super::delivered::write(exp, out, &rows)?;
    let robots: Vec<RobotInfo> =
        exp.robots.iter().enumerate().map(|(i, r)| robot_info(exp, i, r)).collect();
    let input = ReportInput {
        experiment: &exp.experiment.name,
        description: &exp.experiment.description,
        config_path: &config.display().to_string(),
        seed,
        clock: exp.experiment.clock.as_str(),
        bus: exp.security.mode.as_str(),
        robots: &robots,
        rows: &rows,
        truth: &truth,
        expected_ticks: Some(exp.experiment.ticks),
        frame_ticks: exp.frame_ticks(),
        rms_from_s: exp.experiment.rms_from_s,
        schedule: Some(exp.schedule()),
        run,
    };
    let summary = report::write_report(out.root(), &input)?;
    // The report's last section: the graph that delivered (its files are written already).
    let mut md = std::fs::read_to_string(out.report_md())
        .with_context(|| format!("cannot read {}", out.report_md().display()))?;
    md.push_str(&delivered.markdown);
    advswarm_experiment::atomic::write_atomic(&out.report_md(), md.as_bytes())?;
    Ok(format!("{}\n{}", headline(&summary), delivered.terminal))
}

/// A few lines for the terminal: per robot the paper's table columns, per pair the formation RMS.
fn headline(summary: &Summary) -> String {
    let num = |x: Option<f64>| x.map_or("-".to_owned(), |f| format!("{f:.4}"));
    let mut lines = Vec::new();
    for r in &summary.per_robot {
        lines.push(format!(
            "  {}: missed {}, sup ||P||_2 {}, sum ||P||_2 {}, position RMS vs truth {} m",
            r.name,
            r.measurements.missed,
            num(r.covariance.p_norm.sup),
            num(r.covariance.p_norm.sum),
            num(r.position_error.rms_xy_m),
        ));
    }
    for (pair, p) in &summary.formation.pairs {
        lines.push(format!(
            // `{:?}`: "10.0 s", as the README shows it.
            "  formation RMS {pair} (t >= {:?} s): estimate {} m, truth {} m",
            summary.rms_from_s,
            num(p.estimate.rms_m),
            num(p.truth.and_then(|t| t.rms_m)),
        ));
    }
    if summary.partial {
        let what: Vec<String> = summary
            .missing
            .iter()
            .map(|m| {
                let log = m.log.name();
                format!("{} {log} lacks {} ticks", m.robot, m.count)
            })
            .collect();
        let what = if what.is_empty() { "no tick missing".to_owned() } else { what.join(", ") };
        lines.push(format!("  partial: {} ({what})", summary.run.outcome));
    }
    lines.join("\n")
}

/// Robot i as the report knows it: its name, its offset, the ticks `[[faults]]` takes its agent
/// away.
fn robot_info(
    exp: &Experiment,
    i: usize,
    r: &advswarm_experiment::robots::RobotSection,
) -> RobotInfo {
    let absent = exp
        .fault_plan()
        .on_agents()
        .filter(|(_, robot)| *robot == i)
        .map(|(f, _)| [f.from_tick, f.until_tick])
        .collect();
    RobotInfo { name: r.name.clone(), offset: r.offset, absent }
}
