//! The Zenoh side of every process: opening a session from the experiment's `[network]` section,
//! publishing messages, and funnelling every subscription into one channel so that a node's
//! loop handles its inputs one at a time, in arrival order.

use advswarm_protocol::{DecodeError, Message, decode, encode_into};
use std::collections::BTreeMap;
use tokio::sync::mpsc;
use zenoh::Session;
use zenoh::key_expr::KeyExpr;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;

/// Multicast and gossip scouting off: processes find each other only through explicit
/// endpoints, which works in sandboxes and CI and across hosts alike (DESIGN.md).
fn base_config(mode: &str) -> anyhow::Result<zenoh::Config> {
    let mut cfg = zenoh::Config::default();
    let set = |cfg: &mut zenoh::Config, key: &str, value: &str| {
        cfg.insert_json5(key, value).map_err(|e| anyhow::anyhow!("zenoh config {key}: {e}"))
    };
    set(&mut cfg, "mode", &format!("{mode:?}"))?;
    set(&mut cfg, "scouting/multicast/enabled", "false")?;
    set(&mut cfg, "scouting/gossip/enabled", "false")?;
    Ok(cfg)
}

/// Opens the launcher's session as a Zenoh router listening on `listen`.
pub async fn open_router(listen: &str) -> anyhow::Result<Session> {
    let mut cfg = base_config("router")?;
    // Gossip over the existing links (not multicast): peers learn each other's locators and
    // connect directly, and the router brokers for those that cannot. Clients ignore it.
    cfg.insert_json5("scouting/gossip/enabled", "true")
        .map_err(|e| anyhow::anyhow!("zenoh gossip: {e}"))?;
    cfg.insert_json5("listen/endpoints", &serde_json::to_string(&[listen])?)
        .map_err(|e| anyhow::anyhow!("zenoh listen endpoint {listen}: {e}"))?;
    zenoh::open(cfg)
        .await
        .map_err(|e| anyhow::anyhow!("cannot start the Zenoh router on {listen}: {e}"))
}

/// Opens a node's session in `mode` (client or peer) connected to `connect`.
pub async fn open_node(mode: &str, connect: &[String]) -> anyhow::Result<Session> {
    let mut cfg = base_config(mode)?;
    cfg.insert_json5("connect/endpoints", &serde_json::to_string(connect)?)
        .map_err(|e| anyhow::anyhow!("zenoh connect endpoints {connect:?}: {e}"))?;
    if mode == "peer" {
        // Peers talk to each other directly: each listens on an ephemeral loopback port (not the
        // default any-address) and learns the others' locators by gossip through the router.
        cfg.insert_json5("listen/endpoints", "[\"tcp/127.0.0.1:0\"]")
            .map_err(|e| anyhow::anyhow!("zenoh listen endpoints: {e}"))?;
        cfg.insert_json5("scouting/gossip/enabled", "true")
            .map_err(|e| anyhow::anyhow!("zenoh gossip: {e}"))?;
    }
    zenoh::open(cfg)
        .await
        .map_err(|e| anyhow::anyhow!("cannot connect to Zenoh at {connect:?}: {e}"))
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

/// Parses a key expression built from validated names.
pub fn key(text: String) -> anyhow::Result<KeyExpr<'static>> {
    KeyExpr::try_from(text.clone())
        .map_err(|e| anyhow::anyhow!("invalid key expression {text}: {e}"))
}

/// Counts of inputs that were dropped, by reason — never fatal, always reported.
#[derive(Debug, Default, Clone, serde::Serialize)]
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
