//! The graph that delivered: after a run, from the joined log, `graph.csv` (per tick the graph
//! of σ(t) and the one whose messages arrived, with λ₂, components, joint connectivity and the
//! formation disagreement), `reconvergence.csv` (the time to converge after each switch and
//! fault), `plots/graph.png`, and their lines for the terminal and the report.

use crate::report;
use advswarm_experiment::Experiment;
use advswarm_experiment::rundir::RunDir;
use advswarm_experiment::runlog::{self, LogRow};
use std::fmt::Write as _;

/// Ticks of the joint-connectivity window: one second of the run's ticks.
fn joint_window_ticks(exp: &Experiment) -> u64 {
    (1.0 / exp.tick_s()).round().max(1.0) as u64
}

/// What the graph files say, for the terminal and the report.
pub(super) struct Delivered {
    /// Lines for the terminal.
    pub terminal: String,
    /// The report's section.
    pub markdown: String,
}

/// Writes `graph.csv`, `reconvergence.csv` and `plots/graph.png` (the graph of σ(t) and the one
/// that delivered, per tick, and the time to converge after each switch and fault).
pub(super) fn write(exp: &Experiment, out: &RunDir, rows: &[LogRow]) -> anyhow::Result<Delivered> {
    let graph = runlog::graph_rows(exp, rows, joint_window_ticks(exp));
    runlog::write_rows(&out.graph_csv(), &graph)?;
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
        // A crash lasts to the end of the run.
        .map(|f| {
            let until = f.until_tick.min(exp.experiment.ticks);
            (time(f.from_tick), time(until), "faults".to_owned())
        })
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
    runlog::write_rows(&out.reconvergence_csv(), &events)?;
    let n = graph.len().max(1) as f64;
    let mean = |f: &dyn Fn(&runlog::GraphRow) -> f64| graph.iter().map(f).sum::<f64>() / n;
    let split = graph.iter().filter(|g| g.components > 1).count() as f64 / n;
    let links = mean(&|g| f64::from(g.delivered_links))
        / mean(&|g| f64::from(g.configured_links)).max(1e-12);
    let took: Vec<f64> = events.iter().filter_map(|e| e.took_s).collect();
    let never = events.len() - took.len();
    let worst = took.iter().copied().fold(0.0, f64::max);
    let eps = exp.topology.converged_m;
    let (l2, l2_configured) = (mean(&|g| g.lambda2_delivered), mean(&|g| g.lambda2_configured));
    let mut terminal = format!(
        "  delivered graph: {:.1} % of the configured links a tick, λ₂ mean {l2:.3} (configured \
         {l2_configured:.3}), split {:.1} % of ticks",
        100.0 * links,
        100.0 * split,
    );
    if !events.is_empty() {
        let _ = write!(
            terminal,
            "\n  reconverged (per-pair RMS ≤ {eps} m) after {} of {} switches and faults, the \
             slowest in {worst:.2} s{}",
            took.len(),
            events.len(),
            if never > 0 { format!("; {never} never did") } else { String::new() }
        );
    }
    let mut markdown = String::from("\n## The graph that delivered\n\n");
    let _ = writeln!(
        markdown,
        "Per tick in `graph.csv` (plots/graph.png): of the links σ(t) gave, {:.1} % delivered a \
         usable state; λ₂ of the delivered graph averaged {l2:.3} against {l2_configured:.3} as \
         configured; it was split on {:.1} % of the ticks and jointly connected over the last \
         second on {:.1} %.",
        100.0 * links,
        100.0 * split,
        100.0 * graph.iter().filter(|g| g.jointly_connected).count() as f64 / n,
    );
    if !exp.fault_plan().is_empty() {
        let names: Vec<String> = exp
            .fault_plan()
            .faults
            .iter()
            .map(|f| match f.until_tick {
                u64::MAX => format!("{} (ticks k ≥ {})", f.name, f.from_tick),
                until => format!("{} (ticks {} ≤ k < {until})", f.name, f.from_tick),
            })
            .collect();
        let _ = writeln!(markdown, "\nFaults: {}.", names.join(", "));
    }
    if !events.is_empty() {
        let _ = writeln!(
            markdown,
            "\nConverged again (per-pair RMS disagreement ≤ {eps} m, `reconvergence.csv`):\n\n\
             | event | t (s) | took (s) |\n|---|---:|---:|"
        );
        for e in &events {
            let took = e.took_s.map_or("never".to_owned(), |t| format!("{t:.2}"));
            let _ = writeln!(markdown, "| {} | {:.2} | {took} |", e.event, e.t);
        }
    }
    Ok(Delivered { terminal, markdown })
}
