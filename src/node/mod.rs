//! The processes of a run besides the launcher: `advswarm sim` (the world) and `advswarm agent`
//! (one robot). Each talks to the others only over Zenoh.

pub mod agent;
pub mod agent_core;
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
