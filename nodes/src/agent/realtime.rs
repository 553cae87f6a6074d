//! The realtime schedule: each detections message runs a tick at once with the latest VIO and
//! the neighbours' latest states; a neighbour state older than `agent.neighbour_timeout_s` is a
//! broken link (a_ij = 0) and counted. A VIO tick whose detections do not come within
//! `agent.detections_grace_s` runs without boxes (a missed measurement), so that a robot whose
//! detector or attacker went silent keeps estimating on VIO alone — unless the drive paces the
//! odometry itself (a Tello's state strings), when VIO is only the latest odometry.
//!
//! An input queued for longer than [`BACKLOG_LIMIT`] behind its source's clock is dropped
//! (`backlog`): an agent that was stopped (SIGSTOP) and continued, or starved of the CPU, finds
//! the seconds it missed waiting for it, and flying them now would publish stale states and
//! commands in a burst. How late an input is comes from its stamp against this host's monotonic
//! clock, less the least such difference seen (the clocks' offset and the path's floor), so no
//! clock needs to agree with another.

use super::drive::Drive;
use super::{Agent, Pacing};
use advswarm_experiment::stats::DropReason;
use advswarm_protocol::{Detections, Vio};
use std::time::{Duration, Instant};

/// How long an input may have waited (behind the fastest any input of its source came) and
/// still run: a few realtime ticks of scheduling delay on a loaded host pass, the backlog of a
/// stopped process does not.
pub(super) const BACKLOG_LIMIT: Duration = Duration::from_secs(1);

/// How late a source's inputs arrive. The reference is the least (arrival − stamp) seen, begun
/// at the median of the first [`Lateness::SETTLE`] inputs; a stamp more than [`BACKLOG_LIMIT`]
/// earlier than that reference implies (a forged future stamp on an open bus) moves it not, so
/// no single message can make the genuine ones look late.
#[derive(Debug, Default)]
pub(super) struct Lateness {
    first: Vec<i128>,
    least_ns: Option<i128>,
}

impl Lateness {
    /// Inputs whose median begins the reference.
    const SETTLE: usize = 16;

    /// How long the input stamped `stamp_ns`, arriving at `arrived_ns` (monotonic), waited
    /// beyond the quickest one so far (zero while the reference settles).
    pub fn of(&mut self, stamp_ns: u64, arrived_ns: i128) -> Duration {
        let delay = arrived_ns - i128::from(stamp_ns);
        let Some(least) = self.least_ns.as_mut() else {
            self.first.push(delay);
            if self.first.len() == Self::SETTLE {
                self.first.sort_unstable();
                self.least_ns = Some(self.first[Self::SETTLE / 2]);
            }
            return Duration::ZERO;
        };
        let limit = BACKLOG_LIMIT.as_nanos() as i128;
        if delay >= *least - limit {
            *least = (*least).min(delay);
        }
        Duration::from_nanos(u64::try_from(delay - *least).unwrap_or(0))
    }
}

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
    /// The reference of arrival times (monotonic).
    epoch: Instant,
    /// How late the detections and the VIO come.
    detections_late: Lateness,
    vio_late: Lateness,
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
            epoch: Instant::now(),
            detections_late: Lateness::default(),
            vio_late: Lateness::default(),
        }
    }

    fn arrived_ns(&self) -> i128 {
        self.epoch.elapsed().as_nanos() as i128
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
        let now = r.arrived_ns();
        if r.detections_late.of(d.header.stamp_ns, now) > BACKLOG_LIMIT {
            self.inputs.drops.count(DropReason::Backlog, key);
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
        let now = r.arrived_ns();
        if r.latest_vio.as_ref().is_some_and(|l| l.header.tick > v.header.tick) {
            self.inputs.drops.count(DropReason::Late, key);
        } else if r.vio_late.of(v.header.stamp_ns, now) > BACKLOG_LIMIT {
            self.inputs.drops.count(DropReason::Backlog, key);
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
    async fn run_realtime_tick(&mut self, d: Detections) -> anyhow::Result<()> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lateness_is_the_wait_beyond_the_quickest_input() {
        let mut l = Lateness::default();
        // The source's clock is 5 s behind ours, the path takes 2–3 ms; 20 ms a tick.
        let offset = 5_000_000_000_i128;
        let tick = |k: i128| (k * 20_000_000) as u64;
        for k in 0..Lateness::SETTLE as i128 {
            assert_eq!(l.of(tick(k), offset + k * 20_000_000 + 3_000_000), Duration::ZERO);
        }
        assert_eq!(l.of(tick(16), offset + 16 * 20_000_000 + 2_000_000), Duration::ZERO);
        assert_eq!(l.of(tick(17), offset + 17 * 20_000_000 + 3_000_000), Duration::from_millis(1));
        // A forged stamp 4 s ahead is no reference: the next genuine input is still on time.
        assert_eq!(l.of(tick(18) + 4_000_000_000, offset + 18 * 20_000_000), Duration::ZERO);
        assert_eq!(l.of(tick(19), offset + 19 * 20_000_000 + 2_000_000), Duration::ZERO);
        // Stopped for 8 s: what was queued comes all at once, 8 s late and less.
        let resumed = offset + 20 * 20_000_000 + 8_000_000_000;
        assert!(l.of(tick(20), resumed) > BACKLOG_LIMIT);
        assert!(l.of(tick(20) + 7_500_000_000, resumed) < BACKLOG_LIMIT);
    }
}
