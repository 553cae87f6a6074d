//! `advswarm reproduce`: the paper's Tables I–III regenerated. Runs configs/paper/expNN.toml for
//! several seeds each (every run a full `advswarm run`: sim, agents and attacker processes over
//! Zenoh), then writes `tables.md` and `tables.csv` with our mean ± std beside the paper's value,
//! what only a simulator can add (the same RMS on ground truth, the attack as done against the
//! attack as seen), and a Fig. 5a/5b-style figure for Exp. 1, 3 and 8.

use crate::paper::{Stat, fmt_stat, stat, table_robot};
use crate::report::{SeriesPanel, write_series_figure};
use advswarm_experiment::Experiment;
use advswarm_experiment::atomic::write_atomic;
use advswarm_experiment::perception::PerceptionSource;
use advswarm_experiment::rundir::{self, RunDir};
use advswarm_experiment::runlog::{AttackRow, LogRow, read_rows, read_table};
use anyhow::Context;
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

mod fidelity;
mod tables;

/// Arguments of `advswarm reproduce`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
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
    /// Runs at once (each is its own router, simulator, agents and attacker on a free port):
    /// a detector run keeps about 1.4 cores busy, waiting between its stages, so two on two
    /// cores finish sooner than one after the other. Default: the CPUs this process may use.
    #[arg(long)]
    jobs: Option<usize>,
    /// The Zenoh mode of every run's processes, overriding the configs' `[network] mode`:
    /// `peer` (direct links: a camera frame goes sim → agent in one hop, not two through the
    /// launcher's router, about a fifth less time and CPU a detector run) or `client`. A
    /// lockstep run's logs are the same bit for bit in either (tests/run.rs).
    #[arg(long, value_enum, default_value = "peer")]
    network_mode: advswarm_experiment::NetworkMode,
    /// Where expNN.toml and paper-tables.csv are.
    #[arg(long, default_value = "configs/paper")]
    configs: PathBuf,
    /// The perception of every run, overriding the configs' `[perception] source`: `detector`
    /// (rendered frames through the ONNX detector, as shipped) or `oracle` (projected boxes, about
    /// ten times faster).
    #[arg(long, value_enum)]
    perception: Option<PerceptionSource>,
    /// One reading of the paper where it is ambiguous (docs/fidelity.md), applied to every
    /// run's config: `paper` (its text and the reference code, the default), `first_detection`
    /// (track initiation from the first landmark box), `most_confident` (associate the most
    /// confident box inside the gate), `spurious_box_size` (spurious corners perturbed
    /// relative to the box size, not to their pixel coordinates), `loop_jitter` (each tick's
    /// T_s drawn from the paper's measured loop times, 20–109 ms around 35 ms), `overload`
    /// (0.6 ms of loop time per box beyond the first, the paper's 35 → 41 ms under 10 boxes).
    /// Several, comma-separated, combine: `--variant first_detection,most_confident`.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "paper")]
    variant: Vec<Variant>,
}

impl ReproduceArgs {
    /// Whether a config it runs asks for TLS (the process then needs Zenoh on one thread).
    pub fn wants_tls(&self) -> bool {
        advswarm_bus::security::dir_wants_tls(&self.configs)
    }
}

/// The name of a combination of variants, as tables.md and fidelity.json give it:
/// `first_detection+most_confident`, `paper` for none.
pub(crate) fn variants_name(variants: &[Variant]) -> String {
    let names: Vec<&str> =
        variants.iter().filter(|v| **v != Variant::Paper).map(|v| v.name()).collect();
    if names.is_empty() { "paper".into() } else { names.join("+") }
}

/// The readings of the paper that `reproduce --variant` can run: each
/// changes one thing, named by its config field, and nothing else.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum Variant {
    /// The configs as they are: the paper's text and the reference code.
    #[value(name = "paper")]
    Paper,
    /// `[estimator] init = "first_detection"`.
    #[value(name = "first_detection")]
    FirstDetection,
    /// `[estimator.gate] association = "most_confident"`.
    #[value(name = "most_confident")]
    MostConfident,
    /// `[attack.spurious] noise_scale = "box_size"` (rows with spurious boxes).
    #[value(name = "spurious_box_size")]
    SpuriousBoxSize,
    /// `[experiment] dt_jitter`: the paper's loop times, 35 ms on average, 20 to 109 ms.
    #[value(name = "loop_jitter")]
    LoopJitter,
    /// `[agent] overload_s_per_box = 0.0006`: the paper's 41 ms a loop under 10 extra boxes.
    #[value(name = "overload")]
    Overload,
}

/// The paper's loop times (Sec. IV: "35 ms on average (+74/−15 ms)"): the `loop_jitter` law.
pub(crate) const PAPER_LOOP: advswarm_experiment::TickJitter =
    advswarm_experiment::TickJitter::ShiftedExponential {
        min_s: 0.020,
        mean_s: 0.035,
        max_s: 0.109,
    };

/// The paper's overload cost per box: (41 − 35) ms over 10 spurious boxes.
pub(crate) const PAPER_S_PER_BOX: f64 = (0.041 - 0.035) / 10.0;

impl Variant {
    /// The variant's name, as `--variant` takes it.
    pub(crate) fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::FirstDetection => "first_detection",
            Self::MostConfident => "most_confident",
            Self::SpuriousBoxSize => "spurious_box_size",
            Self::LoopJitter => "loop_jitter",
            Self::Overload => "overload",
        }
    }

    /// The one field the variant sets: (table path, key, value); `None` for the paper's.
    fn edit(self) -> anyhow::Result<Option<(&'static [&'static str], &'static str, toml::Value)>> {
        let text = |s: &str| toml::Value::String(s.into());
        Ok(match self {
            Self::Paper => None,
            Self::FirstDetection => Some((&["estimator"], "init", text("first_detection"))),
            Self::MostConfident => {
                Some((&["estimator", "gate"], "association", text("most_confident")))
            }
            Self::SpuriousBoxSize => {
                Some((&["attack", "spurious"], "noise_scale", text("box_size")))
            }
            Self::LoopJitter => {
                Some((&["experiment"], "dt_jitter", toml::Value::try_from(PAPER_LOOP)?))
            }
            Self::Overload => {
                Some((&["agent"], "overload_s_per_box", toml::Value::Float(PAPER_S_PER_BOX)))
            }
        })
    }
}

/// Sets `key = value` in the table at `path`, creating the tables on the way — except under
/// `[attack]`: a config without `[attack.spurious]` has no spurious boxes to change, and is
/// left as it is rather than given an attack.
fn set_field(
    table: &mut toml::Table,
    path: &[&str],
    key: &str,
    value: toml::Value,
) -> anyhow::Result<()> {
    let create = path.first() != Some(&"attack");
    let mut t = table;
    for name in path {
        if !create && !t.contains_key(*name) {
            return Ok(());
        }
        let entry = t.entry(*name).or_insert_with(|| toml::Table::new().into());
        t = entry.as_table_mut().with_context(|| format!("[{}] is not a table", path.join(".")))?;
    }
    t.insert(key.into(), value);
    Ok(())
}

/// The config a run uses: the file itself, or a copy with `[perception] source` and the
/// variant's field set (written beside the experiment's runs, so each run's config.toml is what
/// it ran).
fn config_for(args: &ReproduceArgs, exp: u32) -> anyhow::Result<PathBuf> {
    let path = args.configs.join(format!("{}.toml", exp_name(exp)));
    let source = args.perception.map(PerceptionSource::as_str);
    let mut edits = Vec::new();
    for v in &args.variant {
        edits.extend(v.edit()?);
    }
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let mut table: toml::Table =
        toml::from_str(&text).with_context(|| format!("{}: not TOML", path.display()))?;
    let configured = table
        .get("network")
        .and_then(|n| n.get("mode"))
        .and_then(toml::Value::as_str)
        .unwrap_or(advswarm_experiment::NetworkMode::default().as_str())
        .to_owned();
    let secure = table
        .get("security")
        .and_then(|s| s.get("mode"))
        .and_then(toml::Value::as_str)
        .unwrap_or(advswarm_experiment::security::SecurityMode::default().as_str())
        != advswarm_experiment::security::SecurityMode::None.as_str();
    let mut mode = args.network_mode.as_str();
    if secure && args.network_mode == advswarm_experiment::NetworkMode::Peer {
        // An authenticated bus refuses peer links (they would go around the router's rules):
        // the batch runs through the router rather than fail every run.
        static SAID: std::sync::Once = std::sync::Once::new();
        SAID.call_once(|| {
            eprintln!(
                "reproduce: an authenticated bus refuses peer links: its runs go through the \
                 router (client mode); [security] mode = \"none\" in a config for peer links"
            );
        });
        mode = configured.as_str();
    }
    if source.is_none() && edits.is_empty() && configured == mode {
        return Ok(path);
    }
    let mut what = Vec::new();
    if configured != mode {
        set_field(&mut table, &["network"], "mode", mode.into())
            .with_context(|| path.display().to_string())?;
        what.push(format!("[network] mode = \"{mode}\" (--network-mode)"));
    }
    if let Some(source) = source {
        set_field(&mut table, &["perception"], "source", source.into())
            .with_context(|| path.display().to_string())?;
        what.push(format!("[perception] source = \"{source}\" (--perception)"));
    }
    for (section, key, value) in &edits {
        set_field(&mut table, section, key, value.clone())
            .with_context(|| path.display().to_string())?;
        what.push(format!("[{}] {key} = {value}", section.join(".")));
    }
    if !edits.is_empty() {
        what.push(format!("(--variant {})", variants_name(&args.variant)));
    }
    let dir = rundir::runs_of(&args.out, &exp_name(exp));
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let variant = if edits.is_empty() { String::new() } else { variants_name(&args.variant) };
    let network = if configured == mode { "" } else { mode };
    let suffix = [source.unwrap_or_default(), variant.as_str(), network]
        .into_iter()
        .filter(|s| !s.is_empty())
        .collect::<Vec<_>>()
        .join("-");
    let derived = dir.join(format!("{}-{suffix}.toml", exp_name(exp)));
    let header = format!("# {} with {} (advswarm reproduce)\n", path.display(), what.join(", "));
    let text = header + &toml::to_string(&table)?;
    write_atomic(&derived, text.as_bytes())?;
    Ok(derived)
}

/// One row of the paper's tables (configs/paper/paper-tables.csv).
#[derive(Debug, Clone, serde::Deserialize)]
pub(crate) struct PaperRow {
    pub(crate) exp: u32,
    pub(crate) set: String,
    pub(crate) attack: String,
    pub(crate) mis_n: u32,
    pub(crate) mis_p: f64,
    pub(crate) spur_b: u32,
    pub(crate) spur_q: f64,
    pub(crate) rms_p21: f64,
    #[serde(rename = "sup_P")]
    pub(crate) sup_p: f64,
    #[serde(rename = "sum_P")]
    pub(crate) sum_p: f64,
}

/// `expNN`: an experiment of the paper, as its config and its runs are named.
fn exp_name(exp: u32) -> String {
    format!("exp{exp:02}")
}

/// What one run gave, for the robot of the paper's tables (robot 2, the target) and its pair
/// against robot 1.
#[derive(Debug, Clone, Default)]
pub(crate) struct TableMetrics {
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

/// Runs `advswarm reproduce`.
pub fn run(args: &ReproduceArgs) -> anyhow::Result<ExitCode> {
    let paper: Vec<PaperRow> = read_table(&args.configs.join("paper-tables.csv"))?;
    let chosen: Vec<&PaperRow> =
        paper.iter().filter(|r| args.only.is_empty() || args.only.contains(&r.exp)).collect();
    anyhow::ensure!(!chosen.is_empty(), "no experiment matches --only {:?}", args.only);
    anyhow::ensure!(args.seeds > 0, "--seeds must be at least 1");
    let total = chosen.len() as u64 * args.seeds;
    let jobs = crate::batch::parallelism(args.jobs)?;
    let started = Instant::now();
    let mut predicted = BTreeMap::new();
    let mut queue = Vec::new();
    for row in &chosen {
        let config = config_for(args, row.exp)?;
        // The Riccati prediction of the row from the config its runs use, over the same seeds
        // (so the same attack schedules); milliseconds beside the runs.
        let exp = Experiment::load(&config)?;
        predicted.insert(row.exp, crate::predict::predict(&exp, 1..=args.seeds)?);
        for seed in 1..=args.seeds {
            let out = rundir::seed_run(&args.out, &exp_name(row.exp), seed);
            let label = exp_name(row.exp);
            queue.push(crate::batch::Job {
                key: row.exp,
                label,
                config: config.clone(),
                seed,
                out,
            });
        }
    }
    let (ended, failures) = crate::batch::run_all(queue, jobs, |job| metrics(&job.out))?;
    // Kept by (exp, seed): seed order, whatever order the runs ended in.
    let finished: BTreeMap<(u32, u64), TableMetrics> =
        ended.into_iter().map(|(job, m)| ((job.key, job.seed), m)).collect();
    let mut results: BTreeMap<u32, Vec<TableMetrics>> = BTreeMap::new();
    for ((exp, _), m) in finished {
        results.entry(exp).or_default().push(m);
    }
    let score = tables::write_tables(
        &args.out,
        &chosen,
        &results,
        &predicted,
        args.seeds,
        &variants_name(&args.variant),
    )?;
    figure(&args.out, &chosen)?;
    eprintln!("{}", score.summary_line());
    eprintln!(
        "wrote {}/tables.md, tables.csv and plots/ ({} runs in {:.1} s, {failures} failed)",
        args.out.display(),
        total,
        started.elapsed().as_secs_f64()
    );
    Ok(if failures == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// Reads one run's summary, log and attack log, for the robot of [`table_robot`] (from the
/// run's own config.toml).
pub(crate) fn metrics(run: &RunDir) -> anyhow::Result<TableMetrics> {
    let robot = table_robot(&run.experiment()?)?;
    let s = run.read_summary()?;
    let summary = run.summary_json();
    let r =
        s.robot(&robot).with_context(|| format!("{} has no robot {robot}", summary.display()))?;
    let pair = s.formation.pair_of(&robot);
    let mut m = TableMetrics {
        rms_p21: pair.and_then(|p| p.estimate.rms_m),
        rms_p21_truth: pair.and_then(|p| p.truth.and_then(|t| t.rms_m)),
        sup_p: r.covariance.p_norm.sup,
        sum_p: r.covariance.p_norm.sum,
        sup_p_fix: r.covariance.p_norm_from_fix.sup,
        sum_p_fix: r.covariance.p_norm_from_fix.sum,
        missed: r.measurements.missed as u64,
        ticks: r.log.ticks_logged as u64,
        perception: perception_of(run),
        ..TableMetrics::default()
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
            .filter(|l| match (l.association.accepted_box, by_tick.get(&l.tick)) {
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
pub(crate) fn perceptions<'a>(runs: impl IntoIterator<Item = &'a TableMetrics>) -> String {
    let set: std::collections::BTreeSet<&str> =
        runs.into_iter().map(|m| m.perception.as_str()).collect();
    if set.is_empty() { "–".into() } else { set.into_iter().collect::<Vec<_>>().join(", ") }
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
        p_norm.push((
            format!("Exp. {exp}"),
            rows.iter().skip(1).map(|r| (r.t, r.uncertainty.norm2)).collect(),
        ));
        obs.push((
            format!("Exp. {exp}"),
            rows.iter().map(|r| (r.t, r.uncertainty.obs_ratio)).collect(),
        ));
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
                bands: Vec::new(),
            },
            SeriesPanel {
                caption: "observability ratio of robot 2 (Fig. 5b)".into(),
                y_desc: "Tr(W_AD)/Tr(W_SD)".into(),
                series: obs,
                bands: Vec::new(),
            },
        ],
    )
}

#[cfg(test)]
mod tests;
