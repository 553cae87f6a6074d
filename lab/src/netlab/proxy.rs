//! A TCP proxy that delays what it forwards: the lab's delay and jitter, since this kernel has
//! no netem. Every chunk read from one side is written to the other at
//! max(previous release, arrival + delay + U(0, jitter)), so byte order holds and the delay is
//! exact to the timer's grain (1 ms in tokio).

use anyhow::Context;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::{TcpListener, TcpStream};
use tokio::sync::{OwnedSemaphorePermit, Semaphore, mpsc};
use tokio::time::Instant;

/// Most bytes queued per direction of one connection before the proxy stops reading it, so that
/// a slow receiver slows the sender (TCP backpressure) instead of growing memory.
const MAX_QUEUED: usize = 4 << 20;
/// Largest chunk read at once.
const CHUNK: usize = 64 << 10;

/// How a proxy delays.
#[derive(Debug, Clone, Copy)]
pub struct DelayConfig {
    /// Added to every chunk.
    pub delay: Duration,
    /// Upper bound of the uniform extra delay.
    pub jitter: Duration,
    /// Seeds the jitter (ChaCha8; connection k, direction d uses seed + 2k + d).
    pub seed: u64,
}

/// What a proxy forwarded.
#[derive(Debug, Default)]
pub struct ProxyStats {
    /// Connections accepted.
    pub connections: AtomicU64,
    /// Connections whose upstream connect failed.
    pub failed_connects: AtomicU64,
    /// Bytes client → upstream.
    pub bytes_up: AtomicU64,
    /// Bytes upstream → client.
    pub bytes_down: AtomicU64,
}

/// Listens on `listen` and proxies every connection to `upstream` with the given delay and
/// jitter until `stop` completes; returns what it forwarded.
pub async fn run_delay_proxy(
    listen: SocketAddr,
    upstream: SocketAddr,
    delay: Duration,
    jitter: Duration,
    seed: u64,
    stop: impl Future<Output = ()>,
) -> anyhow::Result<Arc<ProxyStats>> {
    let listener = TcpListener::bind(listen)
        .await
        .with_context(|| format!("delay proxy: cannot bind {listen}"))?;
    let stats = Arc::new(ProxyStats::default());
    serve(listener, upstream, DelayConfig { delay, jitter, seed }, stats.clone(), stop).await;
    Ok(stats)
}

/// Serves an already bound listener (lets callers bind port 0 and learn the port first).
pub async fn serve(
    listener: TcpListener,
    upstream: SocketAddr,
    cfg: DelayConfig,
    stats: Arc<ProxyStats>,
    stop: impl Future<Output = ()>,
) {
    tokio::pin!(stop);
    // Dropping the set when we stop aborts every connection.
    let mut conns = tokio::task::JoinSet::new();
    let mut next: u64 = 0;
    loop {
        tokio::select! {
            () = &mut stop => break,
            // Reap finished connections so the set does not grow.
            Some(_) = conns.join_next(), if !conns.is_empty() => {}
            accepted = listener.accept() => match accepted {
                Ok((client, peer)) => {
                    stats.connections.fetch_add(1, Ordering::Relaxed);
                    let k = next;
                    next += 1;
                    conns.spawn(connection(client, peer, upstream, cfg, k, stats.clone()));
                }
                Err(e) => {
                    // EMFILE and the like: back off rather than spin.
                    tracing::warn!("delay proxy: accept: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                }
            },
        }
    }
}

/// One client: connect upstream, then copy both ways. An error on either direction closes this
/// pair (both sockets drop); an EOF is passed on as a half close after the data before it.
async fn connection(
    client: TcpStream,
    peer: SocketAddr,
    upstream: SocketAddr,
    cfg: DelayConfig,
    k: u64,
    stats: Arc<ProxyStats>,
) {
    let server = match TcpStream::connect(upstream).await {
        Ok(s) => s,
        Err(e) => {
            stats.failed_connects.fetch_add(1, Ordering::Relaxed);
            tracing::warn!("delay proxy: {peer}: cannot connect to {upstream}: {e}");
            return;
        }
    };
    // Small messages (Zenoh frames) should not wait for Nagle on top of the delay.
    for s in [&client, &server] {
        if let Err(e) = s.set_nodelay(true) {
            tracing::debug!("delay proxy: TCP_NODELAY: {e}");
        }
    }
    let (client_r, client_w) = client.into_split();
    let (server_r, server_w) = server.into_split();
    let seed = cfg.seed.wrapping_add(k.wrapping_mul(2));
    let up = pipe(client_r, server_w, cfg, seed, &stats.bytes_up);
    let down = pipe(server_r, client_w, cfg, seed.wrapping_add(1), &stats.bytes_down);
    tokio::pin!(up, down);
    let (first, rest) = tokio::select! {
        r = &mut up => match r {
            Ok(()) => ("client", down.await),
            Err(e) => ("client", Err(e)),
        },
        r = &mut down => match r {
            Ok(()) => ("upstream", up.await),
            Err(e) => ("upstream", Err(e)),
        },
    };
    if let Err(e) = rest {
        tracing::debug!("delay proxy: {peer} (after the {first} closed first): {e}; closing both");
    }
}

/// One direction: a reader stamping each chunk with its release time, and a writer sleeping
/// until then. An error on either ends this direction at once (the caller closes the pair);
/// the reader's EOF ends it once the writer has passed everything on.
async fn pipe(
    from: tokio::net::tcp::OwnedReadHalf,
    to: tokio::net::tcp::OwnedWriteHalf,
    cfg: DelayConfig,
    seed: u64,
    bytes: &AtomicU64,
) -> std::io::Result<()> {
    let (tx, rx) = mpsc::unbounded_channel();
    let reader = read_side(from, tx, cfg, seed);
    let writer = write_side(to, rx, bytes);
    tokio::pin!(reader, writer);
    tokio::select! {
        r = &mut reader => {
            r?;
            writer.await
        }
        // The writer ends on its own only on an error or after the reader is done.
        w = &mut writer => w,
    }
}

/// A chunk, when to write it, and its share of the direction's byte budget.
type Queued = (Instant, Vec<u8>, OwnedSemaphorePermit);

/// Reads chunks and queues them with release times; returns at EOF (dropping `tx`, which tells
/// the writer to finish).
async fn read_side(
    mut from: tokio::net::tcp::OwnedReadHalf,
    tx: mpsc::UnboundedSender<Queued>,
    cfg: DelayConfig,
    seed: u64,
) -> std::io::Result<()> {
    let budget = Arc::new(Semaphore::new(MAX_QUEUED));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let jitter_ns = u64::try_from(cfg.jitter.as_nanos()).unwrap_or(u64::MAX);
    let mut last = Instant::now();
    loop {
        let mut buf = vec![0; CHUNK];
        let n = from.read(&mut buf).await?;
        if n == 0 {
            return Ok(());
        }
        let arrival = Instant::now();
        buf.truncate(n);
        let extra = if jitter_ns == 0 { 0 } else { rng.random_range(0..=jitter_ns) };
        last = last.max(arrival + cfg.delay + Duration::from_nanos(extra));
        // Waits while MAX_QUEUED bytes are in flight; n <= CHUNK fits in u32.
        let Ok(permit) = budget.clone().acquire_many_owned(n as u32).await else { return Ok(()) };
        if tx.send((last, buf, permit)).is_err() {
            // The writer is gone; it reports why.
            return Ok(());
        }
    }
}

/// Writes each chunk at its release time; at the end of the queue passes the half close on.
async fn write_side(
    mut to: tokio::net::tcp::OwnedWriteHalf,
    mut rx: mpsc::UnboundedReceiver<Queued>,
    bytes: &AtomicU64,
) -> std::io::Result<()> {
    while let Some((release, buf, permit)) = rx.recv().await {
        tokio::time::sleep_until(release).await;
        to.write_all(&buf).await?;
        bytes.fetch_add(buf.len() as u64, Ordering::Relaxed);
        drop(permit);
    }
    to.shutdown().await
}
