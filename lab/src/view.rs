//! `advswarm view`: a live run in the Foxglove app, over Foxglove's WebSocket protocol (the
//! `foxglove` crate's server). Every sample on the swarm's keys goes through the same
//! [`Translator`] as a recording's Foxglove channels: camera images, boxes as image
//! annotations, the 3D scene, ‖P‖₂, NIS, the observability ratio and the attack's activity as
//! plottable series. Open Foxglove, "Open connection", `ws://HOST:PORT`; docs/recording.md has
//! a layout.
//!
//! A viewer never slows the swarm: samples wait in a bounded queue, and those that find it
//! full are dropped and counted (a recorder, by contrast, makes the bus wait).

use advswarm_bus::record::BusArgs;
use advswarm_bus::record::foxglove::Translator;
use anyhow::Context;
use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use tokio::sync::mpsc;

/// Samples the viewer holds before it drops new ones.
const QUEUE: usize = 256;

/// Arguments of `advswarm view`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, Clone, clap::Args)]
pub struct ViewArgs {
    /// How to join the bus.
    #[command(flatten)]
    pub bus: BusArgs,
    /// Address the WebSocket server listens on.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Its port (0: any free one, printed).
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// One camera frame in N goes out as an image (0: none): a frame is 0.9 MB, and 30 of them
    /// a second per drone are more than most links to a laptop carry.
    #[arg(long, default_value_t = 3)]
    pub image_every: u64,
    /// End at the stop tick of the run whose clock was heard first, rather than at SIGINT or SIGTERM.
    #[arg(long)]
    pub until_stop: bool,
}

/// Runs `advswarm view` until a signal (or the stop tick with `--until-stop`).
pub async fn run(args: &ViewArgs) -> anyhow::Result<()> {
    let exp = args.bus.experiment()?;
    let keys = args.bus.keys(exp.as_ref());
    let session = args.bus.open(exp.as_ref()).await?;
    let ctx = foxglove::Context::new();
    let server = foxglove::WebSocketServer::new()
        .name("advswarm")
        .bind(args.host.clone(), args.port)
        .context(&ctx)
        .start()
        .await
        .map_err(|e| anyhow::anyhow!("cannot start the Foxglove WebSocket server: {e}"))?;
    let (tx, mut rx) = mpsc::channel::<(String, zenoh::bytes::ZBytes, u64)>(QUEUE);
    let dropped = Arc::new(AtomicU64::new(0));
    let counter = dropped.clone();
    let key = zenoh::key_expr::KeyExpr::try_from(keys.clone())
        .map_err(|e| anyhow::anyhow!("--keys {keys:?}: {e}"))?;
    let _subscriber = session
        .declare_subscriber(key)
        .callback(move |sample| {
            let item = (
                sample.key_expr().as_str().to_owned(),
                sample.payload().clone(),
                advswarm_bus::process::unix_ns(),
            );
            if tx.try_send(item).is_err() {
                counter.fetch_add(1, Ordering::Relaxed);
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("cannot subscribe to {keys}: {e}"))?;
    eprintln!(
        "view: {keys} on ws://{}:{} (Foxglove: Open connection → Foxglove WebSocket)",
        args.host,
        server.port()
    );
    let mut translator = Translator::new(args.image_every);
    let mut stop_tick = advswarm_bus::record::StopTick::default();
    let mut channels: HashMap<String, Arc<foxglove::RawChannel>> = HashMap::new();
    let mut sent = 0u64;
    let mut signal = std::pin::pin!(advswarm_bus::process::shutdown_signal());
    loop {
        let (key, payload, recv_ns) = tokio::select! {
            item = rx.recv() => match item {
                Some(item) => item,
                None => break,
            },
            () = &mut signal => break,
        };
        let bytes = payload.to_bytes();
        for out in translator.translate(&key, &bytes) {
            let channel = match channels.get(&out.topic) {
                Some(c) => c.clone(),
                None => {
                    let c = ctx
                        .channel_builder(out.topic.clone())
                        .schema(out.schema)
                        .message_encoding(out.encoding)
                        .build_raw()
                        .map_err(|e| anyhow::anyhow!("Foxglove channel {}: {e}", out.topic))?;
                    channels.insert(out.topic.clone(), c.clone());
                    c
                }
            };
            channel.log_with_meta(&out.data, foxglove::PartialMetadata { log_time: Some(recv_ns) });
            sent += 1;
        }
        if args.until_stop && key.ends_with("/clock") && stop_tick.heard(&bytes) {
            break;
        }
    }
    eprintln!(
        "view: {sent} Foxglove messages on {} channels, {} samples dropped while the viewer was behind",
        channels.len(),
        dropped.load(Ordering::Relaxed)
    );
    let _ = server.stop();
    session.close().await.map_err(|e| anyhow::anyhow!("{e}")).context("closing the session")?;
    Ok(())
}
