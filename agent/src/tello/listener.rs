//! The state port (8890), shared by several drones: one socket, one task, each datagram parsed
//! and handed to the drone it came from, told apart by source address (real EDUs on one access
//! point, or virtual Tellos on 127.0.0.x). Nothing from the network can make it panic; what it
//! cannot use is counted.

use super::state::{SiState, TelloState};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::io;
use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;
use tokio::sync::watch;
use tokio::task::JoinHandle;

/// Distinct unknown key names (and unknown source addresses) kept; the rest only counted.
pub const MAX_NAMES: usize = 32;
/// Longest unknown key name kept, bytes (a longer one is cut).
const MAX_NAME_LEN: usize = 32;
/// Receive buffer: larger than [`super::state::MAX_STATE_LEN`] so an oversized datagram is seen
/// as such (a longer one is truncated by the kernel, still oversized).
const BUF_LEN: usize = 2048;
/// Shortest gap between two warnings about rejected datagrams; the others go to debug.
const WARN_EVERY: Duration = Duration::from_secs(10);

/// Which datagrams belong to a drone: all from an IP (a real Tello sends from its own IP), or
/// only those from one address (several virtual drones on one IP).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StateSource {
    /// Any port of this IP.
    Ip(IpAddr),
    /// This IP and port only; takes precedence over [`StateSource::Ip`].
    Addr(SocketAddr),
}

impl From<IpAddr> for StateSource {
    fn from(ip: IpAddr) -> Self {
        StateSource::Ip(ip.to_canonical())
    }
}

impl From<Ipv4Addr> for StateSource {
    fn from(ip: Ipv4Addr) -> Self {
        StateSource::Ip(ip.into())
    }
}

impl From<SocketAddr> for StateSource {
    fn from(a: SocketAddr) -> Self {
        StateSource::Addr(SocketAddr::new(a.ip().to_canonical(), a.port()))
    }
}

impl std::fmt::Display for StateSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StateSource::Ip(ip) => ip.fmt(f),
            StateSource::Addr(a) => a.fmt(f),
        }
    }
}

/// One accepted state datagram of one drone.
#[derive(Debug, Clone, PartialEq)]
pub struct StateSample {
    /// As sent, in the SDK's units.
    pub state: TelloState,
    /// In SI units and W's FLU axes, for the start yaw given at registration.
    pub si: SiState,
    /// 1 for the drone's first accepted datagram, then +1 for each.
    pub seq: u64,
    /// When it was received.
    pub received: Instant,
}

/// Per drone counts.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct SourceStats {
    /// Datagrams parsed and handed on.
    pub accepted: u64,
    /// Datagrams from it that did not parse.
    pub rejected: u64,
}

/// What the listener saw since it was bound.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct ListenerStats {
    /// By registered source (`127.0.0.2`, or `127.0.0.2:40001` for a full address).
    pub sources: BTreeMap<String, SourceStats>,
    /// Rejected datagrams by [`super::state::StateError::reason`] (and `io_error`).
    pub rejections: BTreeMap<&'static str, u64>,
    /// Datagrams from a source nobody registered, dropped unparsed.
    pub unknown_source: u64,
    /// `unknown_source` by address, at most [`MAX_NAMES`] addresses.
    pub unknown_source_addrs: BTreeMap<String, u64>,
    /// Keys the parser did not know, in accepted datagrams, at most [`MAX_NAMES`] names.
    pub unknown_keys: BTreeMap<String, u64>,
    /// Unknown keys beyond the [`MAX_NAMES`] names kept.
    pub unknown_keys_dropped: u64,
}

struct Entry {
    start_yaw: f64,
    tx: watch::Sender<Option<StateSample>>,
    seq: u64,
    stats: SourceStats,
}

#[derive(Default)]
struct Registry {
    drones: HashMap<StateSource, Entry>,
    stats: ListenerStats,
    last_warn: Option<Instant>,
    suppressed: u64,
}

/// Counts `key` in a map that keeps at most [`MAX_NAMES`] keys; false when it was full.
fn count_bounded(map: &mut BTreeMap<String, u64>, key: &str) -> bool {
    if let Some(n) = map.get_mut(key) {
        *n += 1;
    } else if map.len() < MAX_NAMES {
        map.insert(key.to_owned(), 1);
    } else {
        return false;
    }
    true
}

/// `s` cut to at most `max` bytes on a character boundary.
fn cut(s: &str, max: usize) -> &str {
    let mut end = s.len().min(max);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    &s[..end]
}

impl Registry {
    fn source_of(&self, from: SocketAddr) -> Option<StateSource> {
        let from = SocketAddr::new(from.ip().to_canonical(), from.port());
        [StateSource::Addr(from), StateSource::Ip(from.ip())]
            .into_iter()
            .find(|s| self.drones.contains_key(s))
    }

    fn reject(&mut self, reason: &'static str, detail: &dyn std::fmt::Display, from: SocketAddr) {
        *self.stats.rejections.entry(reason).or_default() += 1;
        tracing::debug!(%from, reason, "state datagram rejected: {detail}");
        let now = Instant::now();
        if self.last_warn.is_none_or(|t| now.duration_since(t) >= WARN_EVERY) {
            tracing::warn!(%from, reason, suppressed = self.suppressed, "state datagram rejected: {detail}");
            self.last_warn = Some(now);
            self.suppressed = 0;
        } else {
            self.suppressed += 1;
        }
    }

    fn handle(&mut self, datagram: &[u8], from: SocketAddr, received: Instant) {
        let Some(source) = self.source_of(from) else {
            self.stats.unknown_source += 1;
            count_bounded(&mut self.stats.unknown_source_addrs, &from.to_string());
            tracing::debug!(%from, "state from an unregistered source dropped");
            return;
        };
        let parsed = TelloState::parse(datagram);
        let Some(entry) = self.drones.get_mut(&source) else { return };
        match parsed {
            Err(e) => {
                entry.stats.rejected += 1;
                self.reject(e.reason(), &e, from);
            }
            Ok((state, unknown)) => {
                entry.seq += 1;
                entry.stats.accepted += 1;
                let si = state.to_si(entry.start_yaw);
                entry.tx.send_replace(Some(StateSample { state, si, seq: entry.seq, received }));
                for key in unknown {
                    if !count_bounded(&mut self.stats.unknown_keys, cut(&key, MAX_NAME_LEN)) {
                        self.stats.unknown_keys_dropped += 1;
                    }
                }
            }
        }
    }
}

/// The state socket and its task; dropping it stops the task and closes every receiver.
pub struct StateListener {
    registry: Arc<Mutex<Registry>>,
    local: SocketAddr,
    task: JoinHandle<()>,
}

impl std::fmt::Debug for StateListener {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("StateListener").field("local", &self.local).finish_non_exhaustive()
    }
}

fn lock(r: &Mutex<Registry>) -> std::sync::MutexGuard<'_, Registry> {
    // A panic elsewhere while holding it leaves plain counters: still usable.
    r.lock().unwrap_or_else(|e| e.into_inner())
}

impl StateListener {
    /// Binds `addr` (the SDK's is `0.0.0.0:8890`) and starts the task.
    ///
    /// # Errors
    /// From binding the socket.
    pub async fn bind(addr: SocketAddr) -> io::Result<StateListener> {
        let sock = UdpSocket::bind(addr).await?;
        let local = sock.local_addr()?;
        let registry = Arc::new(Mutex::new(Registry::default()));
        let task = tokio::spawn(listen(sock, registry.clone()));
        Ok(StateListener { registry, local, task })
    }

    /// The bound address (the port, when bound to port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// Hands the state from `source` (an [`IpAddr`], or a [`SocketAddr`] to match the port too)
    /// to the returned receiver, converted with `start_yaw` (rad, the heading the drone started
    /// with in W). Registering a source again sets its start yaw and returns another receiver
    /// of the same channel.
    pub fn register(
        &self,
        source: impl Into<StateSource>,
        start_yaw: f64,
    ) -> watch::Receiver<Option<StateSample>> {
        let source = source.into();
        let mut r = lock(&self.registry);
        let entry = r.drones.entry(source).or_insert_with(|| Entry {
            start_yaw,
            tx: watch::Sender::new(None),
            seq: 0,
            stats: SourceStats::default(),
        });
        entry.start_yaw = start_yaw;
        entry.tx.subscribe()
    }

    /// Stops handing on `source`'s state; its receivers see the channel closed. Whether it was
    /// registered.
    pub fn unregister(&self, source: impl Into<StateSource>) -> bool {
        lock(&self.registry).drones.remove(&source.into()).is_some()
    }

    /// The counts so far.
    pub fn stats(&self) -> ListenerStats {
        let r = lock(&self.registry);
        let mut stats = r.stats.clone();
        stats.sources = r.drones.iter().map(|(s, e)| (s.to_string(), e.stats.clone())).collect();
        stats
    }
}

impl Drop for StateListener {
    fn drop(&mut self) {
        self.task.abort();
    }
}

async fn listen(sock: UdpSocket, registry: Arc<Mutex<Registry>>) {
    let mut buf = vec![0u8; BUF_LEN];
    loop {
        match sock.recv_from(&mut buf).await {
            Ok((n, from)) => lock(&registry).handle(&buf[..n], from, Instant::now()),
            Err(e) => {
                let unknown: SocketAddr = (Ipv4Addr::UNSPECIFIED, 0).into();
                lock(&registry).reject("io_error", &e, unknown);
                // Do not spin on an error that repeats.
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        }
    }
}

#[cfg(test)]
mod tests {}
