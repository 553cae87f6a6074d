//! The simulator's lockstep schedule: tick k's data go out once; the world advances only when
//! every robot's `cmd` of k has arrived; a command missing for [`RESEND_AFTER`] makes the whole
//! tick go out again.

use super::{RESEND_AFTER, Sim};
use advswarm_bus::Inbound;
use advswarm_experiment::stats::DropReason;
use anyhow::Context;
use std::time::Instant;
use tokio::sync::mpsc;

impl Sim {
    pub(super) async fn lockstep(
        &mut self,
        rx: &mut mpsc::UnboundedReceiver<Inbound<()>>,
    ) -> anyhow::Result<()> {
        let clock = self.exp.lockstep_clock().clone();
        let n = self.ids.len();
        let stall = advswarm_experiment::config::duration(
            "agent.stall_timeout_s",
            self.exp.agent.stall_timeout_s,
        )?;
        let mut rc = vec![[0i8; 4]; n];
        for k in 0..self.exp.experiment.ticks {
            // T_s_k: `dt_s`, or the jittered clock's draw; tick k is stamped with t_k.
            if k > 0 {
                self.world.step(clock.dt_s(k), &rc).with_context(|| format!("world step {k}"))?;
            }
            self.publish_tick(k, clock.time_s(k)).await?;
            let mut got = vec![false; n];
            let waiting_since = Instant::now();
            while got.iter().any(|g| !g) {
                match tokio::time::timeout(RESEND_AFTER, rx.recv()).await {
                    Ok(Some(inbound)) => match self.parse_cmd(&inbound) {
                        Some((i, tick, command)) if tick == k => {
                            if got[i] {
                                self.drops.count(DropReason::DuplicateTick, &inbound.key);
                            }
                            got[i] = true;
                            rc[i] = command;
                        }
                        Some(_) => self.drops.count(DropReason::StaleTick, &inbound.key),
                        None => {}
                    },
                    Ok(None) => anyhow::bail!("command channel closed"),
                    Err(_) => {
                        if waiting_since.elapsed() > stall {
                            let missing: Vec<&str> =
                                (0..n).filter(|i| !got[*i]).map(|i| self.ids[i].as_str()).collect();
                            anyhow::bail!("tick {k}: no command from {missing:?} for {stall:?}");
                        }
                        self.resend().await?;
                    }
                }
            }
        }
        Ok(())
    }
}
