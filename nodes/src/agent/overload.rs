//! The loop's overload in lockstep (`[agent] overload_s_per_box`): a robot that processes more
//! boxes takes longer per loop, as the paper's did (35 ms a loop, 41 ms with 10 spurious boxes),
//! and falls behind the world.
//!
//! Lockstep has one tick for the whole swarm, so a slower loop is modelled by the ticks it
//! misses: each tick processed with n boxes adds `s_per_box · (n − 1)` to what the loop owes;
//! when a tick begins and the loop owes at least that tick's T_s, the robot is still busy with
//! the last frame: it spends the tick finishing it (no new frame, estimate and command held) and
//! owes a tick less. Its next processed tick then has T_s of two ticks, and the command that
//! flew during the missed one came from a frame a tick older. A function of the ticks' boxes
//! and lengths alone, so a run stays bit-identical for its seed.

/// What the loop owes the world, s.
#[derive(Debug, Clone, Default)]
pub(super) struct Overload {
    s_per_box: f64,
    owed_s: f64,
    /// Ticks spent finishing an earlier frame.
    pub busy_ticks: u64,
}

impl Overload {
    /// The model at `s_per_box` s per box beyond a frame's first (0: never busy).
    pub fn new(s_per_box: f64) -> Self {
        Self { s_per_box, ..Self::default() }
    }

    /// Whether the loop is still busy when a tick of `dt_s` begins; if so the tick is spent
    /// (call once per tick, before processing it).
    pub fn busy(&mut self, dt_s: f64) -> bool {
        if self.s_per_box > 0.0 && self.owed_s >= dt_s {
            self.owed_s -= dt_s;
            self.busy_ticks += 1;
            true
        } else {
            false
        }
    }

    /// A tick was processed with `boxes` boxes.
    pub fn processed(&mut self, boxes: usize) {
        self.owed_s += self.s_per_box * boxes.saturating_sub(1) as f64;
    }
}

#[cfg(test)]
mod tests {
    use super::Overload;

    /// Runs `ticks` ticks of `dt` with `boxes` boxes each; the ticks processed.
    fn processed(o: &mut Overload, ticks: u32, dt: f64, boxes: usize) -> u32 {
        let mut done = 0;
        for _ in 0..ticks {
            if !o.busy(dt) {
                o.processed(boxes);
                done += 1;
            }
        }
        done
    }

    #[test]
    fn the_papers_overload_makes_a_41_ms_loop_of_35_ms_ticks() {
        // 11 boxes (10 spurious) at 0.6 ms each beyond the first: 6 ms a loop, so one tick in
        // seven is spent catching up, and a loop takes 35 · 7/6 ≈ 40.8 ms of world time.
        let mut o = Overload::new(0.0006);
        let done = processed(&mut o, 7000, 0.035, 11);
        let loop_ms = 7000.0 * 35.0 / f64::from(done);
        assert!((loop_ms - 35.0 * 41.0 / 35.0).abs() < 0.3, "a loop takes {loop_ms} ms");
        assert_eq!(o.busy_ticks, u64::from(7000 - done));
    }

    #[test]
    fn one_box_a_frame_or_no_rate_never_falls_behind() {
        let mut o = Overload::new(0.0006);
        assert_eq!(processed(&mut o, 1000, 0.035, 1), 1000);
        assert_eq!(processed(&mut o, 1000, 0.035, 0), 1000);
        let mut off = Overload::new(0.0);
        assert_eq!(processed(&mut off, 1000, 0.035, 500), 1000);
        assert_eq!(off.busy_ticks, 0);
    }

    #[test]
    fn a_burst_of_boxes_costs_the_ticks_it_owes_then_the_loop_catches_up() {
        // Binary fractions, so that the sums are exact: one frame of 5 boxes owes two ticks.
        let mut o = Overload::new(0.25);
        o.processed(5);
        assert!(o.busy(0.5));
        assert!(o.busy(0.5));
        assert!(!o.busy(0.5));
        assert_eq!(o.busy_ticks, 2);
    }
}
