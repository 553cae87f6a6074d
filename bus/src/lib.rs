//! `advswarm-bus`: the Zenoh side of every process — opening a session from the experiment's `[network]` section,
//! publishing messages, and funnelling every subscription into one channel so that a node's
//! loop handles its inputs one at a time, in arrival order; the checks every input passes
//! ([`same_run`], [`decode_counted`]); who may say what on a secured bus ([`security`]); the
//! Zenoh router ([`router`]); the flight recorder's file side ([`record`]); and what every
//! process does around its session ([`process`], [`netns`]).

#![warn(missing_docs)]

use advswarm_experiment::stats::DropCounts;
use advswarm_experiment::stats::DropReason;
use advswarm_protocol::{Message, decode, decode_shared, encode_into};
use anyhow::Context;
use std::path::PathBuf;
use std::sync::Arc;
use tokio::sync::mpsc;
use zenoh::key_expr::KeyExpr;
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::{Session, Wait};

pub mod netns;
pub mod process;
pub mod record;
pub mod router;
pub mod security;
mod shared_memory;

/// A Zenoh session's mode: a run's processes are clients or peers (`[network] mode`), its
/// routers routers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SessionMode {
    /// Every message through a router.
    Client,
    /// Direct links to other peers, found by gossip through the router.
    Peer,
    /// A router.
    Router,
}

impl SessionMode {
    /// Its name in Zenoh's configuration.
    pub fn as_str(self) -> &'static str {
        match self {
            SessionMode::Client => "client",
            SessionMode::Peer => "peer",
            SessionMode::Router => "router",
        }
    }
}

impl From<advswarm_experiment::NetworkMode> for SessionMode {
    fn from(mode: advswarm_experiment::NetworkMode) -> Self {
        match mode {
            advswarm_experiment::NetworkMode::Client => SessionMode::Client,
            advswarm_experiment::NetworkMode::Peer => SessionMode::Peer,
        }
    }
}

/// How to open one Zenoh session: a Zenoh JSON5 file, or our defaults, with overrides.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SessionSpec {
    /// A Zenoh JSON5 configuration file (Zenoh's own format); None = our defaults.
    pub zenoh_config: Option<PathBuf>,
    /// The session's Zenoh mode; None = the file's (or client).
    pub mode: Option<SessionMode>,
    /// Endpoints to connect to; empty = the file's.
    pub connect: Vec<String>,
    /// Endpoints to listen on; empty = the file's (or, for a peer, an ephemeral loopback port).
    pub listen: Vec<String>,
    /// Link lease, ms (None = the file's or Zenoh's 10 s).
    pub lease_ms: Option<u64>,
    /// Who this session is on a secure bus (`[security]`); None = no credentials. With TLS the
    /// spec's `tcp/` endpoints are opened as `tls/`.
    pub identity: Option<security::Identity>,
    /// Whether large messages (camera frames) may go through shared memory to sessions on the
    /// same host (`[network] shared_memory`); None = the file's, or on.
    pub shared_memory: Option<bool>,
}

impl SessionSpec {
    /// Endpoints as this session opens them: `tcp/` as `tls/` on a tls bus.
    pub fn opened(&self, endpoints: &[String]) -> Vec<String> {
        let mode = self
            .identity
            .as_ref()
            .map_or(advswarm_experiment::security::SecurityMode::None, |i| i.mode);
        endpoints.iter().map(|e| mode.endpoint(e)).collect()
    }
}

/// `anyhow::Context` for Zenoh's results: their error is a boxed trait object, which `Context`
/// cannot take, so this boxes it into an `anyhow::Error` with its chain kept and adds `what`.
pub trait BusContext<T> {
    /// The error, if any, with `what()` as its context.
    fn bus_context<C>(self, what: impl FnOnce() -> C) -> anyhow::Result<T>
    where
        C: std::fmt::Display + Send + Sync + 'static;
}

impl<T> BusContext<T> for zenoh::Result<T> {
    fn bus_context<C>(self, what: impl FnOnce() -> C) -> anyhow::Result<T>
    where
        C: std::fmt::Display + Send + Sync + 'static,
    {
        self.map_err(|e| anyhow::Error::from_boxed(e).context(what()))
    }
}

fn set(cfg: &mut zenoh::Config, key: &str, value: &str) -> anyhow::Result<()> {
    cfg.insert_json5(key, value).bus_context(|| format!("zenoh config {key} = {value}"))
}

/// Batches queued per link for data-priority messages in the sessions we configure (Zenoh's
/// default is 4, its most 16): a whole camera frame, so that publishing one does not wait on
/// the socket. The deployment files in configs/deploy/ set the same.
pub const TX_QUEUE_DATA: usize = 16;
// 16 batches of Zenoh's 64 KB hold a raw 640x480 frame.
const _: () = assert!(TX_QUEUE_DATA * 65_535 > 640 * 480 * 3);

/// The Zenoh configuration of a spec. Without a file: multicast scouting off (processes find
/// each other only through explicit endpoints, which works in sandboxes, CI and across hosts
/// alike, DESIGN.md), and gossip over the existing links on for routers and peers, so that peers
/// learn each other's locators and connect directly; clients ignore it.
pub fn zenoh_config(spec: &SessionSpec) -> anyhow::Result<zenoh::Config> {
    let mut cfg = match &spec.zenoh_config {
        Some(path) => zenoh::Config::from_file(path)
            .bus_context(|| format!("cannot read the Zenoh config {}", path.display()))?,
        None => {
            let mut cfg = zenoh::Config::default();
            let mode = spec.mode.unwrap_or(SessionMode::Client);
            set(&mut cfg, "scouting/multicast/enabled", "false")?;
            // A camera frame (921 KB raw) is 15 batches of 64 KB. With Zenoh's default of 4
            // batches queued per link, `put` waits on the socket for most of them: 0.5 ms of
            // the simulator's tick per frame, frames to different robots one after another.
            // With 16 (Zenoh's most) a frame is queued whole and the links drain side by side
            // (Exp. 1 on the detector: 7.5 -> 6.8 s of tick loop; BENCHMARKS.md).
            set(&mut cfg, "transport/link/tx/queue/size/data", &TX_QUEUE_DATA.to_string())?;
            set(
                &mut cfg,
                "scouting/gossip/enabled",
                if mode == SessionMode::Client { "false" } else { "true" },
            )?;
            if mode == SessionMode::Client {
                // Wait up to 30 s for the router instead of failing at once (Zenoh's client
                // default), so processes started by hand or on other hosts need no order.
                set(&mut cfg, "connect/timeout_ms", "30000")?;
            }
            // Dial a lost endpoint again every 0.2 s, backing off to 1 s. Zenoh's default backs
            // off to 4 s: a router whose link to another site came back after a partition took
            // 4.1 s to re-dial it (two-sites-partition-netlab: the states flowed again 4.1 s
            // after the link was up; with this, ~1 s; docs/topology.md).
            set(
                &mut cfg,
                "connect/retry",
                "{ period_init_ms: 200, period_max_ms: 1000, period_increase_factor: 2 }",
            )?;
            if mode == SessionMode::Peer && spec.listen.is_empty() {
                // Peers talk to each other directly: each listens on an ephemeral loopback port
                // (not the default any-address).
                set(&mut cfg, "listen/endpoints", "[\"tcp/127.0.0.1:0\"]")?;
            }
            cfg
        }
    };
    if let Some(mode) = spec.mode {
        set(&mut cfg, "mode", &format!("{:?}", mode.as_str()))?;
    }
    if !spec.connect.is_empty() {
        set(&mut cfg, "connect/endpoints", &serde_json::to_string(&spec.opened(&spec.connect))?)?;
    }
    if !spec.listen.is_empty() {
        set(&mut cfg, "listen/endpoints", &serde_json::to_string(&spec.opened(&spec.listen))?)?;
    }
    if let Some(identity) = &spec.identity {
        security::zenoh_config::secure(&mut cfg, identity)?;
    }
    if let Some(on) = spec.shared_memory {
        set(&mut cfg, "transport/shared_memory/enabled", if on { "true" } else { "false" })?;
    }
    if cfg.get_json("transport/shared_memory/enabled").is_ok_and(|on| on == "true")
        && let Some(why) = shared_memory::refusal()
    {
        static SAID: std::sync::Once = std::sync::Once::new();
        SAID.call_once(|| tracing::info!("{why}"));
        set(&mut cfg, "transport/shared_memory/enabled", "false")?;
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
        // A router that refuses our credentials looks, from here, like one that cannot be
        // reached: say who we were, so the refusal can be told from an outage.
        let who = match &spec.identity {
            Some(i) => format!(
                ", as role {} with {} credentials from {} (a refusal by the router looks like this too: see its log)",
                i.role,
                i.mode,
                i.dir.display()
            ),
            None => String::new(),
        };
        anyhow::anyhow!(
            "cannot open a Zenoh session (mode {}, connect {:?}, listen {:?}{}{who}): {e}",
            spec.mode.map_or("from the config file", SessionMode::as_str),
            spec.opened(&spec.connect),
            spec.opened(&spec.listen),
            spec.zenoh_config
                .as_ref()
                .map(|p| format!(", file {}", p.display()))
                .unwrap_or_default()
        )
    })
}

/// Opens the launcher's session as a Zenoh router listening on `listen`, with `identity` (and
/// so the access-control rules of its credentials) on a secure bus.
pub async fn open_router(
    listen: &[String],
    lease_ms: Option<u64>,
    identity: Option<security::Identity>,
) -> anyhow::Result<Session> {
    let spec = SessionSpec {
        mode: Some(SessionMode::Router),
        listen: listen.to_vec(),
        lease_ms,
        identity,
        ..SessionSpec::default()
    };
    open(&spec).await.with_context(|| format!("cannot start the Zenoh router on {listen:?}"))
}

/// An encoded message as Zenoh holds it: reference-counted, so a clone kept for a resend
/// (lockstep) or handed to the publisher is not a copy — a camera frame is a megabyte.
pub use zenoh::bytes::ZBytes as Payload;

/// A payload as one shared buffer: Zenoh's own, reference-counted, when it is one slice (a
/// message within one batch), else copied once into a contiguous one (a camera frame arrives
/// as its 64 KB fragments).
pub fn shared(payload: &Payload) -> bytes::Bytes {
    /// A one-slice payload, seen as its slice.
    struct OneSlice(Payload);
    impl AsRef<[u8]> for OneSlice {
        fn as_ref(&self) -> &[u8] {
            self.0.slices().next().unwrap_or_default()
        }
    }
    let mut slices = payload.slices();
    match (slices.next(), slices.next()) {
        (Some(_), None) => bytes::Bytes::from_owner(OneSlice(payload.clone())),
        _ => bytes::Bytes::from(payload.to_bytes().into_owned()),
    }
}

/// A publisher that encodes messages with the protocol's CBOR codec, keeping the last one.
pub struct Outlet {
    publisher: Arc<Publisher<'static>>,
    last: Payload,
}

/// A message's CBOR encoding as a payload, encoded once into a buffer of `size_hint` bytes.
fn encoded<M: Message>(msg: &M, size_hint: usize) -> Payload {
    let mut buf = Vec::with_capacity(size_hint);
    encode_into(msg, &mut buf);
    Payload::from(buf)
}

/// An [`Outlet`]'s publisher for another thread: the simulator's render threads publish each
/// camera frame as soon as it is painted, side by side, instead of handing it back to be
/// published one after another (in lockstep the frames are a tick's critical path).
#[derive(Clone)]
pub struct OutletHandle {
    publisher: Arc<Publisher<'static>>,
}

impl OutletHandle {
    /// Encodes and publishes one message from a plain thread, blocking until Zenoh has queued
    /// it (Zenoh's `put` does not need a runtime); the encoded payload, for
    /// [`Outlet::keep_last`]. `size_hint`: the encoding's expected length.
    pub fn send_blocking<M: Message>(&self, msg: &M, size_hint: usize) -> anyhow::Result<Payload> {
        let payload = encoded(msg, size_hint);
        self.publisher
            .put(payload.clone())
            .wait()
            .bus_context(|| format!("publish on {}", self.publisher.key_expr()))?;
        Ok(payload)
    }
}

impl Outlet {
    /// Declares a reliable publisher that blocks rather than drops under congestion: in lockstep
    /// a dropped tick would stall the run.
    pub async fn declare(session: &Session, key: KeyExpr<'static>) -> anyhow::Result<Self> {
        let publisher = session
            .declare_publisher(key.clone())
            .congestion_control(CongestionControl::Block)
            .await
            .bus_context(|| format!("cannot declare a publisher on {key}"))?;
        Ok(Self { publisher: Arc::new(publisher), last: Payload::default() })
    }

    /// The publisher for another thread ([`OutletHandle`]).
    pub fn handle(&self) -> OutletHandle {
        OutletHandle { publisher: Arc::clone(&self.publisher) }
    }

    /// Keeps a message published through [`Self::handle`] as the last one (for resending).
    pub fn keep_last(&mut self, payload: Payload) {
        self.last = payload;
    }

    /// Encodes and publishes one message: encoded once, into a buffer of the last one's size,
    /// then shared by the publisher and [`Self::last`].
    pub async fn send<M: Message>(&mut self, msg: &M) -> anyhow::Result<()> {
        self.last = encoded(msg, self.last.len());
        self.send_bytes(self.last.clone()).await
    }

    /// Publishes bytes as they are (a resend of an earlier message).
    pub async fn send_bytes(&self, bytes: impl Into<Payload>) -> anyhow::Result<()> {
        self.publisher
            .put(bytes)
            .await
            .bus_context(|| format!("publish on {}", self.publisher.key_expr()))
    }

    /// The last encoded message (for resending; a shared handle, not a copy).
    pub fn last(&self) -> Payload {
        self.last.clone()
    }
}

/// One received sample: which subscription it came from, its key, its kind and its payload.
#[derive(Debug)]
pub struct Inbound<T> {
    /// The tag given when subscribing.
    pub tag: T,
    /// The sample's key expression.
    pub key: String,
    /// `Put` for a publication or a liveliness token that appeared, `Delete` for a token that
    /// went (Zenoh's own sample kind, as the liveliness subscriber delivers it).
    pub kind: SampleKind,
    /// The raw payload, Zenoh's own buffer shared rather than copied (empty for liveliness
    /// changes): a camera frame is decoded from it, or passed on as it is, without a copy of
    /// its megabyte first.
    pub payload: Payload,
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
                kind: sample.kind(),
                payload: sample.payload().clone(),
            });
        })
        .await
        .bus_context(|| format!("cannot subscribe to {key}"))
}

/// Subscribes to the liveliness tokens under `key` (those already declared first) and forwards
/// each change, tagged, into `tx`: kind `Put` when a token appears, `Delete` when it goes.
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
            let _ = tx.send(Inbound {
                tag: tag.clone(),
                key: sample.key_expr().as_str().to_owned(),
                kind: sample.kind(),
                payload: Payload::default(),
            });
        })
        .await
        .bus_context(|| format!("cannot subscribe to the liveliness of {key}"))
}

/// `Some(())` when `header` belongs to run `run`, else a counted [`DropReason::OtherRun`].
pub fn same_run(
    header: &advswarm_protocol::Header,
    run: u64,
    key: &str,
    drops: &mut DropCounts,
) -> Option<()> {
    if header.run == run {
        Some(())
    } else {
        drops.count(DropReason::OtherRun, key);
        None
    }
}

/// Decodes a payload as `M` with its byte strings (a camera frame's pixels) left in the
/// payload's buffer ([`shared`], [`decode_shared`]), counting a failure.
pub fn decode_counted_shared<M: Message>(
    payload: &Payload,
    key: &str,
    drops: &mut DropCounts,
) -> Option<M> {
    match decode_shared::<M>(&shared(payload)) {
        Ok(m) => Some(m),
        Err(e) => {
            drops.count_decode(&e, key);
            None
        }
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

/// Two peer sessions linked over loopback, one listening on a free port of 127.0.0.1 and one
/// connected to it: a bus for a test or an example without a router. `shared_memory` as
/// [`SessionSpec::shared_memory`].
pub async fn loopback_pair(shared_memory: Option<bool>) -> anyhow::Result<(Session, Session)> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .context("no free port on 127.0.0.1")?
        .port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let listen = SessionSpec {
        mode: Some(SessionMode::Peer),
        listen: vec![endpoint.clone()],
        shared_memory,
        ..SessionSpec::default()
    };
    let connect = SessionSpec {
        mode: Some(SessionMode::Peer),
        connect: vec![endpoint],
        shared_memory,
        ..SessionSpec::default()
    };
    Ok((open(&listen).await?, open(&connect).await?))
}

#[cfg(test)]
mod tests;
