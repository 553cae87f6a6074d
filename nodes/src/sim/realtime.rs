//! The simulator's realtime schedule: ticks at `rate_hz` on the wall clock, each robot's latest
//! command held (one older than [`COMMAND_TIMEOUT`] is replaced by hover); and, with virtual
//! Tellos, the world flying outside the ticks while the drones take off and land.

use super::{COMMAND_TIMEOUT, SPIN_MARGIN, Sim};
use advswarm_bus::Inbound;
use advswarm_experiment::stats::DropReason;
use anyhow::Context;
use std::time::Instant;
use tokio::sync::mpsc;

impl Sim {
    pub(super) async fn realtime(
        &mut self,
        rx: &mut mpsc::UnboundedReceiver<Inbound<()>>,
    ) -> anyhow::Result<()> {
        let period =
            advswarm_experiment::config::period("experiment.rate_hz", self.exp.experiment.rate_hz)?;
        let n = self.ids.len();
        let mut latest: Vec<Option<([i8; 4], u64, Instant)>> = vec![None; n];
        let mut start = Instant::now();
        let mut last = start;
        for k in 0..self.exp.experiment.ticks {
            // Tick k is due at start + k·period. tokio's timer has millisecond grain, so sleep
            // to within SPIN_MARGIN of it and spin the rest (≤ 1.5 ms of one core per tick).
            let due = start + period.mul_f64(k as f64);
            if let Some(early) = due.checked_sub(SPIN_MARGIN)
                && early > Instant::now()
            {
                tokio::time::sleep_until(early.into()).await;
            }
            while Instant::now() < due {
                std::hint::spin_loop();
            }
            let late = Instant::now().saturating_duration_since(due);
            self.lateness_us.push(late.as_secs_f64() * 1e6);
            if late > period {
                // More than a tick behind (the machine stalled): re-anchor instead of bursting.
                self.skipped_ticks += 1;
                start += late;
            }
            while let Ok(inbound) = rx.try_recv() {
                if let Some((i, tick, command)) = self.parse_cmd(&inbound) {
                    if tick > k {
                        // No agent can have answered a tick that has not been published: a
                        // bogus tick would otherwise make every real command look late.
                        self.drops.count(DropReason::FutureTick, &inbound.key);
                    } else if latest[i].is_some_and(|(_, t, _)| t > tick) {
                        self.drops.count(DropReason::Late, &inbound.key);
                    } else {
                        latest[i] = Some((command, tick, Instant::now()));
                    }
                }
            }
            let now = Instant::now();
            if k > 0 {
                let rc: Vec<[i8; 4]> = match &mut self.fleet {
                    Some(fleet) => fleet.control(&mut self.world),
                    None => latest
                        .iter()
                        .map(|l| match l {
                            Some((c, _, at)) if at.elapsed() <= COMMAND_TIMEOUT => *c,
                            _ => [0; 4],
                        })
                        .collect(),
                };
                let dt = (now - last).as_secs_f64();
                self.world.step(dt, &rc).with_context(|| format!("world step {k}"))?;
            }
            last = now;
            self.publish_tick(k, (now - start).as_secs_f64()).await?;
        }
        Ok(())
    }

    /// Virtual Tellos: one world step at the realtime rate outside the experiment's ticks
    /// (before the agents are up, and while they land): commands answered, state sent, nothing
    /// published on Zenoh.
    pub(super) async fn fly_step(&mut self) -> anyhow::Result<()> {
        let period =
            advswarm_experiment::config::period("experiment.rate_hz", self.exp.experiment.rate_hz)?;
        tokio::time::sleep(period).await;
        let Some(fleet) = &mut self.fleet else { return Ok(()) };
        let rc = fleet.control(&mut self.world);
        self.world.step(period.as_secs_f64(), &rc).context("world step")?;
        fleet.send_states_sensed(&mut self.world);
        Ok(())
    }

    /// [`Self::fly_step`] until cancelled (or an error); never returns without a fleet.
    pub(super) async fn fly_untimed(&mut self) -> anyhow::Result<()> {
        if self.fleet.is_none() {
            return std::future::pending().await;
        }
        loop {
            self.fly_step().await?;
        }
    }
}
