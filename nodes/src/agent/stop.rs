//! When the run's clock says stop: obeyed at the plan's stop (this agent has heard or run the
//! last planned tick), or once the clock's source has left the bus after saying it (the
//! simulator or coordinator stopped early and exited). A stop before that, while the source
//! is still there, is held and counted (`early_stop`): on an open bus anybody can publish one.

use super::drive::Drive;
use super::{Agent, Pacing};
use advswarm_experiment::stats::DropReason;

impl<D: Drive> Agent<D> {
    /// The clock's stop, heard on `key`.
    pub(super) fn on_stop(&mut self, key: &str) {
        let reached = match &self.schedule {
            Pacing::Lockstep(l) => l.next.checked_sub(1),
            Pacing::Realtime(r) => {
                self.inputs.clock.newest.map(|(k, _)| k).max(r.next.checked_sub(1))
            }
        };
        if self.stop_rule.on_stop(reached, self.exp.experiment.ticks) {
            self.stop = true;
            return;
        }
        self.inputs.drops.count(DropReason::EarlyStop, key);
        if self.stop_rule.held == 1 {
            tracing::warn!(
                "{}: a stop at tick {} of {}: held while the clock's source is still there",
                self.me,
                reached.map_or(0, |k| k + 1),
                self.exp.experiment.ticks
            );
        }
    }

    /// The clock source's liveliness token appeared (`up`) or went.
    pub(super) fn on_timekeeper(&mut self, up: bool) {
        if self.stop_rule.on_source(up) {
            tracing::info!("{}: the clock's source left after its stop: stopping", self.me);
            self.stop = true;
        }
    }
}
