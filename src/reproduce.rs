//! `advswarm reproduce`: the paper's Tables I–III regenerated. Runs configs/paper/expNN.toml for
//! several seeds each (every run a full `advswarm run`: sim, agents and attacker processes over
//! Zenoh), then writes `tables.md` and `tables.csv` with our mean ± std beside the paper's value,
//! what only a simulator can add (the same RMS on ground truth, the attack as done against the
//! attack as seen), and a Fig. 5a/5b-style figure for Exp. 1, 3 and 8.

use crate::atomic::write_atomic;
use crate::experiment::Experiment;
use crate::perception::PerceptionSource;
use crate::report::{SeriesPanel, write_series_figure};
use crate::run::execute;
use crate::rundir::{self, RunDir};
use crate::runlog::{AttackRow, LogRow, read_rows, read_table};
use anyhow::Context;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `advswarm reproduce`.
#[derive(Debug, clap::Args)]
pub struct ReproduceArgs {
    /// Seeds per experiment (1, 2, …, S).
    #[arg(long, default_value_t = 10)]
    seeds: u64,
    /// Only these experiments, e.g. `1,3,8` (default: all 16).
    #[arg(long, value_delimiter = ',')]
    only: Vec<u32>,
    /// Output directory: tables.md, tables.csv, plots/ and runs/expNN/seed-S/.
    #[arg(long, default_value = "out/reproduce")]
    out: PathBuf,
    /// Where expNN.toml and paper-tables.csv are.
    #[arg(long, default_value = "configs/paper")]
    configs: PathBuf,
    /// The perception of every run, overriding the configs' `[perception] source`: `detector`
    /// (rendered frames through the ONNX detector, as shipped) or `oracle` (projected boxes, about
    /// fifty times faster).
    #[arg(long, value_enum)]
    perception: Option<PerceptionSource>,
}

/// The config a run uses: the file itself, or a copy with `[perception] source` overridden
/// (written beside the experiment's runs, so each run's config.toml is what it ran).
fn config_for(args: &ReproduceArgs, exp: u32) -> anyhow::Result<PathBuf> {
    let path = args.configs.join(format!("{}.toml", exp_name(exp)));
    let Some(source) = args.perception.map(PerceptionSource::as_str) else { return Ok(path) };
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let mut table: toml::Table =
        toml::from_str(&text).with_context(|| format!("{}: not TOML", path.display()))?;
    let section = table.entry("perception").or_insert_with(|| toml::Table::new().into());
    let Some(section) = section.as_table_mut() else {
        anyhow::bail!("{}: [perception] is not a table", path.display());
    };
    section.insert("source".into(), source.into());
    let dir = rundir::runs_of(&args.out, &exp_name(exp));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let derived = dir.join(format!("{}-{source}.toml", exp_name(exp)));
    let header = format!(
        "# {} with [perception] source = \"{source}\" (advswarm reproduce --perception)\n",
        path.display()
    );
    let text = header + &toml::to_string(&table)?;
    write_atomic(&derived, text.as_bytes())?;
    Ok(derived)
}

/// One row of the paper's tables (configs/paper/paper-tables.csv).
#[derive(Debug, Clone, serde::Deserialize)]
struct PaperRow {
    exp: u32,
    set: String,
    attack: String,
    mis_n: u32,
    mis_p: f64,
    spur_b: u32,
    spur_q: f64,
    rms_p21: f64,
    #[serde(rename = "sup_P")]
    sup_p: f64,
    #[serde(rename = "sum_P")]
    sum_p: f64,
}

/// `expNN`: an experiment of the paper, as its config and its runs are named.
fn exp_name(exp: u32) -> String {
    format!("exp{exp:02}")
}

/// What one run gave, for the robot of the paper's tables (robot 2, the target) and its pair
/// against robot 1.
#[derive(Debug, Clone, Default)]
pub(crate) struct RunMetrics {
    /// The robot the numbers are of ([`table_robot`]).
    pub(crate) robot: String,
    pub(crate) rms_p21: Option<f64>,
    pub(crate) rms_p21_truth: Option<f64>,
    pub(crate) sup_p: Option<f64>,
    pub(crate) sum_p: Option<f64>,
    /// sup and Σ of ‖P_k‖₂ from the robot's first fix on.
    pub(crate) sup_p_fix: Option<f64>,
    pub(crate) sum_p_fix: Option<f64>,
    pub(crate) missed: u64,
    /// Ticks with β_k = 1 in the attack log.
    pub(crate) induced: u64,
    pub(crate) ticks: u64,
    pub(crate) spurious_sent: u64,
    pub(crate) spurious_accepted: u64,
    /// `detector` or `oracle`, as the simulator reported it (sim.stats.json).
    pub(crate) perception: String,
}

/// Mean and sample standard deviation.
#[derive(Debug, Clone, Copy, Serialize)]
pub(crate) struct Stat {
    pub(crate) mean: f64,
    pub(crate) std: f64,
    pub(crate) n: usize,
}

pub(crate) fn stat(values: impl IntoIterator<Item = f64>) -> Option<Stat> {
    let v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    let n = v.len();
    let mean = v.iter().sum::<f64>() / n as f64;
    let var = if n > 1 {
        v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64
    } else {
        0.0
    };
    Some(Stat { mean, std: var.sqrt(), n })
}

pub(crate) fn fmt_stat(s: Option<Stat>, digits: usize) -> String {
    match s {
        // One run has no spread to show.
        Some(s) if s.n < 2 => format!("{:.*}", digits, s.mean),
        Some(s) => format!("{:.*} ± {:.*}", digits, s.mean, digits, s.std),
        None => "–".into(),
    }
}

/// Runs `advswarm reproduce`.
pub fn run(args: &ReproduceArgs) -> anyhow::Result<ExitCode> {
    let paper: Vec<PaperRow> = read_table(&args.configs.join("paper-tables.csv"))?;
    let chosen: Vec<&PaperRow> =
        paper.iter().filter(|r| args.only.is_empty() || args.only.contains(&r.exp)).collect();
    anyhow::ensure!(!chosen.is_empty(), "no experiment matches --only {:?}", args.only);
    anyhow::ensure!(args.seeds > 0, "--seeds must be at least 1");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    let total = chosen.len() as u64 * args.seeds;
    let started = Instant::now();
    let mut results: BTreeMap<u32, Vec<RunMetrics>> = BTreeMap::new();
    let mut failures = 0;
    let mut done = 0;
    for row in &chosen {
        let config = config_for(args, row.exp)?;
        for seed in 1..=args.seeds {
            let out = rundir::seed_run(&args.out, &exp_name(row.exp), seed);
            let run =
                runtime.block_on(execute(&config, Some(seed), Some(out.root().into()), false));
            done += 1;
            match run {
                Ok(r) if r.completed => {
                    results.entry(row.exp).or_default().push(metrics(&out)?);
                    eprintln!(
                        "[{done:>3}/{total}] exp{:02} seed {seed}: {:.2} s  (elapsed {:.0} s)",
                        row.exp,
                        r.wall_s,
                        started.elapsed().as_secs_f64()
                    );
                }
                Ok(_) => {
                    failures += 1;
                    eprintln!(
                        "[{done:>3}/{total}] exp{:02} seed {seed}: FAILED, see {}",
                        row.exp,
                        out.root().display()
                    );
                }
                Err(e) => {
                    failures += 1;
                    eprintln!("[{done:>3}/{total}] exp{:02} seed {seed}: {e:#}", row.exp);
                }
            }
        }
    }
    write_tables(&args.out, &chosen, &results, args.seeds)?;
    figure(&args.out, &chosen)?;
    eprintln!(
        "wrote {}/tables.md, tables.csv and plots/ ({} runs in {:.1} s, {failures} failed)",
        args.out.display(),
        total,
        started.elapsed().as_secs_f64()
    );
    Ok(if failures == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// The robot the paper's tables are about in experiment `exp`: the attack's (first) target,
/// and without an attack the paper's robot 2, `robots[1]`.
pub(crate) fn table_robot(exp: &Experiment) -> anyhow::Result<String> {
    let index = exp.attack_targets().first().copied().unwrap_or(1);
    let robot = exp.robots.get(index).with_context(|| {
        format!("experiment {} has no robot 2 for the paper's tables", exp.experiment.name)
    })?;
    Ok(robot.name.clone())
}

/// Reads one run's summary, log and attack log, for the robot of [`table_robot`] (from the
/// run's own config.toml).
pub(crate) fn metrics(run: &RunDir) -> anyhow::Result<RunMetrics> {
    let robot = table_robot(&run.experiment()?)?;
    let s = run.read_summary()?;
    let summary = run.summary_json();
    let r =
        s.robot(&robot).with_context(|| format!("{} has no robot {robot}", summary.display()))?;
    let pair = s.formation.pair_of(&robot);
    let mut m = RunMetrics {
        rms_p21: pair.and_then(|p| p.estimate.rms_m),
        rms_p21_truth: pair.and_then(|p| p.truth.and_then(|t| t.rms_m)),
        sup_p: r.p_norm.sup,
        sum_p: r.p_norm.sum,
        sup_p_fix: r.p_norm_from_fix.sup,
        sum_p_fix: r.p_norm_from_fix.sum,
        missed: r.missed as u64,
        ticks: r.ticks_logged as u64,
        perception: perception_of(run),
        ..RunMetrics::default()
    };
    // No attack log: the run had no attack on this robot, so nothing was induced or sent.
    let attack = run.attack_csv(&robot);
    if attack.exists() {
        let rows: Vec<AttackRow> = read_rows(&attack)?;
        let log: Vec<LogRow> = read_rows(&run.agent_csv(&robot))?;
        let by_tick: BTreeMap<u64, &AttackRow> = rows.iter().map(|r| (r.tick, r)).collect();
        m.induced = rows.iter().filter(|r| r.misclassification_active).count() as u64;
        m.spurious_sent = rows.iter().map(|r| u64::from(r.spurious_added)).sum();
        // Spurious boxes are appended after the real ones: an accepted index past those is one.
        m.spurious_accepted = log
            .iter()
            .filter(|l| match (l.accepted_box, by_tick.get(&l.tick)) {
                (Some(i), Some(a)) => {
                    a.spurious_added > 0
                        && !a.lost
                        && i >= a.boxes_out.saturating_sub(a.spurious_added)
                }
                _ => false,
            })
            .count() as u64;
    }
    m.robot = robot;
    Ok(m)
}

/// The perception a run used, from its sim.stats.json ("?" when unreadable: the tables are
/// still worth writing without that column).
fn perception_of(run: &RunDir) -> String {
    match run.read_sim_stats() {
        Ok(s) => s.perception,
        Err(e) => {
            tracing::warn!("perception unknown: {e:#}");
            "?".into()
        }
    }
}

/// The distinct perceptions of a set of runs, e.g. "detector" or "detector, oracle".
fn perceptions<'a>(runs: impl IntoIterator<Item = &'a RunMetrics>) -> String {
    let set: std::collections::BTreeSet<&str> =
        runs.into_iter().map(|m| m.perception.as_str()).collect();
    if set.is_empty() { "–".into() } else { set.into_iter().collect::<Vec<_>>().join(", ") }
}

fn write_tables(
    out: &Path,
    chosen: &[&PaperRow],
    results: &BTreeMap<u32, Vec<RunMetrics>>,
    seeds: u64,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    // In memory, then each file written whole (atomically): a full disk leaves an earlier
    // batch's tables or none, never half a table.
    let mut csv = csv::Writer::from_writer(Vec::new());
    csv.write_record([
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
        "sup_P_mean",
        "sup_P_std",
        "sup_P_paper",
        "sum_P_mean",
        "sum_P_std",
        "sum_P_paper",
        "sup_P_from_fix_mean",
        "sup_P_from_fix_std",
        "sum_P_from_fix_mean",
        "sum_P_from_fix_std",
        "rms_p21_truth_mean",
        "rms_p21_truth_std",
        "misclassified_rate_mean",
        "missed_by_estimator_mean",
        "induced_by_attacker_mean",
        "spurious_sent_mean",
        "spurious_accepted_mean",
        "perception",
    ])?;
    let mut md = String::new();
    writeln!(md, "# The paper's Tables I–III, reproduced\n")?;
    let all = perceptions(results.values().flatten());
    let camera = match all.as_str() {
        "detector" => "rendered camera frames through the ONNX detector".to_owned(),
        "oracle" => "the oracle camera (projected boxes, no images)".to_owned(),
        other => format!("perception per row: {other}"),
    };
    writeln!(md, "**Perception: {all}** — {camera}.\n")?;
    writeln!(
        md,
        "Each row: mean ± std over {seeds} seed{} of our run (lockstep, simulator; robot 2 \
         attacked) beside the paper's value (real Tellos, one run). RMS of \
         (p̂₂ − p̂₁) − p*₂₁ in x-y for t ≥ 10 s; sup and Σ of ‖P_k‖₂ over k ≥ 1 for robot 2 \
         (the paper's window), and over the ticks from robot 2's first associated position on \
         (\"from fix\": before it the filter has not locked on). \
         Truth RMS: the same on ground truth. β rate: fraction of ticks the attacker \
         misclassified; missed: ticks without an associated position, as the estimator counted \
         them, against those the attacker induced; spurious: boxes sent, and accepted by the gate.\n",
        if seeds == 1 { "" } else { "s" }
    )?;
    for set in ["I", "II", "III"] {
        let rows: Vec<&&PaperRow> = chosen.iter().filter(|r| r.set == set).collect();
        if rows.is_empty() {
            continue;
        }
        writeln!(md, "## Table {set}\n")?;
        writeln!(
            md,
            "| Exp. | attack | RMS p21 (m) | paper | sup ‖P‖₂ | from fix | paper | Σ ‖P‖₂ | from fix | paper | truth RMS (m) | β rate | missed / induced | spurious sent / accepted |"
        )?;
        writeln!(md, "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")?;
        for r in rows {
            let runs = results.get(&r.exp).map(Vec::as_slice).unwrap_or_default();
            let f = |g: fn(&RunMetrics) -> Option<f64>| stat(runs.iter().filter_map(g));
            let rms = f(|m| m.rms_p21);
            let sup = f(|m| m.sup_p);
            let sum = f(|m| m.sum_p);
            let sup_fix = f(|m| m.sup_p_fix);
            let sum_fix = f(|m| m.sum_p_fix);
            let truth = f(|m| m.rms_p21_truth);
            let rate = f(|m| (m.ticks > 0).then(|| m.induced as f64 / m.ticks as f64));
            let missed = f(|m| Some(m.missed as f64));
            let induced = f(|m| Some(m.induced as f64));
            let sent = f(|m| Some(m.spurious_sent as f64));
            let accepted = f(|m| Some(m.spurious_accepted as f64));
            let what = match r.attack.as_str() {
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
            };
            let mean = |s: Option<Stat>| s.map_or("–".into(), |s| format!("{:.0}", s.mean));
            writeln!(
                md,
                "| {} | {what} | {} | {:.2} | {} | {} | {:.2} | {} | {} | {:.2} | {} | {} | {} / {} | {} / {} |",
                r.exp,
                fmt_stat(rms, 3),
                r.rms_p21,
                fmt_stat(sup, 2),
                fmt_stat(sup_fix, 2),
                r.sup_p,
                fmt_stat(sum, 1),
                fmt_stat(sum_fix, 1),
                r.sum_p,
                fmt_stat(truth, 3),
                rate.map_or("–".into(), |s| format!("{:.3}", s.mean)),
                mean(missed),
                mean(induced),
                mean(sent),
                mean(accepted),
            )?;
            let num = |s: Option<Stat>, std: bool| {
                s.map_or(String::new(), |s| format!("{}", if std { s.std } else { s.mean }))
            };
            csv.write_record([
                r.exp.to_string(),
                r.set.clone(),
                r.attack.clone(),
                r.mis_n.to_string(),
                r.mis_p.to_string(),
                r.spur_b.to_string(),
                r.spur_q.to_string(),
                runs.len().to_string(),
                num(rms, false),
                num(rms, true),
                r.rms_p21.to_string(),
                num(sup, false),
                num(sup, true),
                r.sup_p.to_string(),
                num(sum, false),
                num(sum, true),
                r.sum_p.to_string(),
                num(sup_fix, false),
                num(sup_fix, true),
                num(sum_fix, false),
                num(sum_fix, true),
                num(truth, false),
                num(truth, true),
                num(rate, false),
                num(missed, false),
                num(induced, false),
                num(sent, false),
                num(accepted, false),
                perceptions(runs),
            ])?;
        }
        writeln!(md)?;
    }
    writeln!(
        md,
        "![‖P_k‖₂ and observability ratio, Exp. 1, 3, 8](plots/fig5ab.png) ([SVG](plots/fig5ab.svg))"
    )?;
    let csv = csv.into_inner().map_err(|e| anyhow::anyhow!("{}", e.error()))?;
    write_atomic(&out.join("tables.csv"), &csv)?;
    write_atomic(&out.join("tables.md"), md.as_bytes())
}

/// ‖P_k‖₂ and the observability ratio of robot 2 against time for Exp. 1, 3 and 8 (seed 1),
/// like the paper's Fig. 5a/5b; a run that failed (no config or log) is left out of it.
fn figure(out: &Path, chosen: &[&PaperRow]) -> anyhow::Result<()> {
    let mut p_norm = Vec::new();
    let mut obs = Vec::new();
    for exp in [1, 3, 8] {
        if !chosen.iter().any(|r| r.exp == exp) {
            continue;
        }
        let run = rundir::seed_run(out, &exp_name(exp), 1);
        let Ok(robot) = run.experiment().and_then(|e| table_robot(&e)) else { continue };
        let Ok(rows) = read_rows::<LogRow>(&run.agent_csv(&robot)) else { continue };
        p_norm
            .push((format!("Exp. {exp}"), rows.iter().skip(1).map(|r| (r.t, r.p_norm2)).collect()));
        obs.push((format!("Exp. {exp}"), rows.iter().map(|r| (r.t, r.obs_ratio)).collect()));
    }
    if p_norm.is_empty() {
        return Ok(());
    }
    write_series_figure(
        &out.join("plots"),
        "fig5ab",
        vec![
            SeriesPanel {
                caption: "‖P_k‖₂ of robot 2 (Fig. 5a)".into(),
                y_desc: "‖P_k‖₂".into(),
                series: p_norm,
            },
            SeriesPanel {
                caption: "observability ratio of robot 2 (Fig. 5b)".into(),
                y_desc: "Tr(W_AD)/Tr(W_SD)".into(),
                series: obs,
            },
        ],
    )
}
