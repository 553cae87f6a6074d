//! Virtual Tellos on UDP: one socket per simulated drone, answering the SDK as
//! [`VirtualTello`] says, and sending each drone's state string to its controller. Used by the
//! simulator in a run with `[tello] virtual = true` and by `advswarm virtual-tello`.
//!
//! The datagrams are read by one task per socket and handled once per world step, so a reply
//! takes at most one step (20 ms at 50 Hz); replies and state go out with `try_send_to`, which
//! never waits (a full socket buffer drops the datagram, as UDP may anyway, and is counted).

use super::video_out::{Look, Picture, VideoOut};
use crate::perception::camera_out::shot;
use advswarm_experiment::stats::FleetStats;
use advswarm_sim::{Sensed, World};
use advswarm_tello::virtual_drone::{DroneView, Handled, VirtualTello, VirtualTelloConfig};
use anyhow::Context;
use nalgebra::{UnitQuaternion, Vector3};
use std::net::SocketAddr;
use std::sync::Arc;
use tokio::net::UdpSocket;
use tokio::sync::mpsc;

/// The longest datagram read; a longer one is cut by the kernel and refused.
const MAX_DATAGRAM: usize = 2048;

struct Datagram {
    drone: usize,
    from: SocketAddr,
    bytes: Vec<u8>,
}

/// The virtual Tellos of a world, drone i on `sockets[i]`.
pub struct VirtualFleet {
    sockets: Vec<Arc<UdpSocket>>,
    inbox: mpsc::UnboundedReceiver<Datagram>,
    readers: Vec<tokio::task::JoinHandle<()>>,
    tellos: Vec<VirtualTello>,
    /// Who sent each drone `command` last: replies to manoeuvres and the state go there.
    controllers: Vec<Option<SocketAddr>>,
    state_cadence: Cadence,
    /// Each drone's renderer and H.264 encoder, started by its first frame after `streamon`.
    videos: Vec<Option<VideoOut>>,
    /// Each drone's frame times, at its `setfps`.
    video_cadence: Vec<Cadence>,
    /// Drones whose camera sends nothing after `streamon` (a fault, [`Self::break_camera`]).
    camera_broken: Vec<bool>,
    /// The network namespace each drone's sockets live in (`None`: this process's).
    netns: Vec<Option<String>>,
    /// How the cameras render.
    look: Arc<Look>,
    /// Seeds the frames' sensor noise (with the drone and the frame's index).
    seed: u64,
    /// The counters.
    pub stats: FleetStats,
}

impl VirtualFleet {
    /// Binds one socket per drone at `addresses` (drone i at `addresses[i]`, facing
    /// `start_yaws[i]` at power-on); their cameras render as `look` says, the noise seeded by
    /// `seed`.
    ///
    /// # Errors
    /// An address that cannot be bound (in use, not local).
    pub async fn bind(
        addresses: &[SocketAddr],
        start_yaws: &[f64],
        cfg: &VirtualTelloConfig,
        state_hz: f64,
        look: Look,
        seed: u64,
    ) -> anyhow::Result<Self> {
        Self::bind_in(addresses, &[], start_yaws, cfg, state_hz, look, seed).await
    }

    /// As [`Self::bind`], drone i's sockets (commands, state, video) opened in network
    /// namespace `netns[i]` when it names one: a drone at 192.168.10.1 behind an interface of
    /// its own, as a Tello in direct mode is (the world stays one, in this process).
    ///
    /// # Errors
    /// An address that cannot be bound, a namespace that cannot be entered.
    pub async fn bind_in(
        addresses: &[SocketAddr],
        netns: &[Option<String>],
        start_yaws: &[f64],
        cfg: &VirtualTelloConfig,
        state_hz: f64,
        look: Look,
        seed: u64,
    ) -> anyhow::Result<Self> {
        let (tx, inbox) = mpsc::unbounded_channel();
        let mut sockets = Vec::new();
        let mut readers = Vec::new();
        let mut tellos = Vec::new();
        let netns: Vec<Option<String>> =
            (0..addresses.len()).map(|i| netns.get(i).cloned().flatten()).collect();
        for (i, addr) in addresses.iter().enumerate() {
            let std_socket = bind_std(*addr, netns[i].as_deref())
                .with_context(|| format!("virtual Tello {i}: cannot bind {addr}"))?;
            let socket = Arc::new(
                UdpSocket::from_std(std_socket)
                    .with_context(|| format!("virtual Tello {i}: {addr}"))?,
            );
            let (reader, tx) = (socket.clone(), tx.clone());
            readers.push(tokio::spawn(async move {
                let mut buf = vec![0u8; MAX_DATAGRAM];
                loop {
                    match reader.recv_from(&mut buf).await {
                        Ok((n, from)) => {
                            let d = Datagram { drone: i, from, bytes: buf[..n].to_vec() };
                            if tx.send(d).is_err() {
                                return;
                            }
                        }
                        // ICMP "port unreachable" from an earlier send shows up here on Linux.
                        Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => {}
                        Err(e) => {
                            tracing::warn!("virtual Tello {i}: receive: {e}");
                            tokio::time::sleep(std::time::Duration::from_millis(10)).await;
                        }
                    }
                }
            }));
            let serial = format!("0TQVIRTUAL{i:03}");
            tellos.push(VirtualTello::new(
                cfg.clone(),
                serial,
                start_yaws.get(i).copied().unwrap_or(0.0),
            ));
            sockets.push(socket);
        }
        Ok(Self {
            controllers: vec![None; sockets.len()],
            videos: (0..sockets.len()).map(|_| None).collect(),
            camera_broken: vec![false; sockets.len()],
            netns,
            video_cadence: tellos
                .iter()
                .map(|t| Cadence::new(f64::from(t.video_mode().fps)))
                .collect(),
            look: Arc::new(look),
            seed,
            sockets,
            inbox,
            readers,
            tellos,
            state_cadence: Cadence::new(state_hz),
            stats: FleetStats::default(),
        })
    }

    /// The bound addresses, drone i first.
    pub fn addresses(&self) -> Vec<SocketAddr> {
        self.sockets.iter().filter_map(|s| s.local_addr().ok()).collect()
    }

    /// The virtual drones.
    pub fn tellos(&self) -> &[VirtualTello] {
        &self.tellos
    }

    /// Drone i's battery set to `pct` percent (a fault for preflight tests, or a fleet not
    /// charged alike).
    pub fn set_battery(&mut self, i: usize, pct: f64) {
        if let Some(t) = self.tellos.get_mut(i) {
            t.set_battery(pct);
        }
    }

    /// Drone i's camera broken: it acknowledges `streamon` as ever and sends no video (a
    /// fault for preflight tests: what a dead encoder or a blocked video port looks like).
    pub fn break_camera(&mut self, i: usize) {
        if let Some(b) = self.camera_broken.get_mut(i) {
            *b = true;
        }
    }

    /// Whether every drone is on the ground with its motors off.
    pub fn all_grounded(&self) -> bool {
        self.tellos
            .iter()
            .all(|t| matches!(t.phase(), advswarm_tello::virtual_drone::Phase::Grounded))
    }

    fn send(&mut self, drone: usize, text: &str, to: SocketAddr) {
        match self.sockets[drone].try_send_to(text.as_bytes(), to) {
            Ok(_) => {}
            Err(e) => {
                self.stats.send_errors += 1;
                tracing::debug!("virtual Tello {drone}: send to {to}: {e}");
            }
        }
    }

    /// Handles the datagrams received since the last call, advances every drone's phase to the
    /// world's time, switches motors, and returns the rc each drone flies the next step on.
    pub fn control(&mut self, world: &mut World) -> Vec<[i8; 4]> {
        let now = world.time();
        while let Ok(d) = self.inbox.try_recv() {
            self.stats.datagrams += 1;
            let Some(view) = view(world, d.drone) else { continue };
            let handled = if d.bytes.len() >= MAX_DATAGRAM {
                self.stats.oversized += 1;
                Handled::Reply("error Command too long".into())
            } else {
                self.tellos[d.drone].handle(&d.bytes, now, &view)
            };
            if self.tellos[d.drone].sdk_mode()
                && !matches!(&handled, Handled::Reply(r) if r.starts_with("error Not in SDK"))
            {
                self.controllers[d.drone] = Some(d.from);
            }
            if let Handled::Reply(text) = handled {
                if text.starts_with("error") || text.starts_with("unknown command") {
                    self.stats.refused += 1;
                }
                self.stats.replies += 1;
                self.send(d.drone, &text, d.from);
            }
        }
        let mut rc = Vec::with_capacity(self.tellos.len());
        for i in 0..self.tellos.len() {
            let Some(view) = view(world, i) else {
                rc.push([0; 4]);
                continue;
            };
            let before = self.tellos[i].auto_landings;
            let c = self.tellos[i].control(now, &view);
            self.stats.auto_landings += self.tellos[i].auto_landings - before;
            world.set_motors(i, c.motors);
            if let (Some(reply), Some(to)) = (c.reply, self.controllers[i]) {
                self.stats.replies += 1;
                self.send(i, &reply, to);
            }
            rc.push(c.rc);
        }
        rc
    }

    /// What is due at world time `t`: pass it to [`Self::send_sensed`] for every drone, then
    /// to [`Self::sent`].
    pub fn due(&self, t: f64) -> Due {
        Due {
            state: self.state_cadence.due(t),
            video: self
                .tellos
                .iter()
                .zip(&self.video_cadence)
                .any(|(tello, cadence)| tello.streaming() && cadence.due(t)),
        }
    }

    /// Marks what `due` said of time `t` as sent (a drone's frames are marked as they go).
    pub fn sent(&mut self, t: f64, due: Due) {
        if due.state {
            self.state_cadence.mark(t);
        }
    }

    /// Sends what is due of drone i's sensor reading `s`: its state string (VIO velocity and
    /// attitude) to the controller's state port, its camera frame to the video encoder.
    pub fn send_sensed(&mut self, world: &World, i: usize, s: &Sensed, due: Due) {
        if due.state {
            let [w, x, y, z] = s.attitude;
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
            self.send_state(world, i, Vector3::from(s.velocity), q);
        }
        if due.video {
            self.send_video(world, i);
        }
    }

    /// Sends drone i's state string to its controller's state port (nothing before `command`).
    fn send_state(
        &mut self,
        world: &World,
        i: usize,
        velocity: Vector3<f64>,
        attitude: UnitQuaternion<f64>,
    ) {
        let (Some(tello), Some(Some(controller)), Some(view)) =
            (self.tellos.get(i), self.controllers.get(i), view(world, i))
        else {
            return;
        };
        let to = SocketAddr::new(controller.ip(), tello.ports().0);
        let text = tello.state_string(&view, velocity, attitude);
        self.stats.states += 1;
        self.send(i, &text, to);
    }

    /// Queues drone i's camera frame, as the world is now, for its renderer and encoder if it
    /// is streaming and a frame is due at its frame rate; the frame goes to the controller's
    /// video port.
    fn send_video(&mut self, world: &World, i: usize) {
        let (Some(tello), Some(Some(controller))) = (self.tellos.get(i), self.controllers.get(i))
        else {
            return;
        };
        let t = world.time();
        if !tello.streaming() || !self.video_cadence[i].due(t) || self.camera_broken[i] {
            return;
        }
        let mode = tello.video_mode();
        self.video_cadence[i].period = 1.0 / f64::from(mode.fps.max(1));
        self.video_cadence[i].mark(t);
        let to = SocketAddr::new(controller.ip(), tello.ports().1);
        let Some((view, others)) = shot(world, &self.look.camera, i) else { return };
        if self.videos[i].is_none() {
            let from = self.sockets[i].local_addr().map_or([0, 0, 0, 0].into(), |a| a.ip());
            let started =
                bind_std(SocketAddr::new(from, 0), self.netns[i].as_deref()).and_then(|s| {
                    // The encoder thread sends a picture's datagrams back to back: let it wait
                    // for buffer space rather than drop them.
                    s.set_nonblocking(false)?;
                    Ok(VideoOut::start(s, self.look.clone())?)
                });
            match started {
                Ok(v) => self.videos[i] = Some(v),
                Err(e) => {
                    tracing::warn!("virtual Tello {i}: cannot start its video: {e}");
                    self.stats.send_errors += 1;
                    return;
                }
            }
        }
        if let Some(v) = &self.videos[i] {
            self.stats.video_frames += 1;
            // One noise stream per (run, drone, frame), as the simulator's cameras.
            let noise_seed = self.seed
                ^ (i as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
                ^ self.stats.video_frames.wrapping_mul(0xD1B5_4A32_D192_ED03);
            v.send(Picture {
                to,
                size: (mode.size.0 & !1, mode.size.1 & !1),
                bitrate_mbit_s: mode.bitrate_mbit_s,
                view,
                others,
                noise_seed,
            });
        }
    }

    /// Per drone: video frames encoded, dropped (encoder busy) and datagrams sent.
    pub fn video_stats(&self) -> Vec<Option<advswarm_experiment::stats::VideoOutCounts>> {
        use std::sync::atomic::Ordering::Relaxed;
        self.videos
            .iter()
            .map(|v| {
                v.as_ref().map(|v| advswarm_experiment::stats::VideoOutCounts {
                    frames: v.stats.frames.load(Relaxed),
                    dropped: v.stats.dropped.load(Relaxed),
                    datagrams: v.stats.datagrams.load(Relaxed),
                    errors: v.stats.errors.load(Relaxed),
                })
            })
            .collect()
    }

    /// Sends what is due of every drone from a fresh sensor reading of the world (outside the
    /// simulator's ticks, which pass their own readings to [`Self::send_sensed`]).
    pub fn send_states_sensed(&mut self, world: &mut World) {
        let t = world.time();
        let due = self.due(t);
        if !(due.state || due.video) {
            return;
        }
        for i in 0..self.tellos.len() {
            if let Some(s) = world.sense(i) {
                self.send_sensed(world, i, &s, due);
            }
        }
        self.sent(t, due);
    }
}

/// A non-blocking std UDP socket at `addr`, opened inside namespace `netns` when given.
fn bind_std(addr: SocketAddr, netns: Option<&str>) -> anyhow::Result<std::net::UdpSocket> {
    let bind = move || -> std::io::Result<std::net::UdpSocket> {
        let s = std::net::UdpSocket::bind(addr)?;
        s.set_nonblocking(true)?;
        Ok(s)
    };
    Ok(match netns {
        Some(ns) => advswarm_bus::netns::in_netns(ns, bind)
            .with_context(|| format!("in network namespace {ns}"))??,
        None => bind()?,
    })
}

/// What [`VirtualFleet::due`] found due.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Due {
    /// The state datagrams.
    pub state: bool,
    /// A video frame.
    pub video: bool,
}

/// A fixed rate on the world's clock that keeps its cadence when a step comes a little late.
#[derive(Debug, Clone, Copy)]
struct Cadence {
    period: f64,
    last: f64,
}

impl Cadence {
    fn new(hz: f64) -> Self {
        Self { period: 1.0 / hz, last: f64::NEG_INFINITY }
    }

    fn due(&self, t: f64) -> bool {
        t - self.last >= self.period - 1e-9
    }

    fn mark(&mut self, t: f64) {
        // On the grid while on time; re-anchored after a stall rather than bursting.
        self.last = if t - self.last < 2.0 * self.period { self.last + self.period } else { t };
    }
}

impl Drop for VirtualFleet {
    fn drop(&mut self) {
        for r in &self.readers {
            r.abort();
        }
    }
}

fn view(world: &World, i: usize) -> Option<DroneView> {
    world.state(i).map(|s| DroneView {
        position: s.position,
        velocity: s.velocity,
        yaw: s.yaw,
        tilt: s.tilt,
    })
}
