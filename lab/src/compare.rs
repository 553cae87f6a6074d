//! `advswarm compare-attacks`: the image-level attacks (pixels of robot 2's camera frames) beside
//! the detection-level attacks of the same strength (boxes of its detections), all on the learned
//! detector. Runs each config of `configs/attacks/attacks.csv` for a few seeds (a full `advswarm
//! run` each) and writes `attacks.md` and `attacks.csv`: what the attack did to the detector's
//! output, to what reached the estimator, and to the estimate.

use crate::batch;
use crate::paper::{Stat, fmt_stat, stat};
use crate::reproduce::{TableMetrics, metrics};
use advswarm_experiment::atomic::write_atomic;
use advswarm_experiment::rundir::{self, RunDir};
use advswarm_experiment::runlog::{LogRow, read_rows, read_table};
use advswarm_sim::render::LANDMARK_CLASS;
use anyhow::Context;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `advswarm compare-attacks`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// Seeds per attack (1, 2, …, S).
    #[arg(long, default_value_t = 1)]
    seeds: u64,
    /// Only these configs (names without .toml, e.g. `none,hide-occlusion`); default: all.
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// Where attacks.csv and the configs it names are.
    #[arg(long, default_value = "configs/attacks")]
    configs: PathBuf,
    /// Output directory: attacks.md, attacks.csv and runs/<name>/seed-S/.
    #[arg(long, default_value = "out/attacks")]
    out: PathBuf,
    /// Runs at once (default: one per core; each run is several processes).
    #[arg(long)]
    jobs: Option<usize>,
}

impl CompareArgs {
    /// Whether a config it runs asks for TLS (the process then needs Zenoh on one thread).
    pub fn wants_tls(&self) -> bool {
        advswarm_bus::security::dir_wants_tls(&self.configs)
    }
}

/// One row of configs/attacks/attacks.csv.
#[derive(Debug, Clone, Deserialize)]
struct Entry {
    config: String,
    pair: String,
    level: String,
    strength: String,
    attack: String,
}

impl Entry {
    fn name(&self) -> &str {
        self.config.trim_end_matches(".toml")
    }
}

/// One run's figures for robot 2.
#[derive(Debug, Clone, Default)]
struct AttackMetrics {
    run: TableMetrics,
    /// Fraction of frames in which the detector returned a landmark box (after image attacks,
    /// before detection-level ones).
    landmark_frames: Option<f64>,
    /// Landmark boxes per frame at the detector.
    landmark_boxes: Option<f64>,
    /// Boxes per tick that reached the estimator (after the attacker), all classes.
    boxes_in: f64,
    /// Fraction of ticks with a position associated (β̄_k = 1).
    fixes: f64,
    /// Fraction of frames whose pixels the attacker changed (image attacks).
    frames_attacked: Option<f64>,
    /// Largest L∞ change of an attacked frame, 0–255 units.
    linf: Option<u8>,
}

/// Runs `advswarm compare-attacks`.
pub fn run(args: &CompareArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.seeds > 0, "--seeds must be at least 1");
    let index = args.configs.join("attacks.csv");
    let entries: Vec<Entry> = read_table(&index)?;
    let chosen: Vec<Entry> = entries
        .into_iter()
        .filter(|e| args.only.is_empty() || args.only.iter().any(|o| o == e.name()))
        .collect();
    anyhow::ensure!(
        !chosen.is_empty(),
        "no config of {} matches --only {:?}",
        index.display(),
        args.only
    );
    let parallel = batch::parallelism(args.jobs)?;
    let started = Instant::now();
    let mut jobs = Vec::new();
    for (i, e) in chosen.iter().enumerate() {
        let config = args.configs.join(&e.config);
        for seed in 1..=args.seeds {
            let out = rundir::seed_run(&args.out, e.name(), seed);
            jobs.push(batch::Job {
                key: i,
                label: e.name().to_owned(),
                config: config.clone(),
                seed,
                out,
            });
        }
    }
    let total = jobs.len();
    let (mut ended, failures) = batch::run_all(jobs, parallel, |job| attack_metrics(&job.out))?;
    ended.sort_by_key(|(job, _)| (job.key, job.seed));
    let mut results: Vec<Vec<AttackMetrics>> = chosen.iter().map(|_| Vec::new()).collect();
    for (job, m) in ended {
        results[job.key].push(m);
    }
    write_report(&args.out, &chosen, &results, args.seeds)?;
    eprintln!(
        "wrote {}/attacks.md and attacks.csv ({total} runs in {:.0} s, {failures} failed)",
        args.out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(if failures == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// Reads one run's summary, the attacked robot's log, its detector stats and the image-attack
/// log (the robot: [`crate::paper::table_robot`], robot 2 in these configs).
fn attack_metrics(out: &RunDir) -> anyhow::Result<AttackMetrics> {
    let run = metrics(out)?;
    let robot = run.robot.clone();
    let log: Vec<LogRow> = read_rows(&out.agent_csv(&robot))?;
    let n = log.len().max(1) as f64;
    let mut m = AttackMetrics {
        boxes_in: log.iter().map(|r| f64::from(r.association.candidates)).sum::<f64>() / n,
        fixes: log.iter().filter(|r| r.association.accepted).count() as f64 / n,
        run,
        ..AttackMetrics::default()
    };
    // With the oracle there are no detector counters, and nothing to say about the detector.
    if let Some(p) = out.read_agent_stats(&robot)?.perception
        && p.frames > 0
    {
        let frames = p.frames as f64;
        let landmark = |by_class: &BTreeMap<u16, u64>| {
            by_class.get(&LANDMARK_CLASS).copied().unwrap_or(0) as f64 / frames
        };
        m.landmark_frames = Some(landmark(&p.frames_with_class));
        m.landmark_boxes = Some(landmark(&p.boxes_by_class));
    }
    // No camera log: no image models in this config.
    let image_log = out.image_attack_csv(&robot);
    if image_log.exists() {
        let rows: Vec<advswarm_experiment::runlog::ImageAttackRow> = read_rows(&image_log)?;
        let attacked = rows
            .iter()
            .filter(|r| r.status == advswarm_experiment::stats::ImageAttackStatus::Attacked)
            .count();
        m.frames_attacked = Some(attacked as f64 / rows.len().max(1) as f64);
        m.linf = rows.iter().map(|r| r.linf).max();
    }
    Ok(m)
}

fn pct(s: Option<Stat>) -> String {
    s.map_or("–".into(), |s| format!("{:.0} %", 100.0 * s.mean))
}

/// The columns of attacks.csv, in order; [`csv_row`] fills one row of them.
const CSV_HEADER: [&str; 18] = [
    "config",
    "pair",
    "level",
    "strength",
    "runs",
    "landmark_frames",
    "landmark_boxes_per_frame",
    "frames_attacked",
    "max_linf",
    "boxes_in_per_tick",
    "fixes",
    "missed",
    "induced",
    "rms_p21_mean",
    "rms_p21_std",
    "rms_p21_truth_mean",
    "sup_P_mean",
    "sum_P_mean",
];

/// Writes attacks.md and attacks.csv into `out`: one row per chosen config, its runs' means.
fn write_report(
    out: &Path,
    chosen: &[Entry],
    results: &[Vec<AttackMetrics>],
    seeds: u64,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    // In memory, then each file written whole (atomically): a full disk leaves an earlier
    // comparison's report or none, never half of one.
    let mut csv = csv::Writer::from_writer(Vec::new());
    csv.write_record(CSV_HEADER)?;
    let mut md = String::new();
    write_preamble(&mut md, seeds)?;
    for (e, runs) in chosen.iter().zip(results) {
        let stats = AttackStats::of(runs);
        write_md_row(&mut md, e, &stats)?;
        csv.write_record(csv_row(e, runs.len(), &stats))?;
    }
    let csv = csv.into_inner().map_err(|e| anyhow::anyhow!("{}", e.error()))?;
    write_atomic(&out.join("attacks.csv"), &csv)?;
    write_atomic(&out.join("attacks.md"), md.as_bytes())
}

/// The title of attacks.md, what was run, the legend of the columns, and the table header.
fn write_preamble(md: &mut String, seeds: u64) -> anyhow::Result<()> {
    writeln!(md, "# Image-level against detection-level attacks, on the learned detector\n")?;
    writeln!(
        md,
        "Exp. 1 (two robots, rendered frames through models/landmark-detector.onnx), robot 2 \
         attacked; mean over {seeds} seed(s). Pairs share a strength: the same Bin(n, p) schedule \
         or spurious-box parameters, or the same L∞ budget. *Detector*: frames in which the \
         detector found the landmark and its landmark boxes per frame (image attacks act before \
         it, detection-level ones after). *Estimator*: boxes per tick that reached it, ticks with a \
         position fix, missed measurements against those the attacker induced, the RMS of \
         (p̂₂ − p̂₁) − p*₂₁ (t ≥ 10 s) and its value on ground truth, sup and Σ of ‖P_k‖₂.\n"
    )?;
    writeln!(
        md,
        "| pair | level | attack | strength | detector: landmark frames | boxes / frame | pixels: frames changed, max L∞ | estimator: boxes / tick | fixes | missed / induced | RMS p21 (m) | truth RMS (m) | sup ‖P‖₂ | Σ ‖P‖₂ |"
    )?;
    writeln!(md, "|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")?;
    Ok(())
}

/// Mean ± std over one config's runs of every figure the report shows.
struct AttackStats {
    landmark: Option<Stat>,
    boxes: Option<Stat>,
    attacked: Option<Stat>,
    /// The largest L∞ change over the runs.
    linf: Option<u8>,
    boxes_in: Option<Stat>,
    fixes: Option<Stat>,
    missed: Option<Stat>,
    induced: Option<Stat>,
    rms: Option<Stat>,
    truth: Option<Stat>,
    sup: Option<Stat>,
    sum: Option<Stat>,
}

impl AttackStats {
    /// The statistics of `runs` (one per seed).
    fn of(runs: &[AttackMetrics]) -> Self {
        let f = |g: &dyn Fn(&AttackMetrics) -> Option<f64>| stat(runs.iter().filter_map(g));
        AttackStats {
            landmark: f(&|m| m.landmark_frames),
            boxes: f(&|m| m.landmark_boxes),
            attacked: f(&|m| m.frames_attacked),
            linf: runs.iter().filter_map(|m| m.linf).max(),
            boxes_in: f(&|m| Some(m.boxes_in)),
            fixes: f(&|m| Some(m.fixes)),
            missed: f(&|m| Some(m.run.missed as f64)),
            induced: f(&|m| Some(m.run.induced as f64)),
            rms: f(&|m| m.run.rms_p21),
            truth: f(&|m| m.run.rms_p21_truth),
            sup: f(&|m| m.run.sup_p),
            sum: f(&|m| m.run.sum_p),
        }
    }
}

/// One config's line of the Markdown table.
fn write_md_row(md: &mut String, e: &Entry, s: &AttackStats) -> anyhow::Result<()> {
    let mean = |s: Option<Stat>, d: usize| s.map_or("–".into(), |s| format!("{:.*}", d, s.mean));
    let pixels = match (s.attacked, s.linf) {
        (Some(a), Some(l)) => format!("{:.0} %, {l}", 100.0 * a.mean),
        _ => "–".into(),
    };
    writeln!(
        md,
        "| {} | {} | {} | {} | {} | {} | {pixels} | {} | {} | {} / {} | {} | {} | {} | {} |",
        e.pair,
        e.level,
        e.attack,
        e.strength,
        pct(s.landmark),
        mean(s.boxes, 2),
        mean(s.boxes_in, 2),
        pct(s.fixes),
        mean(s.missed, 0),
        mean(s.induced, 0),
        fmt_stat(s.rms, 3),
        fmt_stat(s.truth, 3),
        mean(s.sup, 2),
        mean(s.sum, 1),
    )?;
    Ok(())
}

/// One config's row of attacks.csv over its `runs` runs, in the order of [`CSV_HEADER`]; a
/// figure without runs is an empty cell.
fn csv_row(e: &Entry, runs: usize, s: &AttackStats) -> [String; 18] {
    let num = |s: Option<Stat>| s.map_or(String::new(), |s| s.mean.to_string());
    [
        e.name().to_owned(),
        e.pair.clone(),
        e.level.clone(),
        e.strength.clone(),
        runs.to_string(),
        num(s.landmark),
        num(s.boxes),
        num(s.attacked),
        s.linf.map_or(String::new(), |l| l.to_string()),
        num(s.boxes_in),
        num(s.fixes),
        num(s.missed),
        num(s.induced),
        num(s.rms),
        s.rms.map_or(String::new(), |s| s.std.to_string()),
        num(s.truth),
        num(s.sup),
        num(s.sum),
    ]
}
