//! The processes of a run besides the launcher: `advswarm sim` (the world), `advswarm agent` (one
//! robot) and `advswarm attacker` (the tamper node). Each talks to the others only over Zenoh.

pub mod agent;
pub mod agent_core;
pub mod attacker;
pub mod sim;

use crate::experiment::Experiment;
use std::path::PathBuf;

/// Arguments shared by the node subcommands.
#[derive(Debug, Clone, clap::Args)]
pub struct NodeArgs {
    /// Experiment file (TOML), the same one every process of the run reads.
    #[arg(long)]
    pub config: PathBuf,
    /// Seed, overriding `experiment.seed`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Directory for this process's log files.
    #[arg(long)]
    pub out: PathBuf,
    /// Zenoh endpoint to connect to (repeatable), overriding `network.connect`.
    #[arg(long)]
    pub connect: Vec<String>,
}

impl NodeArgs {
    /// The endpoints to connect to: the flags, else the config's.
    pub fn connect_endpoints(&self, exp: &Experiment) -> Vec<String> {
        if self.connect.is_empty() { exp.network.connect.clone() } else { self.connect.clone() }
    }

    /// The run's seed: the flag, else the config's.
    pub fn seed(&self, exp: &Experiment) -> u64 {
        self.seed.unwrap_or(exp.experiment.seed)
    }
}

/// Resolves on SIGINT or SIGTERM, so that a node can stop between ticks and close its logs.
pub async fn shutdown_signal() {
    use tokio::signal::unix::{SignalKind, signal};
    match (signal(SignalKind::interrupt()), signal(SignalKind::terminate())) {
        (Ok(mut int), Ok(mut term)) => {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
        }
        // Without signal handlers the process still stops on its own; wait forever.
        _ => std::future::pending::<()>().await,
    }
}

/// Peak resident set size of this process so far, MiB (getrusage; Linux reports KiB).
pub fn peak_rss_mib() -> Option<f64> {
    use nix::sys::resource::{UsageWho, getrusage};
    getrusage(UsageWho::RUSAGE_SELF).ok().map(|u| u.max_rss() as f64 / 1024.0)
}

/// Wall-clock time since the UNIX epoch, ns: realtime states carry their publish time in it so
/// that a receiver on another process (same host) can measure the latency.
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

/// p50 and p99 of samples (sorted in place), or None when empty.
pub fn percentiles(samples: &mut [f64]) -> Option<(f64, f64)> {
    if samples.is_empty() {
        return None;
    }
    samples.sort_by(f64::total_cmp);
    let at = |q: f64| samples[((samples.len() - 1) as f64 * q).round() as usize];
    Some((at(0.5), at(0.99)))
}
