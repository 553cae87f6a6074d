//! `advswarm run CONFIG`: one experiment end to end. The launcher is the Zenoh router (no daemon
//! to start), spawns the simulator and one agent per robot as separate OS processes of this same
//! binary, shows progress, and when they are done joins their logs into `log.csv` and writes
//! `summary.json`, `report.md` and the plots.
//!
//! The run's outcome is the truth about every process: a child that dies, stops before the stop
//! tick or outstays it fails the run (exit status non-zero, `run.outcome` naming the process,
//! its tick and the signal; `verdict.rs`), whether the others flew on (realtime) or not.

mod binary;
mod delivered;
pub mod fly;
mod gather;
mod lab;
mod launch;
mod outside;
pub(crate) mod process;
mod resources;
mod scribe;
mod supervise;
mod tee;
mod verdict;

use advswarm_experiment::Experiment;
use advswarm_experiment::outcome::Outcome;
use advswarm_experiment::rundir::RunDir;
use advswarm_experiment::stats::RunStats;
use anyhow::Context;
pub use binary::{ChildExecutable, child_executable, running_as_advswarm, set_child_executable};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
pub(crate) use supervise::launcher_signal;
use verdict::Verdict;

/// Arguments of `advswarm run`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Experiment file (TOML), e.g. configs/paper/exp01.toml.
    pub config: PathBuf,
    /// Seed, overriding `experiment.seed`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output directory (default: out/<experiment name>). Existing run files in it are replaced.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Record every sample of the run into `run.mcap` in the output directory (the launcher's
    /// router hears them all; docs/recording.md).
    #[arg(long)]
    pub record: bool,
    /// No simulator: a recording of a lockstep run (`--record`) takes the world's seat, tick by
    /// tick, for fresh agents (and no attacker: its outputs are recorded). The agents' logs
    /// are then the recorded run's.
    #[arg(long, value_name = "FILE.mcap")]
    pub play: Option<PathBuf>,
}

/// Arguments of `advswarm report`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// The experiment file the processes ran with.
    #[arg(long)]
    pub config: PathBuf,
    /// The directory holding the processes' files (truth.csv, agent-<robot>.csv, *.stats.json),
    /// gathered from every host; log.csv, summary.json, report.md and plots/ are written there.
    #[arg(long)]
    pub out: PathBuf,
    /// The seed the run used (for the report), overriding `experiment.seed`.
    #[arg(long)]
    pub seed: Option<u64>,
}

/// Runs `advswarm report`: the launcher's last step, for runs started by hand across hosts.
/// Nothing is known of how those processes ended, but their logs tell whether they reached the
/// stop tick: one that did not fails the report (non-zero exit, named in `run.outcome`).
pub fn report(args: &ReportArgs) -> anyhow::Result<ExitCode> {
    let exp = Experiment::load(&args.config)?;
    let seed = args.seed.unwrap_or(exp.experiment.seed);
    let run = RunDir::new(&args.out);
    let mut verdict = Verdict::default();
    for failure in verdict::from_logs(&run, &exp) {
        verdict.add(failure);
    }
    let (outcome, failures) = verdict.outcome(None, Outcome::ByHand);
    let run_stats = RunStats {
        outcome: outcome.clone(),
        failures,
        stats: process::collect_stats(&run, &exp),
        ..RunStats::default()
    };
    let summary = gather::gather_and_report(&exp, &run, seed, &args.config, run_stats)?;
    eprintln!("{summary}");
    eprintln!("wrote {}/log.csv, summary.json, report.md, plots/", args.out.display());
    if outcome.is_failure() {
        eprintln!("error: {}: {outcome}", args.out.display());
        return Ok(ExitCode::FAILURE);
    }
    Ok(ExitCode::SUCCESS)
}

/// Runs `advswarm run`.
pub fn run(args: &RunArgs) -> anyhow::Result<ExitCode> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    // Children are spawned from this thread alone (the future block_on runs here): their
    // parent-death signal is tied to the thread that spawned them (process::die_with_launcher).
    let launch = match &args.play {
        Some(file) => Launch::Play { recording: file.clone() },
        None => Launch::Simulate,
    };
    let done = runtime.block_on(execute_as(
        &args.config,
        args.seed,
        args.out.clone(),
        true,
        launch,
        args.record,
    ))?;
    Ok(done.exit_code())
}

/// The exit code of a run that completed with robots missing too many ticks (`degraded`):
/// not 0, so a script notices, and not 1, so it can tell it from a failure.
pub const DEGRADED_EXIT: u8 = 3;

/// How a run ended.
pub struct Executed {
    /// Whether every process did its part (false: a failure or an interrupt, reported; the
    /// summary's `run.outcome` says which).
    pub completed: bool,
    /// Whether, though it completed, some robot missed more ticks than the plan allows.
    pub degraded: bool,
    /// Wall time of the whole run, s.
    pub wall_s: f64,
}

impl Executed {
    /// A run that ended with `outcome` after `wall_s` seconds.
    pub fn of(outcome: &Outcome, wall_s: f64) -> Self {
        let degraded = outcome.is_degraded();
        Executed { completed: outcome.is_completed() || degraded, degraded, wall_s }
    }

    /// 0 completed, [`DEGRADED_EXIT`] degraded, 1 otherwise.
    pub fn exit_code(&self) -> ExitCode {
        match (self.completed, self.degraded) {
            (true, false) => ExitCode::SUCCESS,
            (true, true) => ExitCode::from(DEGRADED_EXIT),
            (false, _) => ExitCode::FAILURE,
        }
    }
}

/// Runs one experiment: the launcher's whole job. `verbose` prints the banner, progress and
/// headline; otherwise only failures are printed (for `advswarm reproduce`).
pub async fn execute(
    config_path: &Path,
    seed: Option<u64>,
    out: Option<PathBuf>,
    verbose: bool,
) -> anyhow::Result<Executed> {
    execute_as(config_path, seed, out, verbose, Launch::Simulate, false).await
}

/// What a launch runs the agents against.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Launch {
    /// `advswarm run`: the simulator's world (and its virtual Tellos, with `[tello]`).
    Simulate,
    /// `advswarm fly`: real drones at `robots[i].tello`, a coordinator for the clock and σ(t),
    /// and the ground truth from a motion-capture file, if one is given.
    Fly {
        /// `--truth`: poses by UNIX time ([`advswarm_experiment::runlog::PoseRow`]).
        truth: Option<PathBuf>,
        /// `--preflight-only`: every drone's checks, and nobody takes off.
        preflight_only: bool,
    },
    /// `advswarm run --play`: a recorded lockstep run in the world's seat (`advswarm play
    /// --lockstep`, under the simulator's process name), its run nonce, no attacker.
    Play {
        /// The recording.
        recording: PathBuf,
    },
}

pub use launch::execute_as;
