//! `advswarm replay`: the estimator over a recorded trace, one JSON object out per line in.
//!
//! Input line: `{"t": s, "R_wc": [9, row-major camera→world], "y_vel": [3] (optional),
//! "boxes": [{"class": int, "conf": number, "xywh": [xc, yc, w, h]}]}`; blank lines are skipped,
//! unknown fields ignored. Output line: `{"k", "x": [6], "P": [36, row-major], "P_norm2",
//! "accepted": index or null, "obs_ratio"}`, plus with `--extended` the NIS, the rejected boxes
//! per reason, and whether P is positive definite and the velocity was applied.
//!
//! The line's type and its rotation check are `advswarm_agent::trace` (where the `replay_line`
//! fuzz target reaches them); the JSON, its errors and the loop are here.
//!
//! A line may also carry `"p_true": [3]`, the true robot-minus-landmark position (motion capture,
//! a simulator): it does not reach the estimator, but the summary then reports the RMS position
//! error over those lines.
//!
//! `--mcap FILE --robot R` reads the same lines from a recording instead (`crate::trace`:
//! the boxes R's agent read, its VIO, the recorded truth), with the experiment's `[estimator]`:
//! a real flight's perception through the estimator again, with other settings.

use advswarm_agent::estimator::{Estimator, EstimatorConfig, StepOutput};
use advswarm_agent::metrics::CovarianceStats;
use advswarm_agent::rejection::Rejections;
use advswarm_agent::trace::{TraceLine, rotation};
use advswarm_experiment::config::load_toml;
use anyhow::Context;
use nalgebra::{Rotation3, Vector3};
use serde::Serialize;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `advswarm replay`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// Trace file, JSON lines (`-` reads standard input).
    #[arg(long, required_unless_present = "mcap", conflicts_with = "mcap")]
    trace: Option<PathBuf>,
    /// A recording (`advswarm record`, `run --record`, `fly --record`) instead of a trace: the
    /// ticks of `--robot`.
    #[arg(long, requires = "robot")]
    mcap: Option<PathBuf>,
    /// With --mcap: the robot whose estimator to run again.
    #[arg(long, requires = "mcap")]
    robot: Option<String>,
    /// With --trace: the estimator configuration (TOML: [camera], [localization], [filter],
    /// [gate]); the paper's defaults when absent (configs/replay/paper.toml). With --mcap: the
    /// experiment file, whose `[estimator]`, `[coordination] reference` and attack targets
    /// apply (default: `config.toml` beside the recording, as a run directory has it).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Write the output lines to this file instead of standard output.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Add nis, positive_definite, velocity_applied and rejected (per reason) to every line.
    #[arg(long)]
    extended: bool,
    /// Report malformed lines on standard error and go on (exit status 1 at the end) instead of
    /// stopping at the first one.
    #[arg(long)]
    keep_going: bool,
}

/// One output line.
#[derive(Debug, Serialize)]
struct ReplayLine<'a> {
    k: u64,
    x: [f64; 6],
    #[serde(rename = "P")]
    p: Vec<f64>,
    #[serde(rename = "P_norm2")]
    p_norm2: f64,
    accepted: Option<usize>,
    obs_ratio: f64,
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    extended: Option<Extended<'a>>,
}

#[derive(Debug, Serialize)]
struct Extended<'a> {
    nis: Option<f64>,
    positive_definite: bool,
    velocity_applied: bool,
    rejected: &'a Rejections,
}

/// Parses one line into the pieces of a step.
fn parse_line(text: &str) -> anyhow::Result<(TraceLine, Rotation3<f64>)> {
    let mut de = serde_json::Deserializer::from_str(text);
    let line: TraceLine = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        // serde_json reports "line 1": within this one-line document only the column helps.
        let at = format!("column {}", inner.column());
        let what = inner.to_string();
        let what = what.split(" at line ").next().unwrap_or(&what).to_owned();
        if path == "." {
            anyhow::anyhow!("{what} ({at})")
        } else {
            anyhow::anyhow!("{path}: {what} ({at})")
        }
    })?;
    de.end().context("trailing characters after the JSON object")?;
    let r_wc = rotation(&line.r_wc)?;
    Ok((line, r_wc))
}

fn output_line<'a>(out: &'a StepOutput, extended: bool) -> ReplayLine<'a> {
    ReplayLine {
        k: out.k,
        x: out.state.x.into(),
        // nalgebra stores column-major; the transpose's storage is P row-major.
        p: out.state.p.transpose().as_slice().to_vec(),
        p_norm2: out.p_norm2,
        accepted: out.accepted,
        obs_ratio: out.obs_ratio,
        extended: extended.then_some(Extended {
            nis: out.nis,
            positive_definite: out.positive_definite,
            velocity_applied: out.velocity_applied,
            rejected: &out.rejections,
        }),
    }
}

/// RMS of ‖p̂ − p_true‖ over the lines that carry a finite truth.
#[derive(Debug, Default)]
struct TruthError {
    sum_sq: f64,
    lines: usize,
}

impl TruthError {
    fn push(&mut self, estimate: &Vector3<f64>, truth: &Vector3<f64>) {
        let e = (estimate - truth).norm_squared();
        if e.is_finite() {
            self.sum_sq += e;
            self.lines += 1;
        }
    }

    fn rms(&self) -> Option<f64> {
        (self.lines > 0).then(|| (self.sum_sq / self.lines as f64).sqrt())
    }
}

/// Where the replayed steps go, and what is counted over them.
struct Replayer {
    estimator: Estimator,
    sink: BufWriter<Box<dyn Write>>,
    sink_name: String,
    extended: bool,
    stats: CovarianceStats,
    truth: TruthError,
}

impl Replayer {
    /// One step: its output line, the statistics.
    fn step(&mut self, line: &TraceLine, r_wc: Rotation3<f64>) -> anyhow::Result<()> {
        let out = self.estimator.step(&line.step_input(r_wc))?;
        self.stats.push(out.k, out.p_norm2);
        if let Some(p) = line.p_true {
            self.truth.push(&out.state.x.fixed_rows::<3>(0).into_owned(), &Vector3::from(p));
        }
        let name = &self.sink_name;
        serde_json::to_writer(&mut self.sink, &output_line(&out, self.extended))
            .with_context(|| format!("cannot write {name}"))?;
        self.sink.write_all(b"\n").with_context(|| format!("cannot write {name}"))
    }

    /// Flushes the output and prints the summary line(s).
    fn finish(mut self, malformed: usize) -> anyhow::Result<()> {
        let name = self.sink_name.clone();
        self.sink.flush().with_context(|| format!("cannot write {name}"))?;
        let rejected = self.estimator.total_rejections();
        eprintln!(
            "replayed {} steps: {} missed measurements, {} boxes rejected ({} gated out), \
             sup_(k>=1) ||P_k||_2 = {:.4}, sum_(k>=1) ||P_k||_2 = {:.3}, {} malformed lines",
            self.estimator.steps(),
            self.estimator.missed_measurements(),
            rejected.total(),
            rejected.gated_out,
            self.stats.sup().unwrap_or(f64::NAN),
            self.stats.sum(),
            malformed
        );
        if let Some(rms) = self.truth.rms() {
            eprintln!(
                "position error against p_true: RMS {rms:.4} m over {} lines",
                self.truth.lines
            );
        }
        Ok(())
    }
}

/// Runs `advswarm replay`.
pub fn run(args: &ReplayArgs) -> anyhow::Result<ExitCode> {
    let sink: Box<dyn Write> = match &args.out {
        Some(path) => Box::new(
            std::fs::File::create(path)
                .with_context(|| format!("cannot create {}", path.display()))?,
        ),
        None => Box::new(std::io::stdout().lock()),
    };
    // A streamed output (one line per step, as a pipe expects): its errors name it.
    let sink_name = args.out.as_ref().map_or("stdout".into(), |p| p.display().to_string());
    let replayer = |cfg: &EstimatorConfig| -> anyhow::Result<Replayer> {
        Ok(Replayer {
            estimator: Estimator::new(cfg).context("invalid estimator configuration")?,
            sink: BufWriter::new(sink),
            sink_name,
            extended: args.extended,
            stats: CovarianceStats::new(),
            truth: TruthError::default(),
        })
    };
    if let (Some(file), Some(robot)) = (&args.mcap, &args.robot) {
        // The recording before the experiment beside it: a wrong path names the file.
        drop(advswarm_bus::record::read::Reading::open(file)?);
        let config = match &args.config {
            Some(c) => c.clone(),
            None => file.with_file_name("config.toml"),
        };
        let exp = advswarm_experiment::Experiment::load(&config).with_context(|| {
            format!("--mcap {}: the experiment it recorded (--config)", file.display())
        })?;
        let trace = crate::trace::robot_trace(file, &exp, robot)?;
        eprintln!(
            "{}: {} ticks of {robot} (boxes from {}; {} ticks without boxes or VIO, {} payloads \
             that did not decode, {} of another run or naming another robot)",
            file.display(),
            trace.ticks.len(),
            trace.boxes_key,
            trace.incomplete,
            trace.undecodable,
            trace.refused
        );
        anyhow::ensure!(
            !trace.ticks.is_empty(),
            "{}: no tick of {robot} with both its boxes ({}) and its VIO: nothing to replay",
            file.display(),
            trace.boxes_key
        );
        let mut r = replayer(&exp.estimator)?;
        for tick in &trace.ticks {
            r.step(&tick.line, tick.r_wc)
                .with_context(|| format!("{} tick {}", file.display(), tick.k))?;
        }
        r.finish(0)?;
        // Replayed as far as it goes; a damaged recording is no success.
        if let Some(why) = &trace.ended_early {
            anyhow::bail!(
                "{} is damaged ({why}): replayed the {} ticks of {robot} before it",
                file.display(),
                trace.ticks.len()
            );
        }
        return Ok(ExitCode::SUCCESS);
    }
    let Some(trace) = &args.trace else { anyhow::bail!("give --trace FILE or --mcap FILE") };
    let cfg: EstimatorConfig = match &args.config {
        Some(path) => load_toml(path)?,
        None => EstimatorConfig::default(),
    };
    let mut r = replayer(&cfg)?;
    let name = trace.display().to_string();
    let input: Box<dyn BufRead> = if name == "-" {
        Box::new(BufReader::new(std::io::stdin().lock()))
    } else {
        let file =
            std::fs::File::open(trace).with_context(|| format!("cannot open trace {name}"))?;
        Box::new(BufReader::new(file))
    };
    let mut bad_lines = 0usize;
    for (index, text) in input.lines().enumerate() {
        let number = index + 1;
        let text = text.with_context(|| format!("{name}:{number}: cannot read line"))?;
        if text.trim().is_empty() {
            continue;
        }
        match parse_line(&text).and_then(|(line, r_wc)| r.step(&line, r_wc)) {
            Ok(()) => {}
            Err(err) if args.keep_going => {
                bad_lines += 1;
                eprintln!("error: {name}:{number}: {err:#}");
            }
            Err(err) => {
                let _ = r.sink.flush();
                return Err(err.context(format!("{name}:{number}")));
            }
        }
    }
    r.finish(bad_lines)?;
    Ok(if bad_lines == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
