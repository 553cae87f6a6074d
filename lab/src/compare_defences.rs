//! `advswarm compare-defences`: every attack of `configs/defences/compare/attacks.csv` (the
//! paper's perception attacks, image attacks with the PGD, a compromised robot's lies) against
//! every defence — none, the monitors, the sight check with `[defence]`, W-MSR, all of them —
//! for a few seeds, a full `advswarm run` each. The defence is laid over the attack's config
//! (`[monitor]`, `[defence]`, `[coordination] resilient`), so one attack file serves all five.
//! Writes `defences.csv` (a row per attack × defence), `defences.md` and `plots/defences.png`
//! (and `.svg`).
//!
//! Per run: the truth formation RMS of the honest robots (every robot but a compromised one,
//! against the first honest one, from `rms_from_s`), the honest centroid's drift from the
//! attack's first tick to the end, whether some monitor of some robot raised an alarm at or
//! after that tick (and how late), and the alarms before it — false alarms, counted per 1000
//! monitored ticks of every robot. The attack's first tick is read from the run's own logs
//! (the attacker's rows, the image attacker's rows, the liar's `lie_x`, `lie_y`), not from the
//! config.

use crate::batch;
use advswarm_experiment::Experiment;
use advswarm_experiment::atomic::write_atomic;
use advswarm_experiment::rundir::{self, RunDir};
use advswarm_experiment::runlog::{AttackRow, LogRow, read_rows, read_table};
use anyhow::Context;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Arguments of `advswarm compare-defences`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct CompareDefencesArgs {
    /// Seeds per attack and defence (1, 2, …, S).
    #[arg(long, default_value_t = 3)]
    seeds: u64,
    /// Only these attacks (names of attacks.csv, e.g. `none-2,biased`); default: all.
    #[arg(long, value_delimiter = ',')]
    only: Vec<String>,
    /// Only these defences (`none`, `monitors`, `sight`, `wmsr`, `all`); default: all five.
    #[arg(long, value_delimiter = ',')]
    defences: Vec<String>,
    /// Where attacks.csv is (the configs it names are relative to the working directory).
    #[arg(long, default_value = "configs/defences/compare")]
    configs: PathBuf,
    /// Output directory: defences.md, defences.csv and runs/<attack>-<defence>/seed-S/.
    #[arg(long, default_value = "out/defences")]
    out: PathBuf,
    /// Runs at once (default: one per core; each run is several processes).
    #[arg(long)]
    jobs: Option<usize>,
}

impl CompareDefencesArgs {
    /// Whether a config it runs asks for TLS (the process then needs Zenoh on one thread).
    pub fn wants_tls(&self) -> bool {
        advswarm_bus::security::dir_wants_tls(&self.configs)
    }
}

/// One row of attacks.csv.
#[derive(Debug, Clone, Deserialize)]
struct Entry {
    /// The attack's name (the csv's and the output's).
    name: String,
    /// Its experiment file, relative to the working directory.
    config: String,
    /// `perception`, `image`, `compromised` or `none`.
    family: String,
    /// What it does, in words.
    attack: String,
}

/// A defence, laid over an attack's config.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Defence {
    None,
    Monitors,
    Sight,
    Wmsr,
    All,
}

const DEFENCES: [Defence; 5] =
    [Defence::None, Defence::Monitors, Defence::Sight, Defence::Wmsr, Defence::All];

impl Defence {
    fn name(self) -> &'static str {
        match self {
            Defence::None => "none",
            Defence::Monitors => "monitors",
            Defence::Sight => "sight",
            Defence::Wmsr => "wmsr",
            Defence::All => "all",
        }
    }

    /// The monitors each defence runs: the perception monitors and the residual observer for
    /// `monitors`, the sight check for `sight`, every one for `all`, none otherwise.
    fn monitors(self) -> [(&'static str, bool); 6] {
        let (own, sight) = match self {
            Defence::None | Defence::Wmsr => (false, false),
            Defence::Monitors => (true, false),
            Defence::Sight => (false, true),
            Defence::All => (true, true),
        };
        [
            ("nis", own),
            ("misses", own),
            ("gated", own),
            ("observability", own),
            ("residual", own),
            ("sight", sight),
        ]
    }

    /// `text` (an experiment file) with this defence's `[monitor]`, `[defence]` and W-MSR (left
    /// out unless `wmsr`: where σ(t) cannot carry it).
    fn overlay(self, text: &str, wmsr: bool) -> anyhow::Result<String> {
        let mut doc: toml::Table = text.parse().context("the attack's config is no TOML table")?;
        let mut monitor = toml::Table::new();
        for (name, on) in self.monitors() {
            let mut section = toml::Table::new();
            section.insert("enabled".into(), toml::Value::Boolean(on));
            monitor.insert(name.into(), toml::Value::Table(section));
        }
        doc.insert("monitor".into(), toml::Value::Table(monitor));
        doc.remove("defence");
        if matches!(self, Defence::Sight | Defence::All) {
            let mut d = toml::Table::new();
            d.insert("isolate".into(), toml::Value::Boolean(true));
            d.insert("hold_s".into(), toml::Value::Float(2.0));
            d.insert("quorum".into(), toml::Value::Integer(2));
            doc.insert("defence".into(), toml::Value::Table(d));
        }
        let coordination = doc
            .entry("coordination")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .context("[coordination] is no table")?;
        coordination.remove("resilient");
        if wmsr && matches!(self, Defence::Wmsr | Defence::All) {
            let mut r = toml::Table::new();
            r.insert("method".into(), toml::Value::String("wmsr".into()));
            r.insert("f".into(), toml::Value::Integer(1));
            coordination.insert("resilient".into(), toml::Value::Table(r));
        }
        Ok(toml::to_string(&doc)?)
    }
}

/// Why W-MSR (f = 1) has no guarantee on the σ(t) of the attack file `text`, if it has none.
fn wmsr_unsupported(text: &str) -> anyhow::Result<Option<String>> {
    let plain = Defence::None.overlay(text, false)?;
    let config: advswarm_experiment::ExperimentConfig =
        toml::from_str(&plain).context("not an experiment file")?;
    let exp = Experiment::from_config(config)?;
    let names: Vec<String> = exp.robots.iter().map(|r| r.name.clone()).collect();
    Ok(exp.schedule().wmsr_unsupported(1, &names))
}

/// One run's figures.
#[derive(Debug, Clone, Default)]
struct RunFigures {
    truth_rms: Option<f64>,
    drift: Option<f64>,
    /// The attack's first tick, if it did anything.
    start: Option<u64>,
    /// First alarm onset at or after `start`, minus `start`.
    delay: Option<u64>,
    /// Alarm onsets before `start` (all of them without an attack), every robot.
    false_alarms: u64,
    /// Monitored robot-ticks before `start` (all of them without an attack).
    clean_ticks: u64,
}

/// Runs `advswarm compare-defences`.
pub fn run(args: &CompareDefencesArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.seeds > 0, "--seeds must be at least 1");
    let index = args.configs.join("attacks.csv");
    let entries: Vec<Entry> = read_table(&index)?;
    let chosen: Vec<Entry> = entries
        .into_iter()
        .filter(|e| args.only.is_empty() || args.only.contains(&e.name))
        .collect();
    anyhow::ensure!(
        !chosen.is_empty(),
        "no attack of {} matches --only {:?}",
        index.display(),
        args.only
    );
    let defences: Vec<Defence> = if args.defences.is_empty() {
        DEFENCES.to_vec()
    } else {
        args.defences
            .iter()
            .map(|d| {
                DEFENCES.into_iter().find(|x| x.name() == d).with_context(|| {
                    format!("--defences: {d:?} is none of none, monitors, sight, wmsr, all")
                })
            })
            .collect::<anyhow::Result<_>>()?
    };
    let parallel = batch::parallelism(args.jobs)?;
    let started = Instant::now();
    let mut jobs = Vec::new();
    let mut left_out = Vec::new();
    for (a, e) in chosen.iter().enumerate() {
        let text = std::fs::read_to_string(&e.config)
            .with_context(|| format!("{}: {}", index.display(), e.config))?;
        let wmsr = match wmsr_unsupported(&text).with_context(|| e.config.clone())? {
            None => true,
            Some(why) => {
                eprintln!(
                    "compare-defences: {}: W-MSR left out of its wmsr and all rows: {why}",
                    e.name
                );
                left_out.push((e.name.clone(), why));
                false
            }
        };
        for (d, defence) in defences.iter().enumerate() {
            let name = format!("{}-{}", e.name, defence.name());
            let dir = rundir::runs_of(&args.out, &name);
            std::fs::create_dir_all(&dir)
                .with_context(|| format!("cannot create {}", dir.display()))?;
            let config = dir.join("config.toml");
            write_atomic(&config, defence.overlay(&text, wmsr)?.as_bytes())?;
            for seed in 1..=args.seeds {
                let out = rundir::seed_run(&args.out, &name, seed);
                jobs.push(batch::Job {
                    key: (a, d),
                    label: name.clone(),
                    config: config.clone(),
                    seed,
                    out,
                });
            }
        }
    }
    let total = jobs.len();
    let (mut ended, failures) =
        batch::run_all(jobs, parallel, |job| figures(&job.config, &job.out))?;
    // Seed order, whatever order the runs ended in.
    ended.sort_by_key(|(job, _)| (job.key, job.seed));
    let mut results: BTreeMap<(usize, usize), Vec<RunFigures>> = BTreeMap::new();
    for (a, _) in chosen.iter().enumerate() {
        for (d, _) in defences.iter().enumerate() {
            results.entry((a, d)).or_default();
        }
    }
    for (job, figures) in ended {
        results.entry(job.key).or_default().push(figures);
    }
    write_report(&args.out, &chosen, &defences, &results, &left_out)?;
    eprintln!(
        "wrote {}/defences.md and defences.csv ({total} runs in {:.0} s, {failures} failed)",
        args.out.display(),
        started.elapsed().as_secs_f64()
    );
    Ok(if failures == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// The attack's first tick from the run's logs: an attacker row that changed something, an
/// image attacked, or a lie told.
fn attack_start(out: &RunDir, exp: &Experiment, rows: &[LogRow]) -> anyhow::Result<Option<u64>> {
    let mut start: Option<u64> = None;
    let mut seen = |k: u64| start = Some(start.map_or(k, |s| s.min(k)));
    for r in &exp.robots {
        let attack = out.attack_csv(&r.name);
        if attack.exists() {
            let attacked: Vec<AttackRow> = read_rows(&attack)?;
            if let Some(a) = attacked.iter().find(|a| {
                a.misclassification_active
                    || a.relabelled > 0
                    || a.removed > 0
                    || a.spurious_added > 0
                    || a.delay_s > 0.0
            }) {
                seen(a.tick);
            }
        }
        let image = out.image_attack_csv(&r.name);
        if image.exists() {
            let frames: Vec<advswarm_experiment::runlog::ImageAttackRow> = read_rows(&image)?;
            if let Some(f) = frames
                .iter()
                .find(|f| f.status == advswarm_experiment::stats::ImageAttackStatus::Attacked)
            {
                seen(f.tick);
            }
        }
    }
    let lied = |r: &&LogRow| r.lie.x.is_some_and(|v| v != 0.0) || r.lie.y.is_some_and(|v| v != 0.0);
    if let Some(r) = rows.iter().filter(lied).min_by_key(|r| r.tick) {
        seen(r.tick);
    }
    Ok(start)
}

/// One run's figures from its config, joined log and agents' stats.
fn figures(config: &Path, out: &RunDir) -> anyhow::Result<RunFigures> {
    let exp = Experiment::load(config)?;
    let rows: Vec<LogRow> = read_rows(&out.log_csv())?;
    let liar = exp.attack.as_ref().and_then(|a| a.compromised.as_ref()).map(|c| c.robot.clone());
    let honest: Vec<(String, [f64; 2])> = exp
        .robots
        .iter()
        .filter(|r| Some(&r.name) != liar.as_ref())
        .map(|r| (r.name.clone(), r.offset))
        .collect();
    let start = attack_start(out, &exp, &rows)?;
    let mut f = RunFigures { start, ..RunFigures::default() };
    // Truth per (robot, tick).
    let truth: BTreeMap<(&str, u64), (f64, f64, f64)> = rows
        .iter()
        .filter_map(|r| Some(((r.robot.as_str(), r.tick), (r.t, r.truth.x?, r.truth.y?))))
        .collect();
    if let Some((reference, ref_offset)) = honest.first() {
        let (mut sum, mut n) = (0.0, 0u64);
        for ((robot, tick), (t, x, y)) in &truth {
            let Some((_, offset)) = honest.iter().find(|(name, _)| name == robot) else { continue };
            if robot == reference || *t < exp.experiment.rms_from_s {
                continue;
            }
            let Some((_, rx, ry)) = truth.get(&(reference.as_str(), *tick)) else { continue };
            let ex = (x - rx) - (offset[0] - ref_offset[0]);
            let ey = (y - ry) - (offset[1] - ref_offset[1]);
            sum += ex * ex + ey * ey;
            n += 1;
        }
        f.truth_rms = (n > 0).then(|| (sum / n as f64).sqrt());
    }
    // The honest centroid from the attack's first tick (or the start) to the last tick.
    let centroid = |tick: u64| -> Option<[f64; 2]> {
        let mut c = [0.0, 0.0];
        for (name, _) in &honest {
            let (_, x, y) = truth.get(&(name.as_str(), tick))?;
            c = [c[0] + x, c[1] + y];
        }
        let n = honest.len() as f64;
        Some([c[0] / n, c[1] / n])
    };
    let last = rows.iter().map(|r| r.tick).max();
    if let (Some(a), Some(b)) = (centroid(start.unwrap_or(0)), last.and_then(centroid)) {
        f.drift = Some(((b[0] - a[0]).powi(2) + (b[1] - a[1]).powi(2)).sqrt());
    }
    for r in &exp.robots {
        let Some(m) = out.read_agent_stats(&r.name)?.monitors else { continue };
        let first = m.first_tick.unwrap_or(0);
        f.clean_ticks += match start {
            Some(s) => s.saturating_sub(first).min(m.ticks),
            None => m.ticks,
        };
        for onset in m.monitors.iter().flat_map(|x| x.intervals.iter().map(|iv| iv[0])) {
            match start {
                Some(s) if onset >= s => {
                    let delay = onset - s;
                    f.delay = Some(f.delay.map_or(delay, |d| d.min(delay)));
                }
                _ => f.false_alarms += 1,
            }
        }
    }
    Ok(f)
}

/// Mean and sample standard deviation of the (finite) values there are: reproduce's `stat`.
fn mean_std(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    crate::paper::stat(values).map(|s| (s.mean, s.std))
}

fn num(v: Option<f64>, digits: usize) -> String {
    v.map_or_else(String::new, |v| format!("{v:.digits$}"))
}

fn write_report(
    out: &Path,
    chosen: &[Entry],
    defences: &[Defence],
    results: &BTreeMap<(usize, usize), Vec<RunFigures>>,
    left_out: &[(String, String)],
) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut csv = csv::Writer::from_writer(Vec::new());
    csv.write_record([
        "attack",
        "family",
        "defence",
        "runs",
        "truth_rms_mean",
        "truth_rms_std",
        "drift_m_mean",
        "attacked_runs",
        "detected_runs",
        "detection_delay_ticks_mean",
        "false_alarms",
        "clean_ticks",
        "false_alarms_per_1000_ticks",
    ])?;
    let mut md = String::new();
    let _ = writeln!(md, "# Attacks against defences\n");
    let _ = writeln!(
        md,
        "Each attack of configs/defences/compare/attacks.csv with each defence laid over it \
         (`advswarm compare-defences`, src/compare_defences.rs; docs/defences.md). Truth RMS: the \
         honest robots' formation error on truth; drift: how far their centroid moved from the \
         attack's first tick; detected: runs with an alarm at or after it (the delay: the first \
         one's); false alarms: onsets before it, per 1000 monitored robot-ticks.\n"
    );
    let _ = writeln!(
        md,
        "| attack | defence | runs | truth RMS (m) | drift (m) | detected | delay (ticks) | \
         false alarms / 1000 ticks |"
    );
    let _ = writeln!(md, "|---|---|---:|---:|---:|---:|---:|---:|");
    for (a, e) in chosen.iter().enumerate() {
        for (d, defence) in defences.iter().enumerate() {
            let runs = results.get(&(a, d)).map_or(&[][..], Vec::as_slice);
            let rms = mean_std(runs.iter().filter_map(|r| r.truth_rms));
            let drift = mean_std(runs.iter().filter_map(|r| r.drift));
            let attacked = runs.iter().filter(|r| r.start.is_some()).count();
            let detected = runs.iter().filter(|r| r.delay.is_some()).count();
            let delay = mean_std(runs.iter().filter_map(|r| r.delay.map(|d| d as f64)));
            let false_alarms: u64 = runs.iter().map(|r| r.false_alarms).sum();
            let clean: u64 = runs.iter().map(|r| r.clean_ticks).sum();
            let rate = (clean > 0).then(|| 1000.0 * false_alarms as f64 / clean as f64);
            csv.write_record([
                e.name.clone(),
                e.family.clone(),
                defence.name().to_owned(),
                runs.len().to_string(),
                num(rms.map(|s| s.0), 4),
                num(rms.map(|s| s.1), 4),
                num(drift.map(|s| s.0), 3),
                attacked.to_string(),
                detected.to_string(),
                num(delay.map(|s| s.0), 1),
                false_alarms.to_string(),
                clean.to_string(),
                num(rate, 3),
            ])?;
            let dash = |s: String| if s.is_empty() { "—".to_owned() } else { s };
            let _ = writeln!(
                md,
                "| {} ({}) | {} | {} | {} | {} | {} / {attacked} | {} | {} |",
                e.name,
                e.attack,
                defence.name(),
                runs.len(),
                dash(rms.map_or_else(String::new, |(m, s)| format!("{m:.3} ± {s:.3}"))),
                dash(num(drift.map(|s| s.0), 2)),
                detected,
                dash(num(delay.map(|s| s.0), 1)),
                dash(num(rate, 2)),
            );
        }
    }
    for (name, why) in left_out {
        let _ = writeln!(md, "\n**{name}: W-MSR left out** of its wmsr and all rows: {why}.");
    }
    let _ = writeln!(
        md,
        "\n![truth RMS and drift per attack, a line per defence](plots/defences.png)\n\n\
         The figure's x is the attack's row in attacks.csv: {}.",
        chosen
            .iter()
            .enumerate()
            .map(|(i, e)| format!("{} {}", i + 1, e.name))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let bytes = csv.into_inner().context("defences.csv")?;
    write_atomic(&out.join("defences.csv"), &bytes)?;
    write_atomic(&out.join("defences.md"), md.as_bytes())?;
    figure(out, chosen, defences, results)
}

/// `plots/defences.png` and `.svg`: per attack (x: its row), the honest robots' truth RMS and
/// drift, a line per defence.
fn figure(
    out: &Path,
    chosen: &[Entry],
    defences: &[Defence],
    results: &BTreeMap<(usize, usize), Vec<RunFigures>>,
) -> anyhow::Result<()> {
    let series = |pick: fn(&RunFigures) -> Option<f64>| -> Vec<(String, Vec<(f64, f64)>)> {
        defences
            .iter()
            .enumerate()
            .map(|(d, defence)| {
                let points = (0..chosen.len())
                    .filter_map(|a| {
                        let runs = results.get(&(a, d))?;
                        let (mean, _) = mean_std(runs.iter().filter_map(pick))?;
                        Some(((a + 1) as f64, mean))
                    })
                    .collect();
                (defence.name().to_owned(), points)
            })
            .collect()
    };
    crate::report::write_series_figure(
        &out.join("plots"),
        "defences",
        vec![
            crate::report::SeriesPanel {
                caption: "honest robots' truth formation RMS, by attack".into(),
                y_desc: "RMS (m)".into(),
                series: series(|r| r.truth_rms),
                bands: Vec::new(),
            },
            crate::report::SeriesPanel {
                caption: "honest centroid's drift from the attack's first tick, by attack".into(),
                y_desc: "drift (m)".into(),
                series: series(|r| r.drift),
                bands: Vec::new(),
            },
        ],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wmsr_is_left_out_where_the_graph_cannot_carry_it() {
        let config = |rel: &str| {
            let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs");
            std::fs::read_to_string(root.join(rel)).unwrap()
        };
        let why = wmsr_unsupported(&config("paper/exp01.toml")).unwrap();
        assert!(why.is_some_and(|w| w.contains("(2, 2)-robust")), "two robots cannot carry f = 1");
        assert_eq!(wmsr_unsupported(&config("defences/seven-honest.toml")).unwrap(), None);
        let without: toml::Table =
            Defence::All.overlay(&config("paper/exp01.toml"), false).unwrap().parse().unwrap();
        assert!(without["coordination"].get("resilient").is_none());
        assert!(without.get("defence").is_some(), "the rest of `all` stays");
    }

    #[test]
    fn each_defence_lays_its_sections_over_the_attack() {
        let base = "[experiment]\nname = \"x\"\n[coordination]\nresilient = { method = \"wmsr\", f = 2 }\n\
                    [defence]\nquorum = 5\n";
        let parse = |d: Defence| -> toml::Table { d.overlay(base, true).unwrap().parse().unwrap() };
        let none = parse(Defence::None);
        assert!(none.get("defence").is_none() && none["coordination"].get("resilient").is_none());
        assert_eq!(none["monitor"]["sight"]["enabled"].as_bool(), Some(false));
        assert_eq!(none["monitor"]["nis"]["enabled"].as_bool(), Some(false));
        let monitors = parse(Defence::Monitors);
        assert_eq!(monitors["monitor"]["residual"]["enabled"].as_bool(), Some(true));
        assert_eq!(monitors["monitor"]["sight"]["enabled"].as_bool(), Some(false));
        let sight = parse(Defence::Sight);
        assert_eq!(sight["monitor"]["sight"]["enabled"].as_bool(), Some(true));
        assert_eq!(sight["monitor"]["misses"]["enabled"].as_bool(), Some(false));
        assert_eq!(sight["defence"]["quorum"].as_integer(), Some(2));
        let wmsr = parse(Defence::Wmsr);
        assert_eq!(wmsr["coordination"]["resilient"]["f"].as_integer(), Some(1));
        let all = parse(Defence::All);
        assert!(all["monitor"]["gated"]["enabled"].as_bool() == Some(true));
        assert!(all.get("defence").is_some() && all["coordination"].get("resilient").is_some());
        assert_eq!(all["experiment"]["name"].as_str(), Some("x"), "the rest untouched");
    }

    #[test]
    fn bad_arguments_are_clear_errors() {
        let args = |seeds, defences: &[&str], configs: &str| CompareDefencesArgs {
            seeds,
            only: Vec::new(),
            defences: defences.iter().map(|d| d.to_string()).collect(),
            configs: Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join(configs),
            out: PathBuf::from("/nonexistent/never-written"),
            jobs: None,
        };
        let e = run(&args(0, &[], "configs/defences/compare")).unwrap_err();
        assert!(e.to_string().contains("--seeds"), "{e}");
        let e = run(&args(1, &["wmsr", "moat"], "configs/defences/compare")).unwrap_err();
        assert!(format!("{e:#}").contains("\"moat\" is none of"), "{e:#}");
        let e = run(&args(1, &[], "/nonexistent/configs")).unwrap_err();
        assert!(format!("{e:#}").contains("attacks.csv"), "{e:#}");
        let e =
            run(&CompareDefencesArgs { jobs: Some(0), ..args(1, &[], "configs/defences/compare") })
                .unwrap_err();
        assert!(e.to_string().contains("--jobs must be at least 1"), "{e}");
    }

    #[test]
    fn mean_and_sample_std() {
        let (m, s) = mean_std([1.0, 2.0, 3.0].into_iter()).unwrap();
        assert!((m - 2.0).abs() < 1e-12 && (s - 1.0).abs() < 1e-12);
        assert_eq!(mean_std(std::iter::empty()), None);
    }
}
