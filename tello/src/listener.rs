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
        let now = Instant::now();
        if self.last_warn.is_none_or(|t| now.duration_since(t) >= WARN_EVERY) {
            let suppressed = std::mem::take(&mut self.suppressed);
            tracing::warn!(%from, reason, suppressed, "state datagram rejected: {detail}");
            self.last_warn = Some(now);
        } else {
            self.suppressed += 1;
            tracing::debug!(%from, reason, "state datagram rejected: {detail}");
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
        Self::bind_on(addr, None).await
    }

    /// As [`Self::bind`], on network interface `interface` only when given (direct mode:
    /// [`super::socket::bind_udp`]).
    ///
    /// # Errors
    /// From binding the socket.
    pub async fn bind_on(addr: SocketAddr, interface: Option<&str>) -> io::Result<StateListener> {
        let sock = UdpSocket::from_std(super::socket::bind_udp(addr, interface)?)?;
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
mod tests {
    use super::*;
    use tokio::time::timeout;

    const REFERENCE: &str = "mid:-1;x:-100;y:-100;z:-100;mpry:0,0,0;pitch:0;roll:1;yaw:28;vgx:5;vgy:0;vgz:0;templ:69;temph:72;tof:6553;h:80;bat:83;baro:-64.11;time:41;agx:-5.00;agy:-26.00;agz:-1010.00\r\n";
    const WAIT: Duration = Duration::from_secs(3);

    async fn listener() -> StateListener {
        StateListener::bind("127.0.0.1:0".parse().expect("addr")).await.expect("bind")
    }

    async fn drone(ip: &str) -> UdpSocket {
        UdpSocket::bind(format!("{ip}:0")).await.expect("bind on 127/8")
    }

    async fn next(rx: &mut watch::Receiver<Option<StateSample>>) -> StateSample {
        timeout(WAIT, rx.changed()).await.expect("a sample in time").expect("open");
        rx.borrow_and_update().clone().expect("a sample")
    }

    /// Waits until the listener's counts satisfy `done`.
    async fn until(l: &StateListener, done: impl Fn(&ListenerStats) -> bool) -> ListenerStats {
        let start = Instant::now();
        loop {
            let s = l.stats();
            if done(&s) {
                return s;
            }
            assert!(start.elapsed() < WAIT, "{s:?}");
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }

    #[tokio::test]
    async fn two_drones_on_one_port_are_told_apart() {
        let l = listener().await;
        let (a, b) = (drone("127.0.0.1").await, drone("127.0.0.2").await);
        let mut rx_a = l.register(Ipv4Addr::new(127, 0, 0, 1), 0.0);
        let mut rx_b = l.register(IpAddr::from([127, 0, 0, 2]), 1.0);
        let to = l.local_addr();
        a.send_to(REFERENCE.as_bytes(), to).await.expect("send a");
        b.send_to(REFERENCE.replace("bat:83", "bat:50").as_bytes(), to).await.expect("send b");
        let (sa, sb) = (next(&mut rx_a).await, next(&mut rx_b).await);
        assert_eq!((sa.state.bat, sa.seq), (83.0, 1));
        assert_eq!((sb.state.bat, sb.seq), (50.0, 1));
        // Each converted with its own start yaw: ψ = ψ₀ − 28°.
        let yaw = |s: &StateSample| s.si.attitude.euler_angles().2;
        assert!((yaw(&sa) + 28f64.to_radians()).abs() < 1e-9);
        assert!((yaw(&sb) - (1.0 - 28f64.to_radians())).abs() < 1e-9);
        a.send_to(REFERENCE.as_bytes(), to).await.expect("send a again");
        assert_eq!(next(&mut rx_a).await.seq, 2);
        let s = l.stats();
        assert_eq!(s.sources["127.0.0.1"], SourceStats { accepted: 2, rejected: 0 });
        assert_eq!(s.sources["127.0.0.2"].accepted, 1);
    }

    #[tokio::test]
    async fn bad_datagrams_and_strangers_are_counted() {
        let l = listener().await;
        let d = drone("127.0.0.2").await;
        let mut rx = l.register(IpAddr::from([127, 0, 0, 2]), 0.0);
        let to = l.local_addr();
        let cut = &REFERENCE.as_bytes()[..REFERENCE.len() / 2];
        for bad in [&b"\xff\xfe\x00"[..], cut, &[b'a'; 1500], &[b'x'; 9000], b"hello"] {
            d.send_to(bad, to).await.expect("send");
        }
        let stranger = drone("127.0.0.3").await;
        stranger.send_to(REFERENCE.as_bytes(), to).await.expect("send");
        let extra = REFERENCE.replace("\r\n", ";wind:3;fw:2\r\n");
        d.send_to(extra.as_bytes(), to).await.expect("send");
        assert_eq!(next(&mut rx).await.seq, 1, "unknown keys do not reject a datagram");
        let s = until(&l, |s| s.unknown_source == 1).await;
        let reasons: Vec<_> = s.rejections.iter().map(|(k, v)| (*k, *v)).collect();
        assert_eq!(
            reasons,
            [("malformed", 1), ("not_text", 1), ("oversized", 2), ("truncated", 1)]
        );
        assert_eq!(s.sources["127.0.0.2"], SourceStats { accepted: 1, rejected: 5 });
        assert_eq!(s.unknown_source_addrs.len(), 1);
        assert_eq!(s.unknown_keys.get("wind"), Some(&1));
        assert_eq!(s.unknown_keys.get("fw"), Some(&1));
    }

    #[tokio::test]
    async fn a_full_address_matches_its_port_only_and_names_are_bounded() {
        let l = listener().await;
        let (d1, d2) = (drone("127.0.0.4").await, drone("127.0.0.4").await);
        let mut rx = l.register(d1.local_addr().expect("addr"), 0.0);
        let to = l.local_addr();
        d2.send_to(REFERENCE.as_bytes(), to).await.expect("same ip, other port");
        let many: String = (0..40).map(|i| format!("k{i}:1;")).collect();
        d1.send_to(format!("{many}{REFERENCE}").as_bytes(), to).await.expect("send");
        assert_eq!(next(&mut rx).await.seq, 1);
        let s = until(&l, |s| s.unknown_source == 1).await;
        assert_eq!((s.unknown_keys.len(), s.unknown_keys_dropped), (MAX_NAMES, 8));
        assert!(l.unregister(d1.local_addr().expect("addr")));
        assert!(timeout(WAIT, rx.changed()).await.expect("closed in time").is_err());
    }

    #[tokio::test]
    async fn dropping_the_listener_closes_the_receivers() {
        let l = listener().await;
        let mut rx = l.register(IpAddr::from([127, 0, 0, 5]), 0.0);
        drop(l);
        assert!(timeout(WAIT, rx.changed()).await.expect("closed in time").is_err());
    }

    #[test]
    fn names_are_cut_on_char_boundaries() {
        assert_eq!(cut("héllo", 2), "h");
        assert_eq!(cut("abc", 32), "abc");
        let src: StateSource = "127.0.0.9:8890".parse::<SocketAddr>().expect("addr").into();
        assert_eq!(src.to_string(), "127.0.0.9:8890");
    }
}
