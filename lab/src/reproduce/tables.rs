//! tables.md and tables.csv of `advswarm reproduce`: our mean ± std beside the paper's value for
//! every row of Tables I–III, each metric marked with whether the paper's value reproduces
//! ([`fidelity`](super::fidelity)), and the score's summary line.

use super::fidelity::{self, Score};
use super::{PaperRow, Stat, TableMetrics, fmt_stat, perceptions, stat};
use crate::predict::Prediction;
use advswarm_experiment::atomic::write_atomic;
use anyhow::Context;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

/// The columns of tables.csv, in order; [`csv_row`] fills one row of them.
const CSV_HEADER: [&str; 38] = [
    "exp",
    "set",
    "attack",
    "mis_n",
    "mis_p",
    "spur_b",
    "spur_q",
    "runs",
    "rms_p21_mean",
    "rms_p21_std",
    "rms_p21_paper",
    "rms_p21_reproduced",
    "sup_P_mean",
    "sup_P_std",
    "sup_P_paper",
    "sup_P_reproduced",
    "sum_P_mean",
    "sum_P_std",
    "sum_P_paper",
    "sum_P_reproduced",
    "sup_P_from_fix_mean",
    "sup_P_from_fix_std",
    "sup_P_from_fix_reproduced",
    "sum_P_from_fix_mean",
    "sum_P_from_fix_std",
    "sum_P_from_fix_reproduced",
    "sup_P_predicted_mean",
    "sup_P_predicted_std",
    "sum_P_predicted_mean",
    "sum_P_predicted_std",
    "rms_p21_truth_mean",
    "rms_p21_truth_std",
    "misclassified_rate_mean",
    "missed_by_estimator_mean",
    "induced_by_attacker_mean",
    "spurious_sent_mean",
    "spurious_accepted_mean",
    "perception",
];

/// Writes tables.md, tables.csv and fidelity.json into `out`; returns the fidelity score.
pub(super) fn write_tables(
    out: &Path,
    chosen: &[&PaperRow],
    results: &BTreeMap<u32, Vec<TableMetrics>>,
    predicted: &BTreeMap<u32, Prediction>,
    seeds: u64,
    variant: &str,
) -> anyhow::Result<Score> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    // In memory, then each file written whole (atomically): a full disk leaves an earlier
    // batch's tables or none, never half a table.
    let mut csv = csv::Writer::from_writer(Vec::new());
    csv.write_record(CSV_HEADER)?;
    let mut md = String::new();
    let mut score = Score::default();
    write_preamble(&mut md, results, seeds, variant)?;
    for set in ["I", "II", "III"] {
        let rows: Vec<&&PaperRow> = chosen.iter().filter(|r| r.set == set).collect();
        if rows.is_empty() {
            continue;
        }
        write_table_head(&mut md, set)?;
        for r in rows {
            let runs = results.get(&r.exp).map(Vec::as_slice).unwrap_or_default();
            let stats = RowStats::of(runs, predicted.get(&r.exp));
            let verdicts = Verdicts::judge(r, &stats);
            verdicts.tally(&mut score);
            write_md_row(&mut md, r, &stats, &verdicts)?;
            csv.write_record(csv_row(r, runs, &stats, &verdicts))?;
        }
        writeln!(md)?;
    }
    write_footer(&mut md, &score)?;
    let csv = csv.into_inner().map_err(|e| anyhow::anyhow!("{}", e.error()))?;
    write_atomic(&out.join("tables.csv"), &csv)?;
    write_atomic(&out.join("tables.md"), md.as_bytes())?;
    let json = serde_json::to_vec_pretty(&serde_json::json!({
        "variant": variant,
        "seeds": seeds,
        "score": score,
    }))?;
    write_atomic(&out.join("fidelity.json"), &json)?;
    Ok(score)
}

/// The title of tables.md, the perception and variant the runs used, and the legend of the
/// columns, so the tables read on their own.
fn write_preamble(
    md: &mut String,
    results: &BTreeMap<u32, Vec<TableMetrics>>,
    seeds: u64,
    variant: &str,
) -> anyhow::Result<()> {
    writeln!(md, "# The paper's Tables I–III, reproduced\n")?;
    let all = perceptions(results.values().flatten());
    let camera = match all.as_str() {
        "detector" => "rendered camera frames through the ONNX detector".to_owned(),
        "oracle" => "the oracle camera (projected boxes, no images)".to_owned(),
        other => format!("perception per row: {other}"),
    };
    writeln!(md, "**Perception: {all}** — {camera}.\n")?;
    if variant != "paper" {
        writeln!(
            md,
            "**Variant: {variant}** — readings of the paper changed in every run's config \
             (docs/fidelity.md).\n"
        )?;
    }
    writeln!(
        md,
        "Each row: mean ± std over {seeds} seed{} of our run (lockstep, simulator; robot 2 \
         attacked) beside the paper's value (real Tellos, one run). RMS of \
         (p̂₂ − p̂₁) − p*₂₁ in x-y for t ≥ 10 s; sup and Σ of ‖P_k‖₂ over k ≥ 1 for robot 2 \
         (the paper's window), and over the ticks from robot 2's first associated position on \
         (\"from fix\": before it the filter has not locked on). \
         Predicted: Σ ‖P_k‖₂ from the filter's Riccati recursion alone over the same seeds' \
         attack schedules (`advswarm predict`, no simulation). \
         Truth RMS: the same on ground truth. β rate: fraction of ticks the attacker \
         misclassified; missed: ticks without an associated position, as the estimator counted \
         them, against those the attacker induced; spurious: boxes sent, and accepted by the gate.\n",
        if seeds == 1 { "" } else { "s" }
    )?;
    Ok(())
}

/// The heading and the Markdown table header of one of the paper's tables (`set`: I, II, III).
fn write_table_head(md: &mut String, set: &str) -> anyhow::Result<()> {
    writeln!(md, "## Table {set}\n")?;
    writeln!(
        md,
        "| Exp. | attack | RMS p21 (m) | paper | sup ‖P‖₂ | from fix | paper | Σ ‖P‖₂ | from fix | predicted | paper | truth RMS (m) | β rate | missed / induced | spurious sent / accepted |"
    )?;
    writeln!(md, "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")?;
    Ok(())
}

/// Our statistics over the seeds of one experiment, and the filter-only prediction for it.
struct RowStats {
    rms: Option<Stat>,
    sup: Option<Stat>,
    sum: Option<Stat>,
    sup_fix: Option<Stat>,
    sum_fix: Option<Stat>,
    truth: Option<Stat>,
    sup_pred: Option<Stat>,
    sum_pred: Option<Stat>,
    rate: Option<Stat>,
    missed: Option<Stat>,
    induced: Option<Stat>,
    sent: Option<Stat>,
    accepted: Option<Stat>,
}

impl RowStats {
    /// Mean ± std of every metric over `runs` (one per seed), with the `prediction`'s sup and Σ.
    fn of(runs: &[TableMetrics], prediction: Option<&Prediction>) -> Self {
        let f = |g: fn(&TableMetrics) -> Option<f64>| stat(runs.iter().filter_map(g));
        RowStats {
            rms: f(|m| m.rms_p21),
            sup: f(|m| m.sup_p),
            sum: f(|m| m.sum_p),
            sup_fix: f(|m| m.sup_p_fix),
            sum_fix: f(|m| m.sum_p_fix),
            truth: f(|m| m.rms_p21_truth),
            sup_pred: prediction.and_then(|p| p.sup_p),
            sum_pred: prediction.and_then(|p| p.sum_p),
            rate: f(|m| (m.ticks > 0).then(|| m.induced as f64 / m.ticks as f64)),
            missed: f(|m| Some(m.missed as f64)),
            induced: f(|m| Some(m.induced as f64)),
            sent: f(|m| Some(m.spurious_sent as f64)),
            accepted: f(|m| Some(m.spurious_accepted as f64)),
        }
    }
}

/// Whether each of the paper's values of one row reproduces in ours ([`fidelity::reproduced`]).
struct Verdicts {
    rms: Option<bool>,
    sup: Option<bool>,
    sum: Option<bool>,
    sup_fix: Option<bool>,
    sum_fix: Option<bool>,
}

impl Verdicts {
    /// Judges the paper's row `r` against our `stats`.
    fn judge(r: &PaperRow, stats: &RowStats) -> Self {
        Verdicts {
            rms: fidelity::reproduced(r.rms_p21, stats.rms),
            sup: fidelity::reproduced(r.sup_p, stats.sup),
            sum: fidelity::reproduced(r.sum_p, stats.sum),
            sup_fix: fidelity::reproduced(r.sup_p, stats.sup_fix),
            sum_fix: fidelity::reproduced(r.sum_p, stats.sum_fix),
        }
    }

    /// Counts this row's verdicts into the fidelity `score`.
    fn tally(&self, score: &mut Score) {
        score.rms_p21.add(self.rms);
        score.sup_p.add(self.sup);
        score.sum_p.add(self.sum);
        score.sup_p_from_fix.add(self.sup_fix);
        score.sum_p_from_fix.add(self.sum_fix);
    }
}

/// The attack of a paper row as the tables name it: the binomial misclassification, the
/// spurious boxes, both, or none.
fn attack_label(r: &PaperRow) -> String {
    match r.attack.as_str() {
        "none" => "none".to_owned(),
        "misclassification" => format!("Bin({}, {})", r.mis_n, r.mis_p),
        "spurious" => format!("b = {}, q = {:.0} %", r.spur_b, r.spur_q * 100.0),
        _ => format!(
            "Bin({}, {}) + b = {}, q = {:.0} %",
            r.mis_n,
            r.mis_p,
            r.spur_b,
            r.spur_q * 100.0
        ),
    }
}

/// One experiment's line of a Markdown table: ours beside the paper's, with the verdicts.
fn write_md_row(md: &mut String, r: &PaperRow, s: &RowStats, v: &Verdicts) -> anyhow::Result<()> {
    let what = attack_label(r);
    let mean = |s: Option<Stat>| s.map_or("–".into(), |s| format!("{:.0}", s.mean));
    writeln!(
        md,
        "| {} | {what} | {} | {:.2} {} | {} | {} | {:.2} {}{} | {} | {} | {} | {:.2} {}{} | {} | {} | {} / {} | {} / {} |",
        r.exp,
        fmt_stat(s.rms, 3),
        r.rms_p21,
        fidelity::mark(v.rms),
        fmt_stat(s.sup, 2),
        fmt_stat(s.sup_fix, 2),
        r.sup_p,
        fidelity::mark(v.sup),
        fix_mark(v.sup, v.sup_fix),
        fmt_stat(s.sum, 1),
        fmt_stat(s.sum_fix, 1),
        fmt_stat(s.sum_pred, 1),
        r.sum_p,
        fidelity::mark(v.sum),
        fix_mark(v.sum, v.sum_fix),
        fmt_stat(s.truth, 3),
        s.rate.map_or("–".into(), |s| format!("{:.3}", s.mean)),
        mean(s.missed),
        mean(s.induced),
        mean(s.sent),
        mean(s.accepted),
    )?;
    Ok(())
}

/// One experiment's row of tables.csv, in the order of [`CSV_HEADER`]; a metric without runs
/// is an empty cell.
fn csv_row(r: &PaperRow, runs: &[TableMetrics], s: &RowStats, v: &Verdicts) -> [String; 38] {
    let num = |s: Option<Stat>, std: bool| {
        s.map_or(String::new(), |s| format!("{}", if std { s.std } else { s.mean }))
    };
    [
        r.exp.to_string(),
        r.set.clone(),
        r.attack.clone(),
        r.mis_n.to_string(),
        r.mis_p.to_string(),
        r.spur_b.to_string(),
        r.spur_q.to_string(),
        runs.len().to_string(),
        num(s.rms, false),
        num(s.rms, true),
        r.rms_p21.to_string(),
        fidelity::csv_cell(v.rms),
        num(s.sup, false),
        num(s.sup, true),
        r.sup_p.to_string(),
        fidelity::csv_cell(v.sup),
        num(s.sum, false),
        num(s.sum, true),
        r.sum_p.to_string(),
        fidelity::csv_cell(v.sum),
        num(s.sup_fix, false),
        num(s.sup_fix, true),
        fidelity::csv_cell(v.sup_fix),
        num(s.sum_fix, false),
        num(s.sum_fix, true),
        fidelity::csv_cell(v.sum_fix),
        num(s.sup_pred, false),
        num(s.sup_pred, true),
        num(s.sum_pred, false),
        num(s.sum_pred, true),
        num(s.truth, false),
        num(s.truth, true),
        num(s.rate, false),
        num(s.missed, false),
        num(s.induced, false),
        num(s.sent, false),
        num(s.accepted, false),
        perceptions(runs),
    ]
}

/// The score's summary line, how a value is judged, and the figure of ‖P_k‖₂ below the tables.
fn write_footer(md: &mut String, score: &Score) -> anyhow::Result<()> {
    writeln!(md, "**{}.**\n", score.summary_line())?;
    writeln!(
        md,
        "A paper value reproduces (✓) when it lies inside our mean ± {}σ or within ±{:.0} % of \
         our mean (✗ otherwise, – without runs); the mark after it judges our paper-window value, \
         and a second mark, in brackets, the same metric from the first fix on where the two \
         differ. tables.csv has a `*_reproduced` column per metric, fidelity.json the counts.\n",
        fidelity::SIGMAS,
        fidelity::RELATIVE_TOLERANCE * 100.0
    )?;
    writeln!(
        md,
        "![‖P_k‖₂ and observability ratio, Exp. 1, 3, 8](plots/fig5ab.png) ([SVG](plots/fig5ab.svg))"
    )?;
    Ok(())
}

/// The from-fix verdict in brackets, only where it differs from the paper-window verdict
/// (printed just before it), so a row reads "1.40 ✗ (✓)": not in the paper's window, yes from
/// the first fix on.
fn fix_mark(paper_window: Option<bool>, from_fix: Option<bool>) -> String {
    if from_fix == paper_window || from_fix.is_none() {
        String::new()
    } else {
        format!(" ({})", fidelity::mark(from_fix))
    }
}
