//! The launcher's last step: the processes' logs joined into `log.csv` and the report written
//! from it (also `advswarm report`, for runs started by hand).

use crate::report::{self, ReportInput, RobotInfo};
use advswarm_experiment::Experiment;
use advswarm_experiment::atomic::write_atomic_with;
use advswarm_experiment::rundir::RunDir;
use advswarm_experiment::runlog::{self, LogRow, TruthRow};
use advswarm_experiment::stats::RunStats;
use advswarm_experiment::summary::Summary;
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
    write_atomic_with(&out.log_csv(), |w| {
        let mut log = csv::Writer::from_writer(w);
        for row in &rows {
            log.serialize(row)?;
        }
        Ok(log.flush()?)
    })?;
    let graph = write_graph(exp, out, &rows)?;
    let robots: Vec<RobotInfo> =
        exp.robots.iter().map(|r| RobotInfo { name: r.name.clone(), offset: r.offset }).collect();
    let input = ReportInput {
        experiment: &exp.experiment.name,
        description: &exp.experiment.description,
        config_path: &config.display().to_string(),
        seed,
        clock: exp.experiment.clock.as_str(),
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
    Ok(format!("{}\n{graph}", headline(&summary)))
}

/// Ticks of the joint-connectivity window: one second of the run's ticks.
fn joint_window_ticks(exp: &Experiment) -> u64 {
    (1.0 / exp.tick_s()).round().max(1.0) as u64
}

/// `graph.csv` and `plots/graph.png`: the graph of σ(t) and the one that delivered, per tick;
/// returns a line for the terminal.
fn write_graph(exp: &Experiment, out: &RunDir, rows: &[LogRow]) -> anyhow::Result<String> {
    let graph = runlog::graph_rows(exp, rows, joint_window_ticks(exp));
    write_atomic_with(&out.graph_csv(), |w| {
        let mut csv = csv::Writer::from_writer(w);
        for row in &graph {
            csv.serialize(row)?;
        }
        Ok(csv.flush()?)
    })?;
    let series = |f: &dyn Fn(&runlog::GraphRow) -> Option<f64>| -> Vec<(f64, f64)> {
        graph.iter().filter_map(|g| f(g).map(|y| (g.t, y))).collect()
    };
    // Each fault's span of t, shaded on both panels.
    let clock = exp.lockstep_clock();
    let time = |k: u64| match exp.experiment.clock {
        advswarm_experiment::ClockKind::Lockstep => clock.time_s(k),
        advswarm_experiment::ClockKind::Realtime => k as f64 * exp.tick_s(),
    };
    let bands: Vec<(f64, f64, String)> = exp
        .fault_plan()
        .faults
        .iter()
        .map(|f| (time(f.from_tick), time(f.until_tick), "faults".to_owned()))
        .collect();
    report::write_series_figure(
        &out.plots(),
        "graph",
        vec![
            report::SeriesPanel {
                caption: "algebraic connectivity of the communication graph".into(),
                y_desc: "λ₂".into(),
                series: vec![
                    ("σ(t) as configured".into(), series(&|g| Some(g.lambda2_configured))),
                    ("as delivered".into(), series(&|g| Some(g.lambda2_delivered))),
                ],
                bands: bands.clone(),
            },
            report::SeriesPanel {
                caption: "formation disagreement on ground truth".into(),
                y_desc: "Σ ‖(x_i − p*_i) − (x_j − p*_j)‖², m²".into(),
                series: vec![("disagreement".into(), series(&|g| g.disagreement_m2))],
                bands,
            },
        ],
    )?;
    let events = runlog::reconvergence(exp, &graph);
    write_atomic_with(&out.reconvergence_csv(), |w| {
        let mut csv = csv::Writer::from_writer(w);
        for row in &events {
            csv.serialize(row)?;
        }
        Ok(csv.flush()?)
    })?;
    let n = graph.len().max(1) as f64;
    let mean = |f: &dyn Fn(&runlog::GraphRow) -> f64| graph.iter().map(f).sum::<f64>() / n;
    let split = graph.iter().filter(|g| g.components > 1).count() as f64 / n;
    let links = mean(&|g| f64::from(g.delivered_links))
        / mean(&|g| f64::from(g.configured_links)).max(1e-12);
    let took: Vec<f64> = events.iter().filter_map(|e| e.took_s).collect();
    let converged = if events.is_empty() {
        String::new()
    } else {
        let worst = took.iter().copied().fold(0.0, f64::max);
        let never = events.len() - took.len();
        format!(
            "\n  reconverged (per-pair RMS ≤ {} m) after {} of {} switches and faults, the slowest in {worst:.2} s{}",
            exp.topology.converged_m,
            took.len(),
            events.len(),
            if never > 0 { format!("; {never} never did") } else { String::new() }
        )
    };
    Ok(format!(
        "  delivered graph: {:.1} % of the configured links a tick, λ₂ mean {:.3} (configured {:.3}), split {:.1} % of ticks",
        100.0 * links,
        mean(&|g| g.lambda2_delivered),
        mean(&|g| g.lambda2_configured),
        100.0 * split,
    ) + &converged)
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
