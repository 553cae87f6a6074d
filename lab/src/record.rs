//! `advswarm record`: every sample on the swarm's keys into one MCAP file until a signal,
//! the stop tick or a duration.

use advswarm_bus::record::{
    BusArgs, Recorder, RecorderOptions, SETTLE_MAX, SETTLE_QUIET, StopTick, metadata, stats_path,
    subscribe, summary_line, writer,
};
use advswarm_bus::{self as bus, BusContext};
use advswarm_protocol::Key;
use std::path::PathBuf;
use std::time::{Duration, Instant};
use zenoh::key_expr::KeyExpr;

/// Arguments of `advswarm record`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, Clone, clap::Args)]
pub struct RecordArgs {
    /// The MCAP file to write (replaced if it exists).
    #[arg(long)]
    pub out: PathBuf,
    /// How to join the bus.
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
        () = advswarm_bus::process::shutdown_signal() => true,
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
