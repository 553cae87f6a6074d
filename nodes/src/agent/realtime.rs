//! The realtime schedule: each detections message runs a tick at once with the latest VIO and
//! the neighbours' latest states; a neighbour state older than `agent.neighbour_timeout_s` is a
//! broken link (a_ij = 0) and counted. A VIO tick whose detections do not come within
//! `agent.detections_grace_s` runs without boxes (a missed measurement), so that a robot whose
//! detector or attacker went silent keeps estimating on VIO alone — unless the drive paces the
//! odometry itself (a Tello's state strings), when VIO is only the latest odometry. A process
//! that stood still (its heartbeat overslept by [`STOOD_STILL`](super::heartbeat::STOOD_STILL))
//! refuses the backlog it wakes to and goes on at the clock's tick.

use super::drive::Drive;
use super::heartbeat::Heartbeat;
use super::inputs::REALTIME_AHEAD;
use super::{Agent, Pacing};
use advswarm_experiment::stats::{DropReason, StoodStill};
use advswarm_protocol::{Detections, Vio};
use std::time::{Duration, Instant};

/// What the realtime schedule holds between inputs.
#[derive(Debug)]
pub(super) struct Realtime {
    /// Ticks below this are done.
    pub next: u64,
    latest_vio: Option<Vio>,
    /// When the newest VIO arrived, while its tick still waits for its detections.
    vio_arrived: Option<Instant>,
    grace: Duration,
    /// Ticks run on VIO alone because the detections did not come in time.
    pub boxless_ticks: u64,
    /// Neighbour state latency, publish to receipt, µs.
    pub latency_us: Vec<f64>,
    /// The stamp of the last tick run: the filter's time may not go backwards.
    last_stamp: Option<u64>,
    /// Each time the process stood still, for the stats.
    pub stood_still: Vec<StoodStill>,
}

impl Realtime {
    /// A fresh schedule whose boxless ticks wait `grace` for their detections.
    pub fn new(grace: Duration) -> Self {
        Self {
            next: 0,
            latest_vio: None,
            vio_arrived: None,
            grace,
            boxless_ticks: 0,
            latency_us: Vec::new(),
            last_stamp: None,
            stood_still: Vec::new(),
        }
    }

    /// Records a neighbour state's latency from its publish stamp (same host's clock).
    pub fn observe_latency(&mut self, stamp_ns: u64) {
        let now = advswarm_bus::process::unix_ns();
        if stamp_ns <= now && self.latency_us.len() < 1_000_000 {
            self.latency_us.push((now - stamp_ns) as f64 * 1e-3);
        }
    }
}

impl<D: Drive> Agent<D> {
    fn realtime_mut(&mut self) -> &mut Realtime {
        match &mut self.schedule {
            Pacing::Realtime(r) => r,
            Pacing::Lockstep(_) => {
                unreachable!("realtime input handled under the lockstep schedule")
            }
        }
    }

    /// If the process stood still since the last input (the heartbeat says so), the inputs
    /// queued meanwhile are refused (they would fly the robot on a world of seconds ago, in a
    /// burst of stale commands), and the schedule goes on at the tick the clock has reached, as
    /// this host's clock extrapolates it.
    pub(super) fn after_standstill(&mut self) {
        let Some(overslept) = self.heartbeat.as_ref().and_then(Heartbeat::stood_still) else {
            return;
        };
        let Some(expected) = self.inputs.clock.expected(Instant::now()) else { return };
        let resume = expected.saturating_sub(REALTIME_AHEAD);
        let me = self.me.clone();
        let r = self.realtime_mut();
        let at_tick = r.next;
        if resume <= at_tick {
            return;
        }
        r.next = resume;
        r.vio_arrived = None; // the pending tick is one of the backlog
        r.stood_still.push(StoodStill {
            at_tick,
            for_s: overslept.as_secs_f64(),
            resumed_at_tick: resume,
        });
        self.inputs.backlog_below = self.inputs.backlog_below.max(resume);
        tracing::warn!(
            "{me}: stood still for {:.1} s at tick {at_tick}: the inputs queued meanwhile are \
             refused, going on at tick {resume}",
            overslept.as_secs_f64()
        );
    }

    /// One frame's detections: its tick runs now.
    pub(super) async fn realtime_detections(
        &mut self,
        d: Detections,
        key: &str,
    ) -> anyhow::Result<()> {
        let r = self.realtime_mut();
        if d.header.tick < r.next {
            self.inputs.drops.count(DropReason::Late, key);
            return Ok(());
        }
        if r.latest_vio.as_ref().is_some_and(|v| v.header.tick == d.header.tick) {
            r.vio_arrived = None; // this tick's VIO is served
        }
        self.run_realtime_tick(d).await
    }

    /// One VIO sample: the latest odometry, and (unless the drive paces it) a tick of its own
    /// if its detections never come.
    pub(super) async fn realtime_vio(&mut self, v: Vio, key: &str) -> anyhow::Result<()> {
        let paced = self.drive.paces_odometry();
        let r = self.realtime_mut();
        if r.latest_vio.as_ref().is_some_and(|l| l.header.tick > v.header.tick) {
            self.inputs.drops.count(DropReason::Late, key);
        } else if paced {
            r.latest_vio = Some(v);
        } else {
            // A previous VIO tick still waiting for its detections runs now, boxless.
            self.run_overdue_tick_now().await?;
            let r = self.realtime_mut();
            r.latest_vio = Some(v);
            r.vio_arrived = Some(Instant::now());
        }
        Ok(())
    }

    /// How long the loop may sleep: until a pending VIO tick is overdue, else the drive's idle.
    pub(super) fn wake_in(&self) -> Duration {
        let idle = self.drive.idle_wake();
        match &self.schedule {
            Pacing::Realtime(Realtime { vio_arrived: Some(at), grace, .. }) => {
                (*at + *grace).saturating_duration_since(Instant::now()).min(idle)
            }
            _ => idle,
        }
    }

    /// Runs the pending VIO tick without boxes if its detections are overdue.
    pub(super) async fn run_overdue_tick(&mut self) -> anyhow::Result<()> {
        if let Pacing::Realtime(r) = &self.schedule
            && r.vio_arrived.is_some_and(|at| at.elapsed() >= r.grace)
        {
            self.run_overdue_tick_now().await?;
        }
        Ok(())
    }

    /// Runs the pending VIO tick (if its detections never came) without boxes.
    async fn run_overdue_tick_now(&mut self) -> anyhow::Result<()> {
        let r = self.realtime_mut();
        let Some(v) = r.latest_vio.clone() else { return Ok(()) };
        if r.vio_arrived.take().is_none() || v.header.tick < r.next {
            return Ok(());
        }
        r.boxless_ticks += 1;
        let d = Detections {
            header: v.header.clone(),
            image_width: 0,
            image_height: 0,
            boxes: Vec::new(),
        };
        self.run_realtime_tick(d).await
    }

    /// One tick on these detections with the latest VIO and the neighbours' latest states.
    async fn run_realtime_tick(&mut self, mut d: Detections) -> anyhow::Result<()> {
        // The filter's time of tick k is its stamp, but never past the tick's planned end
        // (k + 1) · T_s: a stamp forged ahead (within the window) would otherwise become the
        // time every genuine tick after it is refused against.
        let tick_ns = (self.exp.tick_s() * 1e9) as u64;
        d.header.stamp_ns =
            d.header.stamp_ns.min(d.header.tick.saturating_add(1).saturating_mul(tick_ns));
        let Some(v) = self.realtime_mut().latest_vio.clone() else {
            self.inputs.drops.count(DropReason::NoVioYet, "vio");
            return Ok(());
        };
        let r = self.realtime_mut();
        if r.last_stamp.is_some_and(|last| d.header.stamp_ns < last) {
            self.inputs.drops.count(DropReason::StaleStamp, "detections");
            return Ok(());
        }
        r.last_stamp = Some(d.header.stamp_ns);
        let t = d.header.stamp_ns as f64 * 1e-9;
        let (topology_tick, states, unusable) = self.links.realtime_states(d.header.tick, t);
        self.run_tick(&d, &v, &states, unusable, topology_tick).await
    }
}
