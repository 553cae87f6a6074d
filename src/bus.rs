//! The Zenoh side of every process: opening a session from the experiment's `[network]` section,
//! publishing messages, and funnelling every subscription into one channel so that a node's
//! loop handles its inputs one at a time, in arrival order.

use advswarm_protocol::{DecodeError, Message, decode, encode_into};
use std::collections::BTreeMap;
use std::path::PathBuf;
use tokio::sync::mpsc;
use zenoh::Session;
use zenoh::key_expr::KeyExpr;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;

/// How to open one Zenoh session: a Zenoh JSON5 file, or our defaults, with overrides.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SessionSpec {
    /// A Zenoh JSON5 configuration file (Zenoh's own format); None = our defaults.
    pub zenoh_config: Option<PathBuf>,
    /// `client`, `peer` or `router`; None = the file's (or `client`).
    pub mode: Option<String>,
    /// Endpoints to connect to; empty = the file's.
    pub connect: Vec<String>,
    /// Endpoints to listen on; empty = the file's (or, for a peer, an ephemeral loopback port).
    pub listen: Vec<String>,
    /// Link lease, ms (None = the file's or Zenoh's 10 s).
    pub lease_ms: Option<u64>,
}

fn set(cfg: &mut zenoh::Config, key: &str, value: &str) -> anyhow::Result<()> {
    cfg.insert_json5(key, value).map_err(|e| anyhow::anyhow!("zenoh config {key} = {value}: {e}"))
}

/// The Zenoh configuration of a spec. Without a file: multicast scouting off (processes find
/// each other only through explicit endpoints, which works in sandboxes, CI and across hosts
/// alike, DESIGN.md), and gossip over the existing links on for routers and peers, so that peers
/// learn each other's locators and connect directly; clients ignore it.
pub fn zenoh_config(spec: &SessionSpec) -> anyhow::Result<zenoh::Config> {
    let mut cfg = match &spec.zenoh_config {
        Some(path) => zenoh::Config::from_file(path)
            .map_err(|e| anyhow::anyhow!("cannot read the Zenoh config {}: {e}", path.display()))?,
        None => {
            let mut cfg = zenoh::Config::default();
            let mode = spec.mode.as_deref().unwrap_or("client");
            set(&mut cfg, "scouting/multicast/enabled", "false")?;
            set(
                &mut cfg,
                "scouting/gossip/enabled",
                if mode == "client" { "false" } else { "true" },
            )?;
            if mode == "client" {
                // Wait up to 30 s for the router instead of failing at once (Zenoh's client
                // default), so processes started by hand or on other hosts need no order.
                set(&mut cfg, "connect/timeout_ms", "30000")?;
                set(
                    &mut cfg,
                    "connect/retry",
                    "{ period_init_ms: 200, period_max_ms: 1000, period_increase_factor: 2 }",
                )?;
            }
            if mode == "peer" && spec.listen.is_empty() {
                // Peers talk to each other directly: each listens on an ephemeral loopback port
                // (not the default any-address).
                set(&mut cfg, "listen/endpoints", "[\"tcp/127.0.0.1:0\"]")?;
            }
            cfg
        }
    };
    if let Some(mode) = &spec.mode {
        set(&mut cfg, "mode", &format!("{mode:?}"))?;
    }
    if !spec.connect.is_empty() {
        set(&mut cfg, "connect/endpoints", &serde_json::to_string(&spec.connect)?)?;
    }
    if !spec.listen.is_empty() {
        set(&mut cfg, "listen/endpoints", &serde_json::to_string(&spec.listen)?)?;
    }
    if let Some(lease) = spec.lease_ms {
        set(&mut cfg, "transport/link/tx/lease", &lease.to_string())?;
    }
    Ok(cfg)
}

/// Opens a session from a spec.
pub async fn open(spec: &SessionSpec) -> anyhow::Result<Session> {
    let cfg = zenoh_config(spec)?;
    zenoh::open(cfg).await.map_err(|e| {
        anyhow::anyhow!(
            "cannot open a Zenoh session (mode {}, connect {:?}, listen {:?}{}): {e}",
            spec.mode.as_deref().unwrap_or("from the config file"),
            spec.connect,
            spec.listen,
            spec.zenoh_config
                .as_ref()
                .map(|p| format!(", file {}", p.display()))
                .unwrap_or_default()
        )
    })
}

/// Opens the launcher's session as a Zenoh router listening on `listen`.
pub async fn open_router(listen: &[String], lease_ms: Option<u64>) -> anyhow::Result<Session> {
    let spec = SessionSpec {
        mode: Some("router".into()),
        listen: listen.to_vec(),
        lease_ms,
        ..SessionSpec::default()
    };
    open(&spec)
        .await
        .map_err(|e| anyhow::anyhow!("cannot start the Zenoh router on {listen:?}: {e}"))
}

/// A publisher that encodes messages with the protocol's CBOR codec into a reused buffer.
pub struct Outlet {
    publisher: Publisher<'static>,
    buf: Vec<u8>,
}

impl Outlet {
    /// Declares a reliable publisher that blocks rather than drops under congestion: in lockstep
    /// a dropped tick would stall the run.
    pub async fn declare(session: &Session, key: KeyExpr<'static>) -> anyhow::Result<Self> {
        let publisher = session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(|e| anyhow::anyhow!("cannot declare a publisher on {key}: {e}"))?;
        Ok(Self { publisher, buf: Vec::new() })
    }

    /// Encodes and publishes one message.
    pub async fn send<M: Message>(&mut self, msg: &M) -> anyhow::Result<()> {
        encode_into(msg, &mut self.buf);
        self.send_bytes(self.buf.clone()).await
    }

    /// Publishes bytes as they are (a resend of an earlier message).
    pub async fn send_bytes(&self, bytes: Vec<u8>) -> anyhow::Result<()> {
        self.publisher
            .put(bytes)
            .await
            .map_err(|e| anyhow::anyhow!("publish on {}: {e}", self.publisher.key_expr()))
    }

    /// The last encoded message (for resending).
    pub fn last_bytes(&self) -> &[u8] {
        &self.buf
    }
}

/// One received sample: which subscription it came from, its key and its payload.
#[derive(Debug)]
pub struct Inbound<T> {
    /// The tag given when subscribing.
    pub tag: T,
    /// The sample's key expression.
    pub key: String,
    /// The raw payload.
    pub payload: Vec<u8>,
}

/// Subscribes to `key` and forwards every sample, tagged, into `tx`. The returned subscriber
/// must be kept alive for as long as samples are wanted.
pub async fn subscribe<T: Clone + Send + Sync + 'static>(
    session: &Session,
    key: KeyExpr<'static>,
    tag: T,
    tx: mpsc::UnboundedSender<Inbound<T>>,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    session
        .declare_subscriber(key.clone())
        .callback(move |sample| {
            // A closed channel means the node is shutting down: dropping the sample is right.
            let _ = tx.send(Inbound {
                tag: tag.clone(),
                key: sample.key_expr().as_str().to_owned(),
                payload: sample.payload().to_bytes().into_owned(),
            });
        })
        .await
        .map_err(|e| anyhow::anyhow!("cannot subscribe to {key}: {e}"))
}

/// Subscribes to the liveliness tokens under `key` (those already declared first) and forwards
/// each change, tagged, into `tx`: payload `[1]` when a token appears, `[0]` when it goes.
pub async fn subscribe_liveliness<T: Clone + Send + Sync + 'static>(
    session: &Session,
    key: KeyExpr<'static>,
    tag: T,
    tx: mpsc::UnboundedSender<Inbound<T>>,
) -> anyhow::Result<zenoh::pubsub::Subscriber<()>> {
    session
        .liveliness()
        .declare_subscriber(key.clone())
        .history(true)
        .callback(move |sample| {
            let up = sample.kind() == zenoh::sample::SampleKind::Put;
            let _ = tx.send(Inbound {
                tag: tag.clone(),
                key: sample.key_expr().as_str().to_owned(),
                payload: vec![u8::from(up)],
            });
        })
        .await
        .map_err(|e| anyhow::anyhow!("cannot subscribe to the liveliness of {key}: {e}"))
}

/// Parses a key expression built from validated names.
pub fn key(text: String) -> anyhow::Result<KeyExpr<'static>> {
    KeyExpr::try_from(text.clone())
        .map_err(|e| anyhow::anyhow!("invalid key expression {text}: {e}"))
}

/// Counts of inputs that were dropped, by reason — never fatal, always reported.
#[derive(Debug, Default, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DropCounts {
    counts: BTreeMap<String, u64>,
}

impl DropCounts {
    /// Counts one dropped input under `reason` and logs it at debug level.
    pub fn count(&mut self, reason: &str, key: &str) {
        tracing::debug!(%key, reason, "input dropped");
        *self.counts.entry(reason.to_owned()).or_default() += 1;
    }

    /// Counts a decode failure under a reason derived from the error kind.
    pub fn count_decode(&mut self, err: &DecodeError, key: &str) {
        let reason = match err {
            DecodeError::SchemaMismatch { .. } => "wrong_schema",
            _ => "undecodable",
        };
        tracing::debug!(%key, %err, "undecodable input");
        *self.counts.entry(reason.to_owned()).or_default() += 1;
    }

    /// Total dropped inputs.
    pub fn total(&self) -> u64 {
        self.counts.values().sum()
    }
}

/// Decodes a payload as `M`, counting a failure.
pub fn decode_counted<M: Message>(bytes: &[u8], key: &str, drops: &mut DropCounts) -> Option<M> {
    match decode::<M>(bytes) {
        Ok(m) => Some(m),
        Err(e) => {
            drops.count_decode(&e, key);
            None
        }
    }
}
