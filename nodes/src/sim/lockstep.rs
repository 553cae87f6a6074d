//! The simulator's lockstep schedule: tick k's data go out once; the world advances only when
//! every robot's `cmd` of k has arrived (but a crashed or paused agent's); a command missing for
//! [`RESEND_AFTER`] makes the whole tick go out again.

use super::{COMMAND_TIMEOUT, RESEND_AFTER, Sim};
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
        // The tick of each robot's last command: a crashed or paused agent's (`[[faults]]`)
        // is held for COMMAND_TIMEOUT, then the drone gets the neutral rc, as in realtime.
        let mut commanded = vec![0u64; n];
        let faults = self.exp.fault_plan().clone();
        for k in 0..self.exp.experiment.ticks {
            // T_s_k: `dt_s`, or the jittered clock's draw; tick k is stamped with t_k.
            if k > 0 {
                self.world.step(clock.dt_s(k), &rc).with_context(|| format!("world step {k}"))?;
            }
            self.publish_tick(k, clock.time_s(k)).await?;
            // A silent agent's command is not waited for.
            let mut got: Vec<bool> = (0..n).map(|i| faults.silent(k, i)).collect();
            for i in (0..n).filter(|&i| got[i]) {
                let held_s = clock.time_s(k) - clock.time_s(commanded[i]);
                if held_s > COMMAND_TIMEOUT.as_secs_f64() {
                    rc[i] = [0; 4];
                }
            }
            let waiting_since = Instant::now();
            while got.iter().any(|g| !g) {
                match tokio::time::timeout(RESEND_AFTER, rx.recv()).await {
                    Ok(Some(inbound)) => match self.parse_cmd(&inbound) {
                        Some((i, tick, command)) if tick == k => {
                            if got[i] {
                                // A second command of k, or one of a robot the plan silences
                                // (crashed or paused): the tick is settled without it.
                                self.drops.count(DropReason::DuplicateTick, &inbound.key);
                                continue;
                            }
                            got[i] = true;
                            rc[i] = command;
                            commanded[i] = k;
                        }
                        // No agent can have answered a tick not yet published.
                        Some((_, tick, _)) if tick > k => {
                            self.drops.count(DropReason::FutureTick, &inbound.key)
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
