//! Many runs of `advswarm run`'s launcher at once: the seed loops of `reproduce`,
//! `compare-attacks` and `compare-defences`, each run in its own directory, up to `--jobs` in
//! flight, a progress line as each ends (above a bar of the runs with an ETA on a terminal).
//!
//! The runs are futures of the calling thread's `block_on`, not spawned tasks: a child's
//! parent-death signal fires when the thread that spawned it ends (run/process.rs), and a
//! worker thread that enters Zenoh's `block_in_place` may end before the run does.
//!
//! One SIGINT, SIGTERM or SIGHUP stops the batch: every run in flight hears it too and stops
//! its processes (within their 3 s grace), none more is started, and the runs not made count as
//! failed, so the tables say they are incomplete. A second signal ends the batch at once (its
//! children die with it: their parent-death signal).

use crate::progress::Progress;
use crate::run::{Executed, execute, launcher_signal};
use advswarm_experiment::rundir::RunDir;
use anyhow::Context;
use std::path::PathBuf;
use std::time::Instant;

/// One run to make.
#[derive(Debug, Clone)]
pub struct Job<K> {
    /// Whatever the caller files the result under (an experiment, an (attack, defence) pair).
    pub key: K,
    /// What the progress line calls it (`exp03`, `biased-wmsr`).
    pub label: String,
    /// The experiment file.
    pub config: PathBuf,
    /// The run's seed.
    pub seed: u64,
    /// Its output directory.
    pub out: RunDir,
}

/// What [`run_all`] gives back: each read result with its job, in the order the runs ended,
/// and how many runs failed.
pub type Ended<K, R> = (Vec<(Job<K>, R)>, usize);

/// How many runs at once: `--jobs`, else every core.
pub fn parallelism(jobs: Option<usize>) -> anyhow::Result<usize> {
    anyhow::ensure!(jobs != Some(0), "--jobs must be at least 1");
    Ok(jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())))
}

/// Runs every job, at most `parallel` at a time, on a runtime of its own. `read` turns a run
/// that completed into the caller's result (reading its files), or an error; each run's line
/// says its wall time or why it failed. Returns the results of the runs that completed and were
/// read, with their jobs, in the order they ended, and how many failed.
pub fn run_all<K: Clone, R>(
    jobs: Vec<Job<K>>,
    parallel: usize,
    mut read: impl FnMut(&Job<K>) -> anyhow::Result<R>,
) -> anyhow::Result<Ended<K, R>> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    let total = jobs.len();
    let progress = Progress::new(total as u64, "runs");
    let started = Instant::now();
    let mut results = Vec::new();
    let mut failures = 0;
    let mut done = 0;
    runtime.block_on(async {
        use futures_util::stream::{FuturesUnordered, StreamExt};
        let mut queue = jobs.into_iter();
        let mut running = FuturesUnordered::new();
        let mut signal = std::pin::pin!(launcher_signal());
        let mut stopping: Option<&'static str> = None;
        loop {
            while stopping.is_none()
                && running.len() < parallel.max(1)
                && let Some(job) = queue.next()
            {
                running.push(async move {
                    let run: anyhow::Result<Executed> =
                        execute(&job.config, Some(job.seed), Some(job.out.root().into()), false)
                            .await;
                    (job, run)
                });
            }
            let next = tokio::select! {
                next = running.next() => next,
                name = &mut signal => {
                    if stopping.is_some() {
                        progress.line(&format!("{name} again: stopping now"));
                        std::process::exit(130);
                    }
                    stopping = Some(name);
                    progress.line(&format!(
                        "{name}: stopping the {} runs in flight and starting no more (again to \
                         stop at once)",
                        running.len()
                    ));
                    signal.set(launcher_signal());
                    continue;
                }
            };
            let Some((job, run)) = next else { break };
            done += 1;
            progress.inc();
            let elapsed = started.elapsed().as_secs_f64();
            let head = format!("[{done:>3}/{total}] {} seed {}", job.label, job.seed);
            match run {
                Ok(r) if r.completed => match read(&job) {
                    Ok(result) => {
                        // A degraded run's numbers count, and its line says so (its summary
                        // says which robot missed how many ticks).
                        let degraded = if r.degraded { "  DEGRADED" } else { "" };
                        progress.line(&format!(
                            "{head}: {:.1} s{degraded}  (elapsed {elapsed:.0} s)",
                            r.wall_s
                        ));
                        results.push((job, result));
                    }
                    Err(e) => {
                        failures += 1;
                        progress.line(&format!("{head}: {e:#}"));
                    }
                },
                Ok(_) => {
                    failures += 1;
                    progress.line(&format!("{head}: FAILED, see {}", job.out.root().display()));
                }
                Err(e) => {
                    failures += 1;
                    progress.line(&format!("{head}: {e:#}"));
                }
            }
        }
        if let Some(name) = stopping {
            let left = queue.count();
            failures += left;
            progress.line(&format!(
                "{name}: {left} of {total} runs not started; what finished is in the tables, \
                 which are incomplete"
            ));
        }
    });
    progress.finish();
    Ok((results, failures))
}
