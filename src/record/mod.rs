//! The flight recorder: every sample on the swarm's keys into one MCAP file (`advswarm record`,
//! `advswarm run --record`), read back by `advswarm play` and `advswarm replay --mcap`, and by
//! any MCAP reader (Foxglove, the `mcap` Python package: examples/python/read_mcap.py).
//!
//! `writer.rs` is the file side (a thread: the bus never waits on the disk, only on a full
//! queue), `read.rs` reads a file back, `schema.rs` names each key's message type and its
//! CDDL, `play.rs` puts a recording back on the bus. docs/recording.md is the user's page.

pub mod foxglove;
pub mod play;
pub mod read;
pub mod schema;
#[cfg(test)]
mod tests;
pub mod trace;
pub mod view;
pub mod writer;

pub use writer::{RecordStats, Recorder, RecorderOptions, Sink};

use crate::bus::{self, BusContext, SessionSpec};
use crate::security::{Identity, Role};
use advswarm_experiment::{Experiment, NetworkMode};
use advswarm_protocol::{Clock, Key, Selector, SwarmName, decode};
use anyhow::Context;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use zenoh::key_expr::KeyExpr;

/// How a recorder or viewer joins the bus (`advswarm record`, `advswarm view`).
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
        bus::open(&spec).await
    }
}

/// Arguments of `advswarm record`.
#[derive(Debug, Clone, clap::Args)]
pub struct RecordArgs {
    /// The MCAP file to write (replaced if it exists).
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub bus: BusArgs,
    /// One camera frame in N also as a Foxglove image (`foxglove.RawImage`; 0: none).
    #[arg(long, default_value_t = writer::DEFAULT_IMAGE_EVERY)]
    pub foxglove_image_every: u64,
    /// No Foxglove channels, only the verbatim ones.
    #[arg(long)]
    pub no_foxglove: bool,
    /// End at the stop tick of the run whose clock was heard first (once the samples after it
    /// have settled), rather than at SIGINT or SIGTERM.
    #[arg(long)]
    pub until_stop: bool,
    /// End after this many seconds.
    #[arg(long)]
    pub duration_s: Option<f64>,
}

/// How long the bus must be quiet after the end before the file is closed, and the most that
/// waiting may take.
pub const SETTLE_QUIET: Duration = Duration::from_millis(200);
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
    m.insert("started_unix_ns".into(), crate::node::unix_ns().to_string());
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

/// Runs `advswarm record` until a signal, the stop tick (`--until-stop`) or `--duration-s`.
pub async fn run(args: &RecordArgs) -> anyhow::Result<()> {
    let exp = args.bus.experiment()?;
    let keys = args.bus.keys(exp.as_ref());
    let session = args.bus.open(exp.as_ref()).await?;
    let options = RecorderOptions {
        metadata: metadata(exp.as_ref(), args.bus.config.as_deref(), &keys),
        foxglove_image_every: (!args.no_foxglove).then_some(args.foxglove_image_every),
        ..RecorderOptions::default()
    };
    let recorder = Recorder::create(&args.out, options)?;
    let subscriber = subscribe(&session, &keys, recorder.sink()).await?;
    // The stop tick: on the clock of the recorded swarm(s).
    let (tx, mut clock_rx) = tokio::sync::mpsc::unbounded_channel();
    let clock_keys = match &exp {
        Some(e) => Key::clock(e.swarm().clone()).to_key_expr(),
        None => KeyExpr::try_from("advswarm/*/clock").bus_context(|| "the clock key")?,
    };
    let _clock = bus::subscribe(&session, clock_keys, (), tx).await?;
    eprintln!("recording {keys} to {}", args.out.display());
    let started = Instant::now();
    let mut stop_tick = StopTick::default();
    let stopped = async {
        loop {
            match clock_rx.recv().await {
                Some(m) => {
                    if args.until_stop && stop_tick.heard(&m.payload.to_bytes()) {
                        return;
                    }
                }
                None => return std::future::pending().await,
            }
        }
    };
    let timeout = async {
        match args.duration_s {
            Some(s) => {
                tokio::time::sleep(Duration::try_from_secs_f64(s).unwrap_or(Duration::MAX)).await
            }
            None => std::future::pending().await,
        }
    };
    let signalled = tokio::select! {
        () = stopped => false,
        () = timeout => false,
        () = crate::node::shutdown_signal() => true,
    };
    if !signalled {
        recorder.settle(SETTLE_QUIET, SETTLE_MAX).await;
    }
    drop(subscriber);
    let stats = recorder.finish()?;
    advswarm_experiment::rundir::write_json(&stats_path(&args.out), &stats)?;
    eprintln!("{}", summary_line(&stats, started.elapsed()));
    if let Err(e) = session.close().await {
        tracing::warn!("closing the Zenoh session: {e}");
    }
    Ok(())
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
        mode: mode.map(|m| m.as_str().to_owned()),
        zenoh_config,
        identity,
        shared_memory: network.map(|n| n.shared_memory),
    })
}
