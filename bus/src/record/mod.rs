//! The flight recorder: every sample on the swarm's keys into one MCAP file (`advswarm record`,
//! `advswarm run --record`), read back by `advswarm play` and `advswarm replay --mcap`, and by
//! any MCAP reader (Foxglove, the `mcap` Python package: examples/python/read_mcap.py).
//!
//! `writer.rs` is the file side (a thread: the bus never waits on the disk, only on a full
//! queue), `read.rs` reads a file back, `schema.rs` names each key's message type and its
//! CDDL, `foxglove.rs` translates ours into Foxglove's well-known schemas. Putting a recording
//! back on the bus is `advswarm_nodes::play`; the `record` command is `advswarm_lab::record`. docs/recording.md is the user's page.

pub mod foxglove;
pub mod read;
pub mod schema;
#[cfg(test)]
mod tests;
pub mod writer;

pub use writer::{RecordStats, Recorder, RecorderOptions, Sink};

use crate::security::Identity;
use crate::{BusContext, SessionSpec};
use advswarm_experiment::role::Role;
use advswarm_experiment::{Experiment, NetworkMode};
use advswarm_protocol::{Clock, Selector, SwarmName, decode};
use anyhow::Context;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;
use zenoh::key_expr::KeyExpr;

/// How a recorder or viewer joins the bus (`advswarm record`, `advswarm view`).
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, Clone, clap::Args)]
pub struct BusArgs {
    /// Key expression of what to take (default: `advswarm/<swarm>/**` with --config, else
    /// `advswarm/**`).
    #[arg(long)]
    pub keys: Option<String>,
    /// An experiment file: its `[network]` says where the router is and its `[security]` how to
    /// join (as the `observer` role, which may read everything and write nothing).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Zenoh endpoint to connect to (repeatable), overriding `network.connect`.
    #[arg(long)]
    pub connect: Vec<String>,
    /// Zenoh mode (default: the config's, else client).
    #[arg(long, value_enum)]
    pub mode: Option<NetworkMode>,
    /// With `[security]`: the credentials directory, overriding `security.credentials`.
    #[arg(long)]
    pub credentials: Option<PathBuf>,
}

impl BusArgs {
    /// The experiment of `--config`, if given.
    pub fn experiment(&self) -> anyhow::Result<Option<Experiment>> {
        self.config.as_deref().map(Experiment::load).transpose()
    }

    /// `--keys`, or every key of the experiment's swarm (of every swarm without one).
    pub fn keys(&self, exp: Option<&Experiment>) -> String {
        self.keys.clone().unwrap_or_else(|| default_keys(exp.map(|e| e.swarm())))
    }

    /// Opens the session (an error when it has nowhere to connect).
    pub async fn open(&self, exp: Option<&Experiment>) -> anyhow::Result<zenoh::Session> {
        let spec = session_spec(self, exp)?;
        if spec.connect.is_empty() && spec.zenoh_config.is_none() {
            anyhow::bail!("nowhere to connect: give --connect ENDPOINT or --config");
        }
        crate::open(&spec).await
    }
}

/// How long the bus must be quiet after the end before the file is closed.
pub const SETTLE_QUIET: Duration = Duration::from_millis(200);
/// The most that waiting for [`SETTLE_QUIET`] may take.
pub const SETTLE_MAX: Duration = Duration::from_secs(3);
/// The same quiet for `run --record`, whose publishers have all exited when it waits: what they
/// sent is in the router's sockets, which it reads within milliseconds, so a short quiet is
/// enough (the 200 ms above was a fifth of an oracle run's wall time).
pub const RUN_SETTLE_QUIET: Duration = Duration::from_millis(40);

/// The default key expression: everything of one swarm, or of every swarm.
pub fn default_keys(swarm: Option<&SwarmName>) -> String {
    match swarm {
        Some(s) => Selector::swarm(s.clone()).to_string(),
        None => Selector::everything().to_string(),
    }
}

/// Subscribes to `keys` on `session`, every sample into `sink`. Keep the subscriber for as long
/// as samples are wanted.
pub async fn subscribe(
    session: &zenoh::Session,
    keys: &str,
    sink: Sink,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    let key = KeyExpr::try_from(keys.to_owned())
        .map_err(|e| anyhow::anyhow!("--keys {keys:?} is not a key expression: {e}"))?;
    session
        .declare_subscriber(key)
        .callback(move |sample| sink.put(&sample))
        .await
        .bus_context(|| format!("cannot subscribe to {keys}"))
}

/// The metadata record of a recording made with an experiment file.
pub fn metadata(
    exp: Option<&Experiment>,
    config: Option<&Path>,
    keys: &str,
) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("recorder".into(), format!("advswarm {}", env!("CARGO_PKG_VERSION")));
    m.insert("schema_version".into(), advswarm_protocol::SCHEMA_VERSION.to_string());
    m.insert("keys".into(), keys.to_owned());
    m.insert("started_unix_ns".into(), crate::process::unix_ns().to_string());
    if let Some(exp) = exp {
        m.insert("swarm".into(), exp.swarm().as_str().to_owned());
        m.insert("experiment".into(), exp.experiment.name.clone());
        m.insert("ticks".into(), exp.experiment.ticks.to_string());
        m.insert("clock".into(), exp.experiment.clock.as_str().to_owned());
        m.insert(
            "robots".into(),
            exp.robot_ids().iter().map(|r| r.as_str()).collect::<Vec<_>>().join(","),
        );
    }
    if let Some(path) = config
        && let Ok(text) = std::fs::read_to_string(path)
    {
        m.insert("config".into(), text);
    }
    m
}

/// Where `<file>.stats.json` of a standalone recording goes.
pub fn stats_path(file: &Path) -> PathBuf {
    let mut name = file.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".stats.json");
    file.with_file_name(name)
}

/// `--until-stop`'s watch on the clock: the stop tick of the run whose clock was heard first.
/// Another run's stop (a stray process, a second run on the same router) ends nothing.
#[derive(Debug, Default)]
pub struct StopTick {
    run: Option<u64>,
}

impl StopTick {
    /// Whether this clock sample is the followed run's stop tick.
    pub fn heard(&mut self, payload: &[u8]) -> bool {
        let Ok(clock) = decode::<Clock>(payload) else { return false };
        *self.run.get_or_insert(clock.header.run) == clock.header.run && clock.stop
    }
}

/// One line about a finished recording.
pub fn summary_line(stats: &RecordStats, wall: Duration) -> String {
    format!(
        "recorded {} messages on {} keys ({:.1} MB of payload, file {:.1} MB) to {} in {:.1} s",
        stats.messages,
        stats.channels.len(),
        stats.payload_bytes as f64 / 1e6,
        stats.file_bytes as f64 / 1e6,
        stats.file.display(),
        wall.as_secs_f64()
    )
}

/// The recorder's session: flags over the config's `[network]`, the observer's credentials on
/// a secure bus.
fn session_spec(args: &BusArgs, exp: Option<&Experiment>) -> anyhow::Result<SessionSpec> {
    let network = exp.map(|e| &e.network);
    let zenoh_config = network.and_then(|n| n.zenoh_config.as_ref().map(PathBuf::from));
    let mode = args.mode.or_else(|| {
        zenoh_config.is_none().then(|| network.map_or(NetworkMode::Client, |n| n.mode))
    });
    let identity = match exp {
        Some(e) if e.security.mode.is_secure() => {
            let dir = args
                .credentials
                .clone()
                .or_else(|| e.security.credentials.as_ref().map(PathBuf::from))
                .context("[security]: give --credentials DIR (the observer's are used)")?;
            Some(Identity {
                mode: e.security.mode,
                dir,
                role: Role::Observer,
                swarm: e.swarm().as_str().to_owned(),
            })
        }
        _ => None,
    };
    Ok(SessionSpec {
        connect: if args.connect.is_empty() {
            network.map(|n| n.connect.clone()).unwrap_or_default()
        } else {
            args.connect.clone()
        },
        listen: Vec::new(),
        lease_ms: network.and_then(|n| n.lease_ms),
        mode: mode.map(Into::into),
        zenoh_config,
        identity,
        shared_memory: network.map(|n| n.shared_memory),
    })
}
