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

use crate::config::load_toml;
use advswarm_agent::estimator::{Estimator, EstimatorConfig, StepOutput};
use advswarm_agent::metrics::CovarianceStats;
use advswarm_agent::rejection::Rejections;
use advswarm_agent::trace::{TraceLine, rotation};
use anyhow::Context;
use nalgebra::{Rotation3, Vector3};
use serde::Serialize;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `advswarm replay`.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// Trace file, JSON lines (`-` reads standard input).
    #[arg(long)]
    trace: PathBuf,
    /// Estimator configuration (TOML: [camera], [localization], [filter], [gate]); the paper's
    /// defaults when absent. See configs/replay/paper.toml.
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

/// Runs `advswarm replay`.
pub fn run(args: &ReplayArgs) -> anyhow::Result<ExitCode> {
    let cfg: EstimatorConfig = match &args.config {
        Some(path) => load_toml(path)?,
        None => EstimatorConfig::default(),
    };
    let mut estimator = Estimator::new(&cfg).context("invalid estimator configuration")?;
    let name = args.trace.display().to_string();
    let input: Box<dyn BufRead> = if name == "-" {
        Box::new(BufReader::new(std::io::stdin().lock()))
    } else {
        let file = std::fs::File::open(&args.trace)
            .with_context(|| format!("cannot open trace {name}"))?;
        Box::new(BufReader::new(file))
    };
    let sink: Box<dyn Write> = match &args.out {
        Some(path) => Box::new(
            std::fs::File::create(path)
                .with_context(|| format!("cannot create {}", path.display()))?,
        ),
        None => Box::new(std::io::stdout().lock()),
    };
    let mut sink = BufWriter::new(sink);
    // A streamed output (one line per step, as a pipe expects): its errors name it.
    let sink_name = args.out.as_ref().map_or("stdout".into(), |p| p.display().to_string());
    let cannot_write = || format!("cannot write {sink_name}");

    let mut stats = CovarianceStats::new();
    let mut truth = TruthError::default();
    let mut bad_lines = 0usize;
    for (index, text) in input.lines().enumerate() {
        let number = index + 1;
        let text = text.with_context(|| format!("{name}:{number}: cannot read line"))?;
        if text.trim().is_empty() {
            continue;
        }
        let step = parse_line(&text)
            .and_then(|(line, r_wc)| Ok((estimator.step(&line.step_input(r_wc))?, line.p_true)));
        match step {
            Ok((out, p_true)) => {
                stats.push(out.k, out.p_norm2);
                if let Some(p) = p_true {
                    truth.push(&out.state.x.fixed_rows::<3>(0).into_owned(), &Vector3::from(p));
                }
                serde_json::to_writer(&mut sink, &output_line(&out, args.extended))
                    .with_context(cannot_write)?;
                sink.write_all(b"\n").with_context(cannot_write)?;
            }
            Err(err) if args.keep_going => {
                bad_lines += 1;
                eprintln!("error: {name}:{number}: {err:#}");
            }
            Err(err) => {
                sink.flush().with_context(cannot_write)?;
                return Err(err.context(format!("{name}:{number}")));
            }
        }
    }
    sink.flush().with_context(cannot_write)?;

    let rejected = estimator.total_rejections();
    eprintln!(
        "replayed {} steps: {} missed measurements, {} boxes rejected ({} gated out), \
         sup_(k>=1) ||P_k||_2 = {:.4}, sum_(k>=1) ||P_k||_2 = {:.3}, {} malformed lines",
        estimator.steps(),
        estimator.missed_measurements(),
        rejected.total(),
        rejected.gated_out,
        stats.sup().unwrap_or(f64::NAN),
        stats.sum(),
        bad_lines
    );
    if let Some(rms) = truth.rms() {
        eprintln!("position error against p_true: RMS {rms:.4} m over {} lines", truth.lines);
    }
    Ok(if bad_lines == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}
