//! One drone's command channel over UDP (tokio): one acknowledged command in flight, its reply
//! matched to it, a timeout per command class, retries only where resending is harmless, typed
//! errors, and a rate-limited `rc` that never blocks its caller.
//!
//! Tasks. [`Tello::connect`] spawns two tasks on one socket: the command task (the only reader of
//! the socket; it sends queued commands one at a time and sends the keepalive) and the rc task
//! (it sends `rc`, which gets no reply and so cannot disturb the matching). Both stop when the
//! last [`Tello`] handle is dropped.
//!
//! Matching. The SDK has no sequence numbers, so a reply is taken for the command in flight only
//! if it comes from the drone's address and fits the command's [`Answer`] kind. Before each
//! command, whatever is already waiting on the socket (a reply that came after its command timed
//! out, or an answer to [`Tello::land_now`]) is drained and counted, never taken for the new one.
//! What cannot be told apart: a late reply of the right kind that arrives *after* the next
//! command went out. Retries of one command accept the reply to any of its attempts.
//!
//! Keepalive. A Tello lands by itself 15 s after its last command. When nothing was sent or
//! received for [`DriverConfig::keepalive`], the command task sends `command` through the
//! ordinary acknowledged queue: it never overlaps a manoeuvre in flight (whose wait counts as
//! activity), its `ok` is matched like any reply, and it changes nothing on the drone, whereas an
//! `rc 0 0 0 0` would stop a drift the caller may want. While an rc is active its datagrams are
//! the keepalive.

use super::command::{Answer, Command, CommandError, Query, Reply};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, UdpSocket as StdSocket};
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use thiserror::Error;
use tokio::net::UdpSocket;
use tokio::sync::{mpsc, oneshot, watch};

/// Datagrams sent by [`Tello::land_now`] and [`Tello::emergency_now`]: UDP may drop one.
const URGENT_REPEATS: usize = 3;
/// Receive buffer: larger than any reply ([`super::command::MAX_REPLY_LEN`]) so that an
/// oversized datagram is seen as such.
const BUF_LEN: usize = 2048;
/// Commands waiting for the command task; a caller beyond that waits to enqueue.
const QUEUE: usize = 64;

/// How to reach one drone and how patient to be with it.
#[derive(Debug, Clone, PartialEq)]
pub struct DriverConfig {
    /// The drone's command port, e.g. `192.168.10.1:8889`.
    pub drone: SocketAddr,
    /// The local command socket (default `0.0.0.0:0`, `[::]:0` for an IPv6 drone).
    pub bind: SocketAddr,
    /// The network interface the command socket is bound to (direct mode: the Wi-Fi adapter
    /// of this drone's own network); `None`: whichever the routes say.
    pub interface: Option<String>,
    /// Wait for the reply to a quick command (default 1 s).
    pub reply_timeout: Duration,
    /// Wait for the reply to a manoeuvre ([`Command::is_manoeuvre`]: takeoff, land, moves;
    /// default 20 s): a Tello answers once it is over.
    pub manoeuvre_timeout: Duration,
    /// Resends after a timeout, only for [`Command::idempotent`] commands (default 3).
    pub retries: u32,
    /// Shortest gap between two `rc` datagrams, and their resend period (default 50 ms, at
    /// least 1 ms).
    pub rc_interval: Duration,
    /// Idle time after which `command` is sent so that the drone does not land by itself
    /// (default 5 s; zero turns it off).
    pub keepalive: Duration,
}

impl DriverConfig {
    /// The defaults for a drone at `drone`.
    pub fn new(drone: SocketAddr) -> DriverConfig {
        let any: IpAddr = if drone.is_ipv6() {
            Ipv6Addr::UNSPECIFIED.into()
        } else {
            Ipv4Addr::UNSPECIFIED.into()
        };
        DriverConfig {
            drone,
            bind: SocketAddr::new(any, 0),
            interface: None,
            reply_timeout: Duration::from_secs(1),
            manoeuvre_timeout: Duration::from_secs(20),
            retries: 3,
            rc_interval: Duration::from_millis(50),
            keepalive: Duration::from_secs(5),
        }
    }

    fn timeout_for(&self, cmd: &Command) -> Duration {
        if cmd.is_manoeuvre() { self.manoeuvre_timeout } else { self.reply_timeout }
    }
}

/// Why a command did not get its `ok` or value.
#[derive(Debug, Error)]
pub enum TelloError {
    /// No fitting reply from the drone in time, after every attempt.
    #[error("tello {drone}: no reply to {command:?} within {} s{}", secs(after), tries(attempts))]
    Timeout {
        /// The drone.
        drone: SocketAddr,
        /// The command's text (passwords masked).
        command: String,
        /// The wait for each attempt.
        after: Duration,
        /// How many times it was sent.
        attempts: u32,
    },
    /// The drone answered `error …`.
    #[error("tello {drone}: {command:?} refused: {}", reason_or_none(reason))]
    Refused {
        /// The drone.
        drone: SocketAddr,
        /// The command's text (passwords masked).
        command: String,
        /// What followed `error` (may be empty).
        reason: String,
    },
    /// [`Tello::connect`] got no `ok` to `command`.
    #[error("tello {drone}: not connected: {reason}")]
    NotConnected {
        /// The drone.
        drone: SocketAddr,
        /// Why.
        reason: String,
    },
    /// The command is out of the SDK's ranges; nothing was sent.
    #[error("invalid tello command: {0}")]
    Invalid(#[from] CommandError),
    /// The socket failed.
    #[error("tello socket: {0}")]
    Io(#[from] io::Error),
    /// The driver's command task stopped (its runtime is shutting down).
    #[error("tello driver stopped")]
    Closed,
}

fn secs(d: &Duration) -> f64 {
    d.as_secs_f64()
}

fn tries(n: &u32) -> String {
    if *n > 1 { format!(" ({n} attempts)") } else { String::new() }
}

fn reason_or_none(r: &str) -> &str {
    if r.is_empty() { "no reason given" } else { r }
}

/// The text of a command for errors and logs: `wifi`/`ap` passwords masked.
fn shown(cmd: &Command) -> String {
    match cmd {
        Command::Wifi(ssid, _) | Command::Ap(ssid, _) => format!("{} {ssid} ***", cmd.word()),
        _ => cmd.to_string(),
    }
}

/// What the driver saw, since [`Tello::connect`].
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct DriverStats {
    /// Command datagrams sent (every attempt, keepalives included; not rc, not urgent).
    pub sent: u64,
    /// Commands answered `ok` or with a value.
    pub acked: u64,
    /// Commands answered `error …`.
    pub refused: u64,
    /// Commands that got no fitting reply after all their attempts.
    pub timeouts: u64,
    /// Resends after a timeout.
    pub retries: u64,
    /// Replies found waiting before a command was sent (after a timeout, or to `land_now`).
    pub late_reply: u64,
    /// Replies of the wrong kind while waiting (`ok` to `battery?`), ignored.
    pub mismatched_reply: u64,
    /// Datagrams from another address than the drone's, ignored.
    pub wrong_source: u64,
    /// Datagrams that are no reply at all, ignored; by [`Reply::parse`]'s reason in
    /// `garbage_reasons`.
    pub garbage: u64,
    /// `garbage` by reason (`not_utf8`, `oversized`, …).
    pub garbage_reasons: BTreeMap<&'static str, u64>,
    /// `rc` datagrams sent.
    pub rc_sent: u64,
    /// rc values replaced by a newer one before they were sent.
    pub rc_coalesced: u64,
    /// Keepalive `command`s sent.
    pub keepalives: u64,
    /// Commands whose caller stopped waiting (not sent if still queued).
    pub cancelled: u64,
    /// `land_now`/`emergency_now` datagrams sent.
    pub urgent_sent: u64,
}

/// What the handles and the tasks share. Holds no channel end, so the tasks keeping it alive do
/// not keep themselves running.
struct Shared {
    drone: SocketAddr,
    sock: UdpSocket,
    /// A clone of `sock` (same file, non-blocking): synchronous sends and the drain.
    raw: StdSocket,
    /// Touched only for counting, never held across an await.
    stats: Mutex<DriverStats>,
    epoch: Instant,
    /// Milliseconds after `epoch` of the last datagram sent or reply received.
    activity_ms: AtomicU64,
}

impl Shared {
    fn count(&self, f: impl FnOnce(&mut DriverStats)) {
        f(&mut self.stats.lock().unwrap_or_else(|e| e.into_inner()));
    }

    fn touch(&self) {
        let ms = u64::try_from(self.epoch.elapsed().as_millis()).unwrap_or(u64::MAX);
        self.activity_ms.store(ms, Relaxed);
    }

    fn last_activity(&self) -> Instant {
        self.epoch + Duration::from_millis(self.activity_ms.load(Relaxed))
    }

    /// A reply from the drone, or `None` (counted) for anything else.
    fn classify(&self, datagram: &[u8], from: SocketAddr) -> Option<Reply> {
        if from.ip().to_canonical() != self.drone.ip().to_canonical()
            || from.port() != self.drone.port()
        {
            self.count(|s| s.wrong_source += 1);
            tracing::debug!(drone = %self.drone, %from, "datagram from another address ignored");
            return None;
        }
        match Reply::parse(datagram) {
            Ok(reply) => Some(reply),
            Err(reason) => {
                self.count(|s| {
                    s.garbage += 1;
                    *s.garbage_reasons.entry(reason).or_default() += 1;
                });
                tracing::debug!(drone = %self.drone, reason, len = datagram.len(), "garbage reply");
                None
            }
        }
    }

    /// Takes everything already waiting on the socket, so it is never taken for the next reply.
    fn drain(&self, buf: &mut [u8]) {
        // Bounded: a flood must not keep the next command from going out.
        for _ in 0..1024 {
            match self.raw.recv_from(buf) {
                Ok((n, from)) => {
                    if let Some(reply) = self.classify(&buf[..n], from) {
                        self.count(|s| s.late_reply += 1);
                        tracing::debug!(drone = %self.drone, %reply, "late reply dropped");
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::WouldBlock => return,
                Err(e) => {
                    tracing::debug!(drone = %self.drone, error = %e, "drain");
                    return;
                }
            }
        }
    }

    fn send_urgent(&self, cmd: &Command) {
        let text = cmd.to_string();
        for _ in 0..URGENT_REPEATS {
            match self.raw.send_to(text.as_bytes(), self.drone) {
                // try_lock: a panic hook must not wait, even for a counter.
                Ok(_) => {
                    if let Ok(mut s) = self.stats.try_lock() {
                        s.urgent_sent += 1;
                    }
                }
                Err(e) => tracing::warn!(drone = %self.drone, error = %e, "{text} not sent"),
            }
        }
        self.touch();
    }
}

/// The rc the rc task sends. `generation` counts [`Tello::set_rc`] calls.
#[derive(Debug, Clone, Copy, Default)]
struct RcState {
    value: [i8; 4],
    active: bool,
    /// Stopped by land/emergency: no closing `rc 0 0 0 0` after them.
    quiet: bool,
    generation: u64,
}

struct Request {
    cmd: Command,
    done: oneshot::Sender<Result<Reply, TelloError>>,
}

struct Inner {
    shared: Arc<Shared>,
    cfg: DriverConfig,
    requests: mpsc::Sender<Request>,
    rc: watch::Sender<RcState>,
}

/// A handle on one drone's command channel; clones share the channel (one command in flight).
#[derive(Clone)]
pub struct Tello(Arc<Inner>);

impl std::fmt::Debug for Tello {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Tello").field("drone", &self.0.cfg.drone).finish_non_exhaustive()
    }
}

impl Tello {
    /// Binds the command socket, starts the tasks and sends `command` (with retries).
    ///
    /// # Errors
    /// [`TelloError::NotConnected`] when the drone never answers `ok`, [`TelloError::Io`] when
    /// the socket cannot be bound.
    pub async fn connect(cfg: DriverConfig) -> Result<Tello, TelloError> {
        let raw = super::socket::bind_udp(cfg.bind, cfg.interface.as_deref())?;
        let sock = UdpSocket::from_std(raw.try_clone()?)?;
        let shared = Arc::new(Shared {
            drone: cfg.drone,
            sock,
            raw,
            stats: Mutex::default(),
            epoch: Instant::now(),
            activity_ms: AtomicU64::new(0),
        });
        let (requests, queue) = mpsc::channel(QUEUE);
        let (rc, rc_rx) = watch::channel(RcState::default());
        tokio::spawn(command_task(shared.clone(), cfg.clone(), queue));
        tokio::spawn(rc_task(shared.clone(), cfg.rc_interval, rc_rx));
        let tello = Tello(Arc::new(Inner { shared, cfg, requests, rc }));
        let drone = tello.0.cfg.drone;
        match tello.send(Command::Sdk).await {
            Ok(_) => Ok(tello),
            Err(TelloError::Timeout { after, attempts, .. }) => Err(TelloError::NotConnected {
                drone,
                reason: format!(
                    "no reply to \"command\" within {} s{}",
                    secs(&after),
                    tries(&attempts)
                ),
            }),
            Err(TelloError::Refused { reason, .. }) => Err(TelloError::NotConnected {
                drone,
                reason: format!("\"command\" refused: {}", reason_or_none(&reason)),
            }),
            Err(e) => Err(e),
        }
    }

    /// Sends one command and waits for its reply: `Ok(Reply::Ok)` or `Ok(Reply::Value)`.
    /// Commands from all clones queue in order; dropping the future before the command left the
    /// queue means it is never sent. A command without reply (`rc`) is sent once and returns
    /// `Ok(Reply::Ok)` as soon as it is out; [`Tello::set_rc`] is the way to fly with rc.
    ///
    /// # Errors
    /// [`TelloError::Invalid`] (nothing sent), [`TelloError::Refused`] for `error …`,
    /// [`TelloError::Timeout`], [`TelloError::Io`], [`TelloError::Closed`].
    pub async fn send(&self, cmd: Command) -> Result<Reply, TelloError> {
        cmd.validate()?;
        let (done, reply) = oneshot::channel();
        self.0.requests.send(Request { cmd, done }).await.map_err(|_| TelloError::Closed)?;
        reply.await.map_err(|_| TelloError::Closed)?
    }

    /// Sends a read command and returns its value.
    ///
    /// # Errors
    /// As [`Tello::send`].
    pub async fn query(&self, q: Query) -> Result<String, TelloError> {
        Ok(match self.send(Command::Read(q)).await? {
            Reply::Value(v) => v,
            other => other.to_string(),
        })
    }

    /// Stops the rc (without a closing `rc 0 0 0 0`) and sends `land`, acknowledged.
    ///
    /// # Errors
    /// As [`Tello::send`].
    pub async fn land(&self) -> Result<(), TelloError> {
        self.stop_rc_quietly();
        self.send(Command::Land).await.map(drop)
    }

    /// Sends `land` now, synchronously (a panic hook, a `Drop`), a few times since UDP may drop
    /// one; bypasses the queue and stops the rc. The replies are drained before the next command.
    pub fn land_now(&self) {
        self.stop_rc_quietly();
        self.0.shared.send_urgent(&Command::Land);
    }

    /// Sends `emergency` (motors off at once) now, synchronously, like [`Tello::land_now`].
    pub fn emergency_now(&self) {
        self.stop_rc_quietly();
        self.0.shared.send_urgent(&Command::Emergency);
    }

    /// Sets the rc (roll, pitch, throttle, yaw; percent, clamped to ±100) and makes it active:
    /// the rc task sends the newest value at most once per [`DriverConfig::rc_interval`], and
    /// resends it every interval while active. Never blocks: values set faster than that are
    /// replaced (counted as `rc_coalesced`).
    pub fn set_rc(&self, rc: [i8; 4]) {
        let value = rc.map(|c| c.clamp(-100, 100));
        self.0.rc.send_modify(|s| {
            s.value = value;
            s.active = true;
            s.quiet = false;
            s.generation += 1;
        });
    }

    /// Stops sending rc; sends one `rc 0 0 0 0` (hover) if one was active.
    pub fn clear_rc(&self) {
        self.0.rc.send_if_modified(|s| std::mem::replace(&mut s.active, false));
    }

    fn stop_rc_quietly(&self) {
        self.0.rc.send_modify(|s| {
            s.active = false;
            s.quiet = true;
        });
    }

    /// The counters so far.
    pub fn stats(&self) -> DriverStats {
        self.0.shared.stats.lock().unwrap_or_else(|e| e.into_inner()).clone()
    }

    /// The drone's address.
    pub fn drone(&self) -> SocketAddr {
        self.0.cfg.drone
    }

    /// The local command socket's address.
    ///
    /// # Errors
    /// From the socket.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.0.shared.sock.local_addr()
    }

    /// The configuration it was connected with.
    pub fn config(&self) -> &DriverConfig {
        &self.0.cfg
    }
}

/// Sends queued commands one at a time, and the keepalive when idle; ends with the last handle.
async fn command_task(shared: Arc<Shared>, cfg: DriverConfig, mut queue: mpsc::Receiver<Request>) {
    let mut buf = vec![0u8; BUF_LEN];
    loop {
        let idle = async {
            if cfg.keepalive.is_zero() {
                std::future::pending::<()>().await;
            }
            let due = shared.last_activity() + cfg.keepalive;
            tokio::time::sleep_until(due.into()).await;
        };
        let request = tokio::select! {
            biased;
            r = queue.recv() => r,
            () = idle => {
                // The rc task may have sent meanwhile: only an idle link needs it.
                if shared.last_activity() + cfg.keepalive <= Instant::now() {
                    shared.count(|s| s.keepalives += 1);
                    if let Err(e) = exchange(&shared, &cfg, &Command::Sdk, 1, None, &mut buf).await {
                        tracing::warn!("keepalive: {e}");
                    }
                }
                continue;
            }
        };
        let Some(Request { cmd, mut done }) = request else { break };
        if done.is_closed() {
            shared.count(|s| s.cancelled += 1);
            continue;
        }
        let attempts = if cmd.idempotent() { cfg.retries.saturating_add(1) } else { 1 };
        let result = exchange(&shared, &cfg, &cmd, attempts, Some(&mut done), &mut buf).await;
        // The caller may have given up meanwhile; nothing to do then.
        let _ = done.send(result);
    }
    tracing::debug!(drone = %shared.drone, "command task stopped");
}

/// One command: drain, send, wait for a fitting reply, resend up to `attempts` times.
async fn exchange(
    shared: &Shared,
    cfg: &DriverConfig,
    cmd: &Command,
    attempts: u32,
    mut done: Option<&mut oneshot::Sender<Result<Reply, TelloError>>>,
    buf: &mut [u8],
) -> Result<Reply, TelloError> {
    shared.drain(buf);
    let text = cmd.to_string();
    let answer = cmd.answer();
    let after = cfg.timeout_for(cmd);
    for attempt in 0..attempts.max(1) {
        if attempt > 0 {
            shared.count(|s| s.retries += 1);
            tracing::debug!(drone = %shared.drone, command = %shown(cmd), attempt, "resending");
        }
        shared.sock.send_to(text.as_bytes(), shared.drone).await?;
        shared.touch();
        if answer == Answer::None {
            shared.count(|s| s.rc_sent += 1);
            return Ok(Reply::Ok);
        }
        shared.count(|s| s.sent += 1);
        let deadline = tokio::time::Instant::now() + after;
        loop {
            let caller_gone = async {
                match done.as_mut() {
                    Some(d) => d.closed().await,
                    None => std::future::pending().await,
                }
            };
            let received = tokio::select! {
                r = tokio::time::timeout_at(deadline, shared.sock.recv_from(buf)) => r,
                () = caller_gone => {
                    // Its reply, if any, is drained before the next command.
                    shared.count(|s| s.cancelled += 1);
                    return Err(TelloError::Closed);
                }
            };
            let (n, from) = match received {
                Err(_elapsed) => break,
                Ok(Ok(got)) => got,
                Ok(Err(e)) => {
                    // E.g. an ICMP error surfacing on some platforms; do not spin on it.
                    tracing::debug!(drone = %shared.drone, error = %e, "recv");
                    tokio::time::sleep(Duration::from_millis(10)).await;
                    continue;
                }
            };
            let Some(reply) = shared.classify(&buf[..n], from) else { continue };
            if !reply.fits(answer) {
                shared.count(|s| s.mismatched_reply += 1);
                tracing::debug!(drone = %shared.drone, command = %shown(cmd), %reply, "reply of the wrong kind ignored");
                continue;
            }
            shared.touch();
            return match reply {
                Reply::Error(reason) => {
                    shared.count(|s| s.refused += 1);
                    Err(TelloError::Refused { drone: shared.drone, command: shown(cmd), reason })
                }
                reply => {
                    shared.count(|s| s.acked += 1);
                    Ok(reply)
                }
            };
        }
    }
    shared.count(|s| s.timeouts += 1);
    Err(TelloError::Timeout { drone: shared.drone, command: shown(cmd), after, attempts })
}

/// Sends the newest active rc at most once per `interval` and resends it every `interval`;
/// sends `rc 0 0 0 0` when an active rc is cleared or the last handle is dropped.
async fn rc_task(shared: Arc<Shared>, interval: Duration, mut rx: watch::Receiver<RcState>) {
    // A zero interval would make the resend loop spin.
    let interval = interval.max(Duration::from_millis(1));
    let mut last_send: Option<tokio::time::Instant> = None;
    let mut sent_generation = 0u64;
    let mut was_active = false;
    let mut failing = false;
    loop {
        let state = *rx.borrow_and_update();
        if !state.active {
            if was_active && !state.quiet {
                send_rc(&shared, [0; 4], &mut failing).await;
            }
            was_active = false;
            if rx.changed().await.is_err() {
                return;
            }
            continue;
        }
        if let Some(t) = last_send {
            tokio::time::sleep_until(t + interval).await;
        }
        // The newest value after the gap: those set meanwhile are coalesced.
        let state = *rx.borrow_and_update();
        if !state.active {
            continue;
        }
        if state.generation > sent_generation {
            let skipped = state.generation - sent_generation - 1;
            shared.count(|s| s.rc_coalesced += skipped);
            sent_generation = state.generation;
        }
        send_rc(&shared, state.value, &mut failing).await;
        was_active = true;
        let now = tokio::time::Instant::now();
        last_send = Some(now);
        tokio::select! {
            r = rx.changed() => if r.is_err() { break },
            () = tokio::time::sleep_until(now + interval) => {}
        }
    }
    // The last handle is gone while an rc was active: leave the drone hovering.
    if was_active {
        send_rc(&shared, [0; 4], &mut failing).await;
    }
}

/// Sends one rc datagram; warns once per run of failures, since a dead link would otherwise
/// log at the rc rate.
async fn send_rc(shared: &Shared, value: [i8; 4], failing: &mut bool) {
    let text = Command::Rc(value).to_string();
    match shared.sock.send_to(text.as_bytes(), shared.drone).await {
        Ok(_) => {
            shared.count(|s| s.rc_sent += 1);
            shared.touch();
            *failing = false;
        }
        Err(e) if !std::mem::replace(failing, true) => {
            tracing::warn!(drone = %shared.drone, error = %e, "rc not sent (further failures at debug)");
        }
        Err(e) => tracing::debug!(drone = %shared.drone, error = %e, "rc not sent"),
    }
}

#[cfg(test)]
#[path = "driver_tests.rs"]
mod tests;
