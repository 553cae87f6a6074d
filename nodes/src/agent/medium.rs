//! The medium between robots on the receiving side (`[network.links]`): each neighbour's
//! message to this robot is judged by [`advswarm_sim::medium`] — lost, or delivered some ticks
//! later — before the links use it, as netem would on the receiver's interface.
//!
//! Lockstep, exactly and seeded: the message of tick m delayed by d arrives at tick
//! m + 1 + s, with s the fewest ticks whose clock time covers d (⌈d / T_s⌉ on a fixed clock),
//! and tick k fuses the newest message that has arrived by k — the neighbour's older state —
//! as long as it arrived within `agent.neighbour_timeout_s`; otherwise a_ij = 0 for the tick.
//! Realtime: a delivered message is held until its delay has passed on the wall clock, then
//! used as any fresh state is; a lost one never reaches the links.
//!
//! A range law needs the two robots' true positions at the tick the message was sent: the
//! agent then reads the simulator's `truth` of itself and of its neighbours, for the medium
//! only (the pipeline never sees it).

use advswarm_experiment::Experiment;
use advswarm_experiment::faults::FaultPlan;
use advswarm_experiment::links::LinkPlan;
use advswarm_experiment::stats::MediumStats;
use advswarm_sim::medium::{Channel, DropCause, Fate};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// A message on its way: sent at tick `sent`, arriving at tick `arrival` (lockstep) or at an
/// instant (realtime).
#[derive(Debug, Clone, Copy)]
struct Flight<A> {
    arrival: A,
    sent: u64,
    position: Option<[f64; 2]>,
}

/// The newest message of a neighbour that has arrived.
#[derive(Debug, Clone, Copy)]
pub struct Arrived<A> {
    /// The tick it was sent at.
    pub sent: u64,
    /// Its position (None: the neighbour was not localized).
    pub position: Option<[f64; 2]>,
    /// When it arrived.
    pub arrival: A,
}

/// One robot's receiving side of the medium.
pub struct Medium {
    me: usize,
    names: Vec<String>,
    plan: LinkPlan,
    faults: FaultPlan,
    channels: Vec<Channel>,
    /// Lockstep: each neighbour's judged messages not yet arrived.
    lockstep_flights: Vec<Vec<Flight<u64>>>,
    /// Lockstep: each neighbour's newest arrived message.
    lockstep_newest: Vec<Option<Arrived<u64>>>,
    /// Realtime: each neighbour's delivered messages held for their delay.
    realtime_flights: Vec<Vec<Flight<Instant>>>,
    /// True positions by tick (lockstep: pruned behind the window; realtime: the newest only).
    positions: Vec<BTreeMap<u64, [f64; 3]>>,
    needs_positions: bool,
    /// How old an arrived message may be and still be used, ns.
    hold_ns: u64,
    /// What happened to the messages, for the stats file.
    pub stats: MediumStats,
}

impl Medium {
    /// Robot `me`'s side of `exp`'s medium; None when the experiment has neither
    /// `[network.links]` nor `[[faults]]`.
    pub fn new(exp: &Experiment, me: usize) -> Option<Medium> {
        let plan = match exp.link_plan() {
            Some(p) => p.clone(),
            None if !exp.fault_plan().is_empty() => LinkPlan::perfect(),
            None => return None,
        };
        let n = exp.robots.len();
        let seed = plan.seed(exp.experiment.seed);
        Some(Medium {
            me,
            names: exp.robots.iter().map(|r| r.name.clone()).collect(),
            needs_positions: plan.needs_positions(),
            channels: (0..n).map(|j| Channel::new(seed, j, me)).collect(),
            plan,
            faults: exp.fault_plan().clone(),
            lockstep_flights: vec![Vec::new(); n],
            lockstep_newest: vec![None; n],
            realtime_flights: vec![Vec::new(); n],
            positions: vec![BTreeMap::new(); n],
            hold_ns: (exp.agent.neighbour_timeout_s * 1e9).round() as u64,
            stats: MediumStats::default(),
        })
    }

    /// The run's fault plan.
    pub fn faults(&self) -> &FaultPlan {
        &self.faults
    }

    /// Whether a range law needs the robots' true positions (`truth` subscriptions).
    pub fn needs_positions(&self) -> bool {
        self.needs_positions
    }

    /// Robot j's true position at tick k (robot minus landmark, m).
    pub fn on_truth(&mut self, j: usize, k: u64, position: [f64; 3], lockstep: bool) {
        let Some(p) = self.positions.get_mut(j) else { return };
        if !lockstep {
            if p.last_key_value().is_some_and(|(&newest, _)| newest >= k) {
                return;
            }
            p.clear();
        }
        p.insert(k, position);
    }

    /// Lockstep: whether the message of tick m from j can be judged (the positions it needs
    /// have come).
    pub fn ready(&self, j: usize, m: u64) -> bool {
        !self.needs_positions
            || (self.positions[self.me].contains_key(&m) && self.positions[j].contains_key(&m))
    }

    /// What the robot at the other end of j's link is missing, for the stall error.
    pub fn missing(&self, j: usize, m: u64) -> Option<String> {
        if !self.needs_positions {
            return None;
        }
        [self.me, j]
            .into_iter()
            .find(|&r| !self.positions[r].contains_key(&m))
            .map(|r| format!("truth of {} for tick {m} (the medium's range law)", self.names[r]))
    }

    fn distance(&self, j: usize, m: Option<u64>) -> Option<f64> {
        let at = |r: usize| match m {
            Some(m) => self.positions[r].get(&m).copied(),
            None => self.positions[r].last_key_value().map(|(_, p)| *p),
        };
        let (a, b) = (at(self.me)?, at(j)?);
        Some(((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt())
    }

    /// The medium's verdict on j's message of tick m, counted.
    fn judge(
        &mut self,
        j: usize,
        m: u64,
        times: (u64, u64),
        distance: Option<f64>,
    ) -> Option<Fate> {
        if self.faults.cutting(m, j, self.me).is_some() {
            // Cut before the air: the channel steps over this tick when it next judges one.
            self.stats.count(&self.names[j], |c| {
                c.offered += 1;
                c.cut_by_fault += 1;
            });
            return Some(Fate::Dropped(DropCause::Cut));
        }
        let plan = &self.plan;
        let me = self.me;
        let fate = self.channels[j].send(m, times, &|k| plan.params(k, j, me), distance)?;
        let name = &self.names[j];
        self.stats.count(name, |c| {
            c.offered += 1;
            match fate {
                Fate::Delivered { .. } => c.delivered += 1,
                Fate::Dropped(DropCause::Loss) => c.lost += 1,
                Fate::Dropped(DropCause::RateLimit) => c.rate_limited += 1,
                Fate::Dropped(DropCause::Range) => c.out_of_range += 1,
                Fate::Dropped(DropCause::Cut) => c.cut_by_fault += 1,
            }
        });
        Some(fate)
    }

    /// Lockstep: j's message of tick m (after [`Medium::ready`]) goes out over the link.
    pub fn send_lockstep(
        &mut self,
        j: usize,
        m: u64,
        position: Option<[f64; 2]>,
        exp: &Experiment,
    ) {
        let clock = exp.lockstep_clock();
        let times = (clock.stamp_ns(m.saturating_sub(1)), clock.stamp_ns(m));
        let distance = self.distance(j, Some(m));
        let Some(Fate::Delivered { delay_ns }) = self.judge(j, m, times, distance) else { return };
        // The fewest ticks s whose clock time covers the delay: it is used at tick m + 1 + s.
        let mut s = 0;
        while clock.stamp_ns(m + s).saturating_sub(clock.stamp_ns(m)) < delay_ns {
            s += 1;
        }
        if s > 0 {
            self.stats.count(&self.names[j], |c| c.delayed += 1);
        }
        self.lockstep_flights[j].push(Flight { arrival: m + 1 + s, sent: m, position });
    }

    /// Lockstep: the newest of j's messages that has arrived by tick k, if it arrived within
    /// the hold time; None = the link delivered nothing usable (a_ij = 0 this tick).
    pub fn heard_lockstep(&mut self, j: usize, k: u64, exp: &Experiment) -> Option<Arrived<u64>> {
        let flights = std::mem::take(&mut self.lockstep_flights[j]);
        let (arrived, waiting): (Vec<_>, Vec<_>) =
            flights.into_iter().partition(|f| f.arrival <= k);
        self.lockstep_flights[j] = waiting;
        for f in arrived {
            let newest = &mut self.lockstep_newest[j];
            if newest.is_some_and(|n| n.sent >= f.sent) {
                self.stats.count(&self.names[j], |c| c.overtaken += 1);
                continue;
            }
            *newest = Some(Arrived { sent: f.sent, position: f.position, arrival: f.arrival });
        }
        let newest = self.lockstep_newest[j]?;
        let clock = exp.lockstep_clock();
        let age_ns = clock.stamp_ns(k).saturating_sub(clock.stamp_ns(newest.arrival));
        (age_ns <= self.hold_ns).then_some(newest)
    }

    /// Lockstep: forgets the positions tick k no longer needs.
    pub fn prune(&mut self, k: u64) {
        for p in &mut self.positions {
            *p = p.split_off(&k);
        }
    }

    /// Realtime: j's message of tick k, arrived now; tick_s is the run's tick length.
    /// Returns whether the medium delivers it (it is then held for its delay).
    pub fn send_realtime(
        &mut self,
        j: usize,
        k: u64,
        position: Option<[f64; 2]>,
        tick_s: f64,
        now: Instant,
    ) -> bool {
        let tick_ns = (tick_s * 1e9).round() as u64;
        let times = (k.saturating_sub(1) * tick_ns, k * tick_ns);
        let distance = self.distance(j, None);
        match self.judge(j, k, times, distance) {
            Some(Fate::Delivered { delay_ns }) => {
                if delay_ns >= tick_ns {
                    self.stats.count(&self.names[j], |c| c.delayed += 1);
                }
                let arrival = now + Duration::from_nanos(delay_ns);
                self.realtime_flights[j].push(Flight { arrival, sent: k, position });
                true
            }
            // A tick judged already (a duplicate, or older than one judged) counts as stale
            // where the links look at it; one the medium dropped is gone.
            Some(Fate::Dropped(_)) => false,
            None => false,
        }
    }

    /// Realtime: the messages whose delay has passed by `now`, in the order they arrive.
    pub fn released(&mut self, now: Instant) -> Vec<(usize, Arrived<Instant>)> {
        let mut out = Vec::new();
        for (j, flights) in self.realtime_flights.iter_mut().enumerate() {
            let (due, waiting): (Vec<_>, Vec<_>) =
                std::mem::take(flights).into_iter().partition(|f| f.arrival <= now);
            *flights = waiting;
            out.extend(
                due.into_iter().map(|f| {
                    (j, Arrived { sent: f.sent, position: f.position, arrival: f.arrival })
                }),
            );
        }
        out.sort_by_key(|(_, a)| a.arrival);
        out
    }
}
