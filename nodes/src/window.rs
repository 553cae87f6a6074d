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

/// Realtime, a stream paced by a drone (a Tello's state strings): the most its tick may jump
/// ahead of its previous one (a day of ticks at 50 Hz is about 4.3 M). The run's clock itself
/// is held to this host's extrapolation instead ([`ClockAnchor`]).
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

/// Realtime, on the simulator's (or a flight coordinator's) clock: how far a tick's stamp may
/// lie past the planned time k · T_s, ns. The clock source stamps tick k with its run time,
/// which is never before k · T_s and past it only by the tick's lateness (at most T_s before
/// it re-anchors its schedule) and a deschedule of the source; two ticks of slack on top.
pub const STAMP_LAG: u64 = 250_000_000;

/// Realtime: how far before the planned time k · T_s a tick's stamp may lie, in ticks (a
/// drone's frame takes the tick after the one its link's clock says, and its stamp stays on
/// that clock).
const STAMP_EARLY_TICKS: u64 = 2;

/// The run's clock as a node expects it: the newest clock it admitted, and when that came, so
/// that every later input is judged against the tick the node's own monotonic clock
/// extrapolates from it and against the plan (tick k is stamped at k · T_s), never against
/// whatever message came last. So a single forged clock moves the expectation by at most
/// [`REALTIME_AHEAD`] ticks, and a forged stamp can never become the reference.
#[derive(Debug, Clone, Copy)]
pub struct ClockAnchor {
    /// The newest admitted clock's tick and stamp, once one came.
    pub newest: Option<(u64, u64)>,
    /// When the newest admitted clock arrived (this host's monotonic clock).
    heard_at: Option<std::time::Instant>,
    /// T_s, ns (at least 1).
    tick_ns: u64,
    /// The plan's number of ticks: no clock of a tick at or past it is genuine.
    ticks: u64,
}

/// Why a clock was not admitted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ClockRefusal {
    /// Its tick is ahead of what this node's clock extrapolates (or past the plan's ticks).
    FutureTick,
    /// Its stamp is not its tick's planned time.
    BadStamp,
}

impl ClockAnchor {
    /// The expectation of a run of `ticks` ticks of `tick_s` seconds, before any clock.
    pub fn new(tick_s: f64, ticks: u64) -> Self {
        let tick_ns = if tick_s.is_finite() && tick_s > 0.0 { (tick_s * 1e9) as u64 } else { 1 };
        Self { newest: None, heard_at: None, tick_ns: tick_ns.max(1), ticks }
    }

    /// The tick the run's clock should be at now: the newest admitted one, moved on by the
    /// time since it came (at least one tick, the next clock's). `None` before the first.
    pub fn expected(&self, now: std::time::Instant) -> Option<u64> {
        let (tick, _) = self.newest?;
        let since = self.heard_at.map_or(0, |at| now.saturating_duration_since(at).as_nanos());
        let ticks = u64::try_from(since / u128::from(self.tick_ns)).unwrap_or(u64::MAX);
        Some(tick.saturating_add(ticks.max(1)))
    }

    /// Takes in a clock of this run heard at `now`. Refused: a tick more than
    /// [`REALTIME_AHEAD`] past [`Self::expected`] (or at or past the plan's last), or a stamp
    /// that is not the tick's ([`Self::admits_stamp`]). An older clock is no anchor but passes.
    pub fn hear(
        &mut self,
        tick: u64,
        stamp_ns: u64,
        now: std::time::Instant,
    ) -> Result<(), ClockRefusal> {
        if tick >= self.ticks || !self.admits_tick_at(tick, REALTIME_AHEAD, now) {
            return Err(ClockRefusal::FutureTick);
        }
        if !self.admits_stamp(tick, stamp_ns) {
            return Err(ClockRefusal::BadStamp);
        }
        if self.newest.is_none_or(|(k, _)| tick > k) {
            self.newest = Some((tick, stamp_ns));
            self.heard_at = Some(now);
        }
        Ok(())
    }

    /// Lockstep: a clock whose tick and stamp were checked against the plan by the caller.
    pub fn advance(&mut self, tick: u64, stamp_ns: u64) {
        if self.newest.is_none_or(|(k, _)| tick > k) {
            self.newest = Some((tick, stamp_ns));
            self.heard_at = Some(std::time::Instant::now());
        }
    }

    /// Whether `tick` is at most `ahead` ticks past the tick expected at `now` (before the
    /// first clock, past tick 0).
    pub fn admits_tick_at(&self, tick: u64, ahead: u64, now: std::time::Instant) -> bool {
        tick <= self.expected(now).unwrap_or(0).saturating_add(ahead)
    }

    /// Whether `tick` is at most `ahead` ticks past the newest admitted clock (before the first
    /// clock, past tick 0): inputs follow their tick's clock, so a genuine one is never ahead.
    pub fn admits_tick(&self, tick: u64, ahead: u64) -> bool {
        tick <= self.newest.map_or(0, |(k, _)| k).saturating_add(ahead)
    }

    /// Whether `stamp_ns` can be tick `tick`'s on the run's clock: within
    /// two ticks before its planned time k · T_s and [`STAMP_LAG`] plus two
    /// ticks after it.
    pub fn admits_stamp(&self, tick: u64, stamp_ns: u64) -> bool {
        let planned = tick.saturating_mul(self.tick_ns);
        let earliest = planned.saturating_sub(STAMP_EARLY_TICKS * self.tick_ns);
        let latest = planned.saturating_add(STAMP_LAG + 2 * self.tick_ns);
        (earliest..=latest).contains(&stamp_ns)
    }
}

/// When a node honours the clock's stop: at the plan's stop (its clock, or its own ticks, have
/// reached the last planned tick), or once the clock's source has also left (its liveliness
/// token is gone: the simulator or coordinator stopped early and exited). A stop before that is
/// held, not obeyed, so that one forged message cannot end a run.
#[derive(Debug, Clone, Copy, Default)]
pub struct StopRule {
    /// A stop was heard.
    pub requested: bool,
    /// The clock source's token went after it had been seen.
    pub source_gone: bool,
    /// Stops heard before the plan's stop while the clock's source was still there.
    pub held: u64,
}

impl StopRule {
    /// A stop heard when this node's progress is `reached` (the newest tick it has heard or
    /// run) of a plan of `ticks` ticks: whether to stop now.
    pub fn on_stop(&mut self, reached: Option<u64>, ticks: u64) -> bool {
        self.requested = true;
        let honour = self.source_gone || reached.is_some_and(|k| k.saturating_add(1) >= ticks);
        if !honour {
            self.held += 1;
        }
        honour
    }

    /// The clock source's token changed: whether to stop now (a stop was heard and the source
    /// is gone).
    pub fn on_source(&mut self, up: bool) -> bool {
        self.source_gone = !up;
        self.requested && self.source_gone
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
    fn the_clock_anchor_follows_its_own_clock_and_the_plan() {
        use std::time::{Duration, Instant};
        let tick_ns = 20_000_000; // 50 Hz
        let mut a = ClockAnchor::new(0.02, 1000);
        let t0 = Instant::now();
        assert!(
            a.admits_tick_at(2, REALTIME_AHEAD, t0) && !a.admits_tick_at(3, REALTIME_AHEAD, t0)
        );
        assert_eq!(a.hear(0, 0, t0), Ok(()));
        // The stamp must be the tick's planned time: 4.9 s ahead is no stamp of tick 1.
        assert_eq!(a.hear(1, 4_900_000_000, t0), Err(ClockRefusal::BadStamp));
        assert!(a.admits_stamp(100, 100 * tick_ns + STAMP_LAG));
        assert!(!a.admits_stamp(100, 100 * tick_ns + STAMP_LAG + 2 * tick_ns + 1));
        assert!(!a.admits_stamp(100, 97 * tick_ns) && a.admits_stamp(100, 98 * tick_ns));
        // A second later the clock is at tick 50: 52 passes, 53 (or 2²² ahead) does not.
        let t1 = t0 + Duration::from_secs(1);
        assert_eq!(a.hear(53, 53 * tick_ns, t1), Err(ClockRefusal::FutureTick));
        assert_eq!(a.hear(1 << 22, (1 << 22) * tick_ns, t1), Err(ClockRefusal::FutureTick));
        assert_eq!(
            a.hear(1000, 1000 * tick_ns, t1 + Duration::from_secs(60)),
            Err(ClockRefusal::FutureTick),
            "past the plan"
        );
        assert_eq!(a.hear(40, 40 * tick_ns + 3_000_000, t1), Ok(()));
        assert_eq!(a.newest, Some((40, 40 * tick_ns + 3_000_000)));
        assert_eq!(a.hear(30, 30 * tick_ns, t1), Ok(()), "an older clock passes");
        assert_eq!(a.newest.map(|n| n.0), Some(40), "but is no anchor");
        // Consecutive clocks always pass, however late they come.
        assert_eq!(a.hear(41, 41 * tick_ns, t1), Ok(()));
        assert_eq!(a.hear(44, 44 * tick_ns, t1), Ok(()));
        assert!(a.admits_tick(46, REALTIME_AHEAD) && !a.admits_tick(47, REALTIME_AHEAD));
        assert!(!a.admits_tick(u64::MAX, REALTIME_AHEAD));
        // A node stopped for 8 s expects the clock 400 ticks on.
        assert_eq!(a.expected(t1 + Duration::from_secs(8)), Some(444));
    }

    #[test]
    fn a_stop_is_obeyed_at_the_planned_end_or_once_the_source_left() {
        let mut s = StopRule::default();
        assert!(!s.on_stop(Some(500), 1000), "a stop at tick 500 of 1000 is held");
        assert!(!s.on_stop(None, 1000));
        assert_eq!(s.held, 2);
        assert!(s.on_source(false), "the source left after its stop");
        let mut s = StopRule::default();
        assert!(!s.on_source(false), "a source gone without a stop (a partition) stops nothing");
        assert!(!s.on_source(true));
        assert!(s.on_stop(Some(999), 1000), "the planned stop");
    }
}
