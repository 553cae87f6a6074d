//! `advswarm sweep CONFIG --set PATH=V1,V2,… [--set …] --seeds S`: a parameter grid through the
//! batch runner. Every point of the grid (the product of the `--set` axes) runs once per seed,
//! each a full `advswarm run` in its own directory with the point's overrides applied to the
//! file (the same dotted paths as [`crate::runner::Runner::set`]). Writes `sweep.csv` (a row per
//! point: its values, mean ± std over the seeds of every metric, how many runs completed),
//! `sweep.md` and `plots/sweep.png` (each metric against the first axis, error bars of one
//! standard deviation, a line per value of the second axis).

mod axis;
mod metrics;
mod plot;
#[cfg(test)]
mod tests;

pub use axis::{Axis, grid};
pub use metrics::{METRICS, RunMetrics, SweepRow};

use crate::batch;
use crate::runner::Runner;
use advswarm_experiment::atomic::write_atomic;
use advswarm_experiment::rundir::RunDir;
use anyhow::Context;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `advswarm sweep`.
// The doc comments are the command line's help: `PATH=V1,V2` is what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// The experiment file.
    pub config: PathBuf,
    /// An axis of the grid: a dotted path into the experiment file and its values, as TOML
    /// (`network.links.loss=0,0.2,0.4`, `topology.generator="ring","star"`); repeat for more
    /// axes. A value that is no TOML is a string.
    #[arg(long = "set", value_name = "PATH=V1,V2,…", required = true)]
    pub set: Vec<String>,
    /// Seeds per point: the file's `experiment.seed` and the S − 1 after it.
    #[arg(long, default_value_t = 3)]
    pub seeds: u64,
    /// Output directory: sweep.csv, sweep.md, plots/ and runs/p<point>/seed-<S>/.
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
    /// Runs at once (default: one per core; each run is several processes).
    #[arg(long)]
    pub jobs: Option<usize>,
}

/// Runs the sweep; exits non-zero when some run failed (the tables name how many per point).
pub fn run(args: &SweepArgs) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.seeds >= 1, "--seeds must be at least 1");
    let axes: Vec<Axis> = args.set.iter().map(|s| Axis::parse(s)).collect::<anyhow::Result<_>>()?;
    let base = Runner::from_file(&args.config)?;
    let first_seed = base.experiment().context("the experiment file")?.experiment.seed;
    let points = grid(&axes);
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut jobs = Vec::new();
    for (p, values) in points.iter().enumerate() {
        let mut runner = base.clone();
        for (axis, value) in axes.iter().zip(values) {
            runner = runner.set(&axis.path, value.clone())?;
        }
        // Every point is checked before any run starts: a bad value names its point and field.
        runner.experiment().with_context(|| format!("point {p} ({})", label(&axes, values)))?;
        let dir = args.out.join("runs").join(format!("p{p}"));
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("cannot create {}", dir.display()))?;
        let config = dir.join("config.toml");
        write_atomic(&config, runner.toml().as_bytes())?;
        for s in 0..args.seeds {
            let seed = first_seed + s;
            jobs.push(batch::Job {
                key: p,
                label: format!("p{p} {}", label(&axes, values)),
                config: config.clone(),
                seed,
                out: RunDir::new(dir.join(format!("seed-{seed}"))),
            });
        }
    }
    let total = jobs.len();
    eprintln!("sweep: {} points x {} seeds = {total} runs", points.len(), args.seeds);
    let (ended, failed) =
        batch::run_all(jobs, batch::parallelism(args.jobs)?, |job| RunMetrics::read(&job.out))?;
    let rows: Vec<SweepRow> = points
        .iter()
        .enumerate()
        .map(|(p, values)| {
            let runs: Vec<&RunMetrics> =
                ended.iter().filter(|(j, _)| j.key == p).map(|(_, m)| m).collect();
            SweepRow::of(values.clone(), &runs, args.seeds)
        })
        .collect();
    metrics::write_csv(&args.out.join("sweep.csv"), &axes, &rows)?;
    write_atomic(&args.out.join("sweep.md"), metrics::markdown(args, &axes, &rows).as_bytes())?;
    plot::write(&args.out.join("plots"), &axes, &rows)?;
    eprintln!(
        "wrote {} (sweep.csv, sweep.md, plots/sweep.png): {} of {total} runs completed",
        args.out.display(),
        total - failed
    );
    Ok(if failed == 0 { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// `path=value` for each axis of a point.
fn label(axes: &[Axis], values: &[toml::Value]) -> String {
    let parts: Vec<String> =
        axes.iter().zip(values).map(|(a, v)| format!("{}={v}", a.path)).collect();
    parts.join(" ")
}
