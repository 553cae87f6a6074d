//! The tick and stamp windows every node judges its inputs by, in one place (DESIGN.md, "Clock
//! modes"): an input outside them is refused and counted before it can take the place of a
//! valid one, so that no single message — a stamp in the past, a tick near 2⁶⁴ — can freeze or
//! end a run.

use advswarm_bus::Payload;

/// Lockstep: inputs more than this many ticks ahead of the next tick are dropped
/// (`future_tick`), so that a sender of bogus ticks cannot make the buffers grow without bound.
pub const FUTURE_WINDOW: u64 = 64;

/// Realtime: how far ahead of the newest clock a tick may be (the clock goes out first, so a
/// genuine input is never ahead; two ticks of slack for reordering between keys).
pub const REALTIME_AHEAD: u64 = 2;

/// Realtime: the most a clock (or a stream paced by a drone) may jump ahead of its previous
/// tick (a stalled machine re-anchors the schedule, skipping ticks; a day of ticks at 50 Hz is
/// about 4.3 M).
pub const CLOCK_JUMP: u64 = 1 << 22;

/// Realtime: how far a stamp may be from its reference (the clock's stamp, or this host's UNIX
/// time), ns. Generous enough for an attacker's latency model and NTP-synced hosts; small enough
/// that a forged stamp cannot throw the filter's T_s by hours.
pub const STAMP_WINDOW: u64 = 5_000_000_000;

/// Lockstep: which ticks a node has answered, so that each tick is answered once whatever
/// order its inputs come in (a bogus tick ahead does not make the ticks before it unanswerable),
/// and the bytes of the newest answer, for the simulator's resend of a tick whose command is
/// late. Bounded: the ticks of the last [`FUTURE_WINDOW`], one answer's bytes.
#[derive(Debug, Default)]
pub struct Answered {
    ticks: std::collections::BTreeSet<u64>,
    last: Option<(u64, Payload)>,
}

/// What to do with an input of tick k.
#[derive(Debug, PartialEq, Eq)]
pub enum Answer<'a> {
    /// Not answered yet: answer it.
    New,
    /// The newest answer's tick again: send these bytes again (a shared handle).
    Again(&'a Payload),
    /// Answered before, or out of the window: refuse it.
    Refuse,
}

impl Answered {
    /// What to do with an input of tick k.
    pub fn check(&self, k: u64) -> Answer<'_> {
        match &self.last {
            Some((tick, bytes)) if *tick == k => return Answer::Again(bytes),
            _ => {}
        }
        let newest = self.ticks.last().copied();
        if self.ticks.contains(&k) || newest.is_some_and(|n| k.saturating_add(FUTURE_WINDOW) < n) {
            Answer::Refuse
        } else {
            Answer::New
        }
    }

    /// Remembers that tick k was answered with `bytes`.
    pub fn insert(&mut self, k: u64, bytes: impl Into<Payload>) {
        self.ticks.insert(k);
        if let Some(&newest) = self.ticks.last() {
            self.ticks = self.ticks.split_off(&newest.saturating_sub(FUTURE_WINDOW));
        }
        self.last = Some((k, bytes.into()));
    }
}

/// The newest clock a node has heard: the anchor of its realtime windows.
#[derive(Debug, Clone, Copy, Default)]
pub struct ClockAnchor {
    /// The newest clock's tick and stamp, once one came.
    pub newest: Option<(u64, u64)>,
}

impl ClockAnchor {
    /// Takes in a clock of this run. `false`: it jumps more than [`CLOCK_JUMP`] ahead (refuse
    /// it); an older clock is no anchor but passes.
    pub fn hear(&mut self, tick: u64, stamp_ns: u64) -> bool {
        match self.newest {
            Some((k, _)) if tick > k.saturating_add(CLOCK_JUMP) => false,
            Some((k, _)) if tick <= k => true,
            _ => {
                self.newest = Some((tick, stamp_ns));
                true
            }
        }
    }

    /// Whether `tick` is at most `ahead` ticks past the newest clock (before the first clock,
    /// past tick 0).
    pub fn admits_tick(&self, tick: u64, ahead: u64) -> bool {
        tick <= self.newest.map_or(0, |(k, _)| k).saturating_add(ahead)
    }

    /// Whether `stamp_ns` is within [`STAMP_WINDOW`] of the newest clock's stamp (any stamp
    /// before the first clock).
    pub fn admits_stamp(&self, stamp_ns: u64) -> bool {
        self.newest.is_none_or(|(_, s)| stamp_ns.abs_diff(s) <= STAMP_WINDOW)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_tick_is_answered_once_within_the_window() {
        let mut a = Answered::default();
        assert_eq!(a.check(0), Answer::New);
        a.insert(10, vec![1]);
        assert_eq!(
            a.check(10),
            Answer::Again(&Payload::from(vec![1])),
            "the simulator's resend gets the same bytes"
        );
        // A bogus tick far ahead does not make the ticks before it unanswerable…
        a.insert(10 + FUTURE_WINDOW, vec![2]);
        assert_eq!(a.check(11), Answer::New);
        assert_eq!(a.check(10), Answer::Refuse, "answered, its bytes no longer kept");
        // …but ticks that fell out of the window are.
        a.insert(12 + FUTURE_WINDOW, vec![3]);
        assert_eq!(a.check(11), Answer::Refuse);
        assert_eq!(a.check(12 + FUTURE_WINDOW), Answer::Again(&Payload::from(vec![3])));
    }

    #[test]
    fn the_clock_anchor_moves_forward_only_and_refuses_wild_jumps() {
        let mut a = ClockAnchor::default();
        assert!(a.admits_tick(2, REALTIME_AHEAD) && !a.admits_tick(3, REALTIME_AHEAD));
        assert!(a.admits_stamp(u64::MAX), "no anchor yet: any stamp");
        assert!(a.hear(100, 2_000_000_000));
        assert!(a.hear(90, 1_800_000_000), "an older clock passes");
        assert_eq!(a.newest, Some((100, 2_000_000_000)), "but is no anchor");
        assert!(!a.hear(100 + CLOCK_JUMP + 1, 0), "a jump past a day of ticks is refused");
        assert_eq!(a.newest, Some((100, 2_000_000_000)));
        assert!(a.admits_tick(102, REALTIME_AHEAD) && !a.admits_tick(103, REALTIME_AHEAD));
        assert!(!a.admits_tick(u64::MAX, REALTIME_AHEAD));
        assert!(a.admits_stamp(2_000_000_000 + STAMP_WINDOW));
        assert!(!a.admits_stamp(2_000_000_000 + STAMP_WINDOW + 1));
    }
}
