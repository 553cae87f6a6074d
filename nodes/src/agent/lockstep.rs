//! The lockstep schedule (DESIGN.md, "Clock modes"): tick k runs exactly once, when the
//! detections and VIO of k, the clock of k (naming the graph in force) and, from every neighbour
//! that graph gives, its state of k − 1 have arrived — so the result does not depend on arrival
//! order or scheduling. Inputs of ticks already done are duplicates; detections of the tick just
//! done mean the simulator repeated it, and the tick's outputs go out again. Under `[[faults]]`
//! a paused agent lets its ticks go by unanswered and a crashed one leaves at its tick; its
//! neighbours, which know the plan, do not wait for its states meanwhile.

use super::drive::Drive;
use super::{Agent, Pacing};
use advswarm_experiment::stats::DropReason;
use advswarm_protocol::{Clock, Detections, Vio};
use std::collections::BTreeMap;

/// What the lockstep schedule holds between inputs.
#[derive(Debug, Default)]
pub(super) struct Lockstep {
    /// The next tick to run.
    pub next: u64,
    detections: BTreeMap<u64, Detections>,
    vio: BTreeMap<u64, Vio>,
}

impl<D: Drive> Agent<D> {
    fn lockstep_mut(&mut self) -> &mut Lockstep {
        match &mut self.schedule {
            Pacing::Lockstep(l) => l,
            Pacing::Realtime(_) => {
                unreachable!("lockstep input handled under the realtime schedule")
            }
        }
    }

    /// One frame's detections.
    pub(super) async fn lockstep_detections(
        &mut self,
        d: Detections,
        key: &str,
    ) -> anyhow::Result<()> {
        let k = d.header.tick;
        let l = self.lockstep_mut();
        if k < l.next {
            self.inputs.drops.count(DropReason::DuplicateTick, key);
            self.outputs.resend(&self.drive, k).await?;
        } else if l.detections.insert(k, d).is_some() {
            self.inputs.drops.count(DropReason::DuplicateTick, key);
        }
        self.run_ready_ticks().await
    }

    /// One VIO sample.
    pub(super) async fn lockstep_vio(&mut self, v: Vio, key: &str) -> anyhow::Result<()> {
        let k = v.header.tick;
        let l = self.lockstep_mut();
        if k < l.next || l.vio.insert(k, v).is_some() {
            self.inputs.drops.count(DropReason::DuplicateTick, key);
        }
        self.run_ready_ticks().await
    }

    /// The clock of a tick names the graph in force then.
    pub(super) async fn lockstep_clock(&mut self, c: &Clock) -> anyhow::Result<()> {
        if !c.stop && c.tick >= self.lockstep_mut().next {
            self.links.on_clock(c.tick, c.topology_tick);
            self.run_ready_ticks().await?;
        }
        Ok(())
    }

    /// Runs every tick whose inputs are complete, in order.
    pub(super) async fn run_ready_ticks(&mut self) -> anyhow::Result<()> {
        loop {
            let k = self.lockstep_mut().next;
            if self.exp.fault_plan().crash_tick(self.index) == Some(k) {
                // `[[faults]] crash`: this agent runs no tick from k on; it leaves as if stopped.
                tracing::warn!("{}: crashed at tick {k} ([[faults]])", self.me);
                self.stop = true;
                return Ok(());
            }
            let paused = self.exp.fault_plan().silent(k, self.index);
            let l = self.lockstep_mut();
            if !l.detections.contains_key(&k) || !l.vio.contains_key(&k) {
                return Ok(());
            }
            if paused {
                // `[[faults]] pause`: the tick goes by unread and unanswered.
                l.detections.remove(&k);
                l.vio.remove(&k);
                l.next = k + 1;
                self.links.prune(k);
                continue;
            }
            let Some((topology_tick, _)) = self.links.lockstep_graph(k, &self.exp) else {
                return Ok(());
            };
            let Ok(got) = self.links.lockstep_states(k, &self.exp) else {
                return Ok(());
            };
            self.links.stats.unlocalized += got.unlocalized;
            let l = self.lockstep_mut();
            let (Some(d), Some(v)) = (l.detections.remove(&k), l.vio.remove(&k)) else {
                return Ok(());
            };
            if self.overload.busy(self.exp.lockstep_clock().dt_s(k)) {
                self.run_busy_tick(&d, topology_tick).await?;
            } else {
                self.run_tick(&d, &v, &got.states, got.cut, topology_tick).await?;
            }
            self.links.prune(k);
        }
    }

    /// What tick `next` still waits for, for the stall error.
    pub(super) fn waiting_for(&self) -> String {
        let Pacing::Lockstep(l) = &self.schedule else { return "realtime".into() };
        let k = l.next;
        let mut missing = Vec::new();
        if !l.detections.contains_key(&k) {
            missing
                .push(format!("{} of tick {k}", self.exp.detections_topic(self.index).segment()));
        }
        if !l.vio.contains_key(&k) {
            missing.push(format!("vio of tick {k}"));
        }
        if let Some(m) = self.links.describe_missing(k) {
            missing.push(m);
        } else if let Some((_, graph)) = self.links.lockstep_graph(k, &self.exp)
            && let Some(j) = self.links.lockstep_missing(k, graph)
        {
            let medium = self.links.medium.as_ref().and_then(|m| m.missing(j, k - 1));
            missing.push(medium.unwrap_or_else(|| {
                format!("state of {} for tick {}", self.exp.robots[j].name, k - 1)
            }));
        }
        if missing.is_empty() { "nothing missing".into() } else { missing.join(", ") }
    }
}
