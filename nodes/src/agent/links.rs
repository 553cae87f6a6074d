//! An agent's view of its communication links: the graph of σ(t) in force (as published on
//! `topology`, and only as the experiment's plan has it), its neighbours' states, and their
//! liveliness.
//!
//! Link semantics (eq. ctrl_pr's a_ij^σ(t)):
//! - a neighbour the graph in force does not give (a_ij = 0) is ignored, whatever arrives from it;
//! - lockstep: tick k waits for the clock of k (which names the graph's first tick), that graph,
//!   and the state of k − 1 of every neighbour it gives — so the result is bit-identical;
//! - realtime: the newest graph received holds; a neighbour whose newest state is older than the
//!   timeout is treated as a_ij = 0 and counted as *slow*; one whose liveliness token is gone is
//!   a_ij = 0 at once and counted as *gone* (it left, or the network between us failed for
//!   longer than the Zenoh lease); a neighbour whose data come back is used again, and the
//!   silence is recorded as a gap;
//! - with `[network.links]`, each message first passes the medium (`super::medium`): lost, or
//!   delivered some ticks later, so that tick k may fuse a neighbour's older state.

use super::medium::Medium;
use advswarm_agent::pipeline::NeighbourState;
use advswarm_experiment::Experiment;
use advswarm_experiment::stats::DropReason;
use advswarm_experiment::stats::Gap;
use advswarm_experiment::stats::LinkStats;
use advswarm_experiment::topology::Graph;
use advswarm_protocol::Topology;
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

#[derive(Default)]
struct Neighbour {
    /// Lockstep: states by tick (pruned behind the current tick); None = the neighbour is not
    /// localized yet (its state is the prior, not used).
    by_tick: BTreeMap<u64, Option<[f64; 2]>>,
    /// Realtime: the newest state, its tick and when it arrived.
    latest: Option<(u64, Option<[f64; 2]>, Instant)>,
    /// Liveliness: None until its token was seen or lost.
    alive: Option<bool>,
    /// Realtime: its token came back; its next state may start its ticks anew.
    rejoined: bool,
}

/// Why an input was not used.
pub type Reject = DropReason;

/// One agent's links.
pub struct Links {
    me: usize,
    names: Vec<String>,
    /// Graphs received on `topology`, in config robot order, by first tick.
    graphs: BTreeMap<u64, Graph>,
    /// The experiment's σ(t): a graph it does not have at its first tick is refused (`None`
    /// only in tests that feed graphs of their own).
    plan: Option<advswarm_experiment::topology::Schedule>,
    /// Lockstep: per tick, the first tick of the graph in force (None: no topology published,
    /// the configured σ(t) applies).
    clock_topology: BTreeMap<u64, Option<u64>>,
    neighbours: Vec<Neighbour>,
    timeout: Duration,
    /// The run's tick length, s.
    tick_s: f64,
    /// Whether each robot's state is subscribed to.
    pub subscribed: Vec<bool>,
    /// What happened, for the stats file.
    pub stats: LinkStats,
    /// `[network.links]`: the medium the neighbours' messages pass first.
    pub medium: Option<Medium>,
    /// The neighbours whose state the last tick got, each with its age in ticks (0: the state
    /// of the tick before, as without a medium).
    pub heard: Vec<(usize, u64)>,
}

/// Lockstep: what one tick gets from its neighbours.
#[derive(Debug, Default)]
pub struct TickStates {
    /// The usable states.
    pub states: Vec<NeighbourState>,
    /// Neighbours left out as not localized.
    pub unlocalized: u64,
    /// Neighbours the graph gives whose messages the medium did not deliver in time.
    pub cut: u32,
}

impl Links {
    /// Links of robot `me` of `exp`.
    ///
    /// # Errors
    /// When `agent.neighbour_timeout_s` is no duration (validation refuses that at load).
    pub fn new(exp: &Experiment, me: usize) -> anyhow::Result<Links> {
        let n = exp.robots.len();
        let timeout = advswarm_experiment::config::duration(
            "agent.neighbour_timeout_s",
            exp.agent.neighbour_timeout_s,
        )?;
        Ok(Links {
            me,
            names: exp.robots.iter().map(|r| r.name.clone()).collect(),
            graphs: BTreeMap::new(),
            plan: Some(exp.schedule().clone()),
            clock_topology: BTreeMap::new(),
            neighbours: (0..n).map(|_| Neighbour::default()).collect(),
            timeout,
            tick_s: exp.tick_s(),
            subscribed: vec![false; n],
            stats: LinkStats::default(),
            medium: Medium::new(exp, me),
            heard: Vec::new(),
        })
    }

    /// A `topology` message: stored in config order. Returns the robots it makes neighbours that
    /// are not subscribed to yet.
    pub fn on_topology(&mut self, msg: &Topology) -> Result<Vec<usize>, Reject> {
        let n = self.names.len();
        if msg.robots.len() != n {
            return Err(DropReason::TopologyMismatch);
        }
        let mut order = Vec::with_capacity(n);
        for r in &msg.robots {
            order.push(
                self.names
                    .iter()
                    .position(|name| name == r.as_str())
                    .ok_or(DropReason::TopologyMismatch)?,
            );
        }
        let mut rows = vec![vec![0.0; n]; n];
        for (a, &i) in order.iter().enumerate() {
            for (b, &j) in order.iter().enumerate() {
                rows[i][j] = msg.adjacency[a * n + b];
            }
        }
        let graph = Graph::from_rows(&rows).map_err(|_| DropReason::BadWeights)?;
        let from = msg.header.tick;
        // The plan is the authority: on an open bus anyone may publish a graph, and one that
        // σ(t) does not have at that tick would otherwise hold until the next genuine switch.
        if let Some(plan) = &self.plan
            && plan.at(from).is_none_or(|s| s.from_tick != from || s.graph != graph)
        {
            return Err(DropReason::OffPlan);
        }
        if self.graphs.get(&from) == Some(&graph) {
            return Ok(Vec::new()); // the periodic repeat of a graph we have
        }
        let new =
            (0..n).filter(|&j| graph.weight(self.me, j) > 0.0 && !self.subscribed[j]).collect();
        self.graphs.insert(from, graph);
        self.stats.graphs_received += 1;
        Ok(new)
    }

    /// Lockstep: the clock of tick k names the graph in force.
    pub fn on_clock(&mut self, k: u64, topology_tick: Option<u64>) {
        self.clock_topology.insert(k, topology_tick);
    }

    /// Liveliness of robot j changed. This robot's own token is no neighbour's: the session
    /// sees it go and come back with the router it reaches the others through, and counting it
    /// would add a departure of itself to every outage in the stats and the report.
    pub fn on_alive(&mut self, j: usize, up: bool) {
        if j == self.me {
            return;
        }
        let Some(n) = self.neighbours.get_mut(j) else { return };
        let name = &self.names[j];
        match (n.alive, up) {
            (Some(true), false) => {
                tracing::info!("neighbour {name} left (liveliness token gone)");
                *self.stats.left.entry(name.clone()).or_default() += 1;
            }
            (Some(false), true) => {
                tracing::info!("neighbour {name} is back");
                *self.stats.returned.entry(name.clone()).or_default() += 1;
                // A restarted neighbour may count its ticks from 0 again (a drone's frames):
                // its old newest tick must not make every new state look stale.
                n.rejoined = true;
            }
            _ => {}
        }
        n.alive = Some(up);
    }

    /// Lockstep: the graph tick k uses and its first tick, or None while the clock of k (or the
    /// graph it names) has not arrived. Without a published topology, the configured σ(t).
    pub fn lockstep_graph<'a>(
        &'a self,
        k: u64,
        exp: &'a Experiment,
    ) -> Option<(Option<u64>, &'a Graph)> {
        match self.clock_topology.get(&k)? {
            Some(from) => self.graphs.get(from).map(|g| (Some(*from), g)),
            None => exp.schedule().at(k).map(|s| (None, &s.graph)),
        }
    }

    /// A neighbour's state of tick k (already inside the tick window, see `inputs`). `next` is
    /// the agent's next tick.
    pub fn on_state(
        &mut self,
        j: usize,
        k: u64,
        position: Option<[f64; 2]>,
        lockstep: bool,
        next: u64,
    ) -> Result<(), Reject> {
        let n = &mut self.neighbours[j];
        if lockstep {
            if k + 1 < next {
                return Err(DropReason::StaleTick);
            }
            if n.by_tick.insert(k, position).is_some() {
                return Err(DropReason::DuplicateTick);
            }
            return Ok(());
        }
        if !n.rejoined {
            if n.latest.is_some_and(|(t, _, _)| t >= k) {
                return Err(DropReason::StaleTick);
            }
            // A bogus tick far ahead would make every later genuine state look stale.
            if n.latest.is_some_and(|(t, _, _)| k > t.saturating_add(crate::window::CLOCK_JUMP)) {
                return Err(DropReason::FutureTick);
            }
        }
        match &mut self.medium {
            // Held for its delay (or lost): the links see it when `realtime_states` releases it.
            Some(m) => {
                m.send_realtime(j, k, position, self.tick_s, Instant::now());
                Ok(())
            }
            None => {
                self.accept_realtime(j, k, position, Instant::now());
                Ok(())
            }
        }
    }

    /// Realtime: j's state of tick k is the newest, arrived `at`.
    fn accept_realtime(&mut self, j: usize, k: u64, position: Option<[f64; 2]>, at: Instant) {
        let n = &mut self.neighbours[j];
        n.rejoined = false;
        if let Some((_, _, before)) = n.latest {
            let silence = at.saturating_duration_since(before);
            if silence > self.timeout {
                self.stats.gaps.push(Gap {
                    robot: self.names[j].clone(),
                    resumed_at_s: f64::NAN, // filled by the next tick (see `stamp_gaps`)
                    duration_s: silence.as_secs_f64(),
                });
            }
        }
        n.latest = Some((k, position, at));
    }

    /// Whether robot j's agent sent nothing at tick m (`[[faults]]` crash or pause; only with
    /// faults is there a medium).
    fn silent(&self, j: usize, m: u64) -> bool {
        self.medium.as_ref().is_some_and(|md| md.faults().silent(m, j))
    }

    /// Lockstep: the first neighbour whose input tick k still lacks under `graph` (its state of
    /// k − 1, or with a range law the true positions of k − 1); a silent one lacks nothing.
    pub fn lockstep_missing(&self, k: u64, graph: &Graph) -> Option<usize> {
        if k == 0 {
            return None;
        }
        (0..self.names.len()).find(|&j| {
            graph.weight(self.me, j) > 0.0
                && !self.silent(j, k - 1)
                && (!self.neighbours[j].by_tick.contains_key(&(k - 1))
                    || self.medium.as_ref().is_some_and(|m| !m.ready(j, k - 1)))
        })
    }

    /// Lockstep: the neighbour states tick k gets under `graph`, or the first neighbour whose
    /// input is missing. Call it once per tick: the medium judges the messages of k − 1 here.
    /// `Err(None)`: the clock of k, or the graph it names, has not come.
    pub fn lockstep_states(
        &mut self,
        k: u64,
        exp: &Experiment,
    ) -> Result<TickStates, Option<usize>> {
        self.heard.clear();
        let graph = match self.clock_topology.get(&k).ok_or(None)? {
            Some(from) => self.graphs.get(from).ok_or(None)?,
            None => &exp.schedule().at(k).ok_or(None)?.graph,
        };
        if let Some(j) = self.lockstep_missing(k, graph) {
            return Err(Some(j));
        }
        let mut out = TickStates::default();
        if k == 0 {
            return Ok(out);
        }
        for j in 0..self.names.len() {
            let w = graph.weight(self.me, j);
            if w <= 0.0 {
                continue;
            }
            let silent = self.silent(j, k - 1);
            let sent = self.neighbours[j].by_tick.get(&(k - 1)).copied().flatten();
            let (position, age) = match &mut self.medium {
                None => (sent, 0),
                Some(m) => {
                    if silent {
                        // Nothing went out; an older message may still arrive or be held.
                        m.stats.count(&self.names[j], |c| c.silent += 1);
                    } else {
                        m.send_lockstep(j, k - 1, sent, exp);
                    }
                    match m.heard_lockstep(j, k, exp) {
                        Some(a) => (a.position, k - 1 - a.sent),
                        None => {
                            out.cut += 1;
                            continue;
                        }
                    }
                }
            };
            self.heard.push((j, age));
            match position {
                Some(p) => out.states.push(NeighbourState { index: j, weight: w, position: p }),
                None => out.unlocalized += 1,
            }
        }
        Ok(out)
    }

    /// Realtime: under the newest graph received, the first tick of that graph, the usable
    /// neighbour states and how many neighbours were not usable (slow + gone); `t` is the
    /// tick's run time, which dates the gaps that just ended. Older graphs are forgotten.
    pub fn realtime_states(&mut self, k: u64, t: f64) -> (Option<u64>, Vec<NeighbourState>, u32) {
        self.heard.clear();
        if let Some(m) = &mut self.medium {
            for (j, a) in m.released(Instant::now()) {
                let newer = self.neighbours[j].latest.is_none_or(|(t, _, _)| a.sent > t);
                if newer || self.neighbours[j].rejoined {
                    self.accept_realtime(j, a.sent, a.position, a.arrival);
                } else if let Some(m) = &mut self.medium {
                    m.stats.count(&self.names[j], |c| c.overtaken += 1);
                }
            }
        }
        for g in self.stats.gaps.iter_mut().rev().take_while(|g| g.resumed_at_s.is_nan()) {
            g.resumed_at_s = t;
        }
        if let Some(&newest) = self.graphs.keys().next_back() {
            self.graphs = self.graphs.split_off(&newest);
        }
        let Some((&from, graph)) = self.graphs.iter().next_back() else {
            self.stats.ticks_without_topology += 1;
            return (None, Vec::new(), 0);
        };
        let mut states = Vec::new();
        let mut unusable = 0;
        for j in 0..self.names.len() {
            let w = graph.weight(self.me, j);
            if w <= 0.0 {
                continue;
            }
            let n = &self.neighbours[j];
            if n.alive == Some(false) {
                self.stats.gone += 1;
                unusable += 1;
                continue;
            }
            match n.latest {
                Some((sent, Some(p), at)) if at.elapsed() <= self.timeout => {
                    self.heard.push((j, k.saturating_sub(sent + 1)));
                    states.push(NeighbourState { index: j, weight: w, position: p })
                }
                Some((_, None, at)) if at.elapsed() <= self.timeout => self.stats.unlocalized += 1,
                _ => {
                    self.stats.slow += 1;
                    unusable += 1;
                }
            }
        }
        (Some(from), states, unusable)
    }

    /// Lockstep: forgets what tick k no longer needs.
    pub fn prune(&mut self, k: u64) {
        if let Some(m) = &mut self.medium {
            m.prune(k);
        }
        for n in &mut self.neighbours {
            n.by_tick = n.by_tick.split_off(&k);
        }
        self.clock_topology = self.clock_topology.split_off(&(k + 1));
        // Keep the graph in force at k + 1 and every later one.
        if let Some(Some(from)) = self.clock_topology.get(&(k + 1)) {
            self.graphs = self.graphs.split_off(from);
        }
    }

    /// Lockstep: whether the clock of tick k has arrived, and if it names a graph, whether that has.
    pub fn describe_missing(&self, k: u64) -> Option<String> {
        match self.clock_topology.get(&k) {
            None => Some(format!("clock of tick {k}")),
            Some(Some(from)) if !self.graphs.contains_key(from) => {
                Some(format!("topology of tick {from}"))
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use advswarm_protocol::{Header, RobotId, SwarmName};

    /// configs/scenarios/five-drone-switching.toml: r1…r5, L1 then switches.
    fn five() -> Experiment {
        let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
            .join("configs/scenarios/five-drone-switching.toml");
        Experiment::load(&path).expect("scenario loads")
    }

    fn topology(robots: &[&str], adjacency: Vec<f64>, tick: u64) -> Topology {
        let swarm = SwarmName::new("t").unwrap();
        let ids = robots.iter().map(|r| RobotId::new(*r).unwrap()).collect();
        Topology::new(Header::new(swarm, RobotId::new("r1").unwrap(), tick, 0), ids, adjacency)
            .unwrap()
    }

    fn ring5() -> Vec<f64> {
        let g = Graph::generate(advswarm_experiment::topology::Generator::Ring, 5, 0, 1.0);
        g.unwrap().flat().to_vec()
    }

    #[test]
    fn a_robot_counts_its_neighbours_leaving_and_returning_but_not_itself() {
        let mut links = Links::new(&five(), 0).expect("links");
        links.plan = None; // graphs of the test's own
        for up in [true, false, true] {
            links.on_alive(0, up); // its own token, as its session sees it with a lost router
            links.on_alive(1, up);
        }
        assert_eq!(links.stats.left, BTreeMap::from([("r2".to_owned(), 1)]));
        assert_eq!(links.stats.returned, BTreeMap::from([("r2".to_owned(), 1)]));
    }

    #[test]
    fn a_graph_the_plan_does_not_have_at_its_tick_is_refused() {
        let exp = five();
        let mut links = Links::new(&exp, 0).expect("links");
        let names = ["r1", "r2", "r3", "r4", "r5"];
        let planned = exp.schedule().at(0).unwrap().graph.flat().to_vec();
        let heavy: Vec<f64> = planned.iter().map(|w| w * 1000.0).collect();
        assert_eq!(links.on_topology(&topology(&names, heavy, 0)), Err(DropReason::OffPlan));
        assert_eq!(
            links.on_topology(&topology(&names, planned.clone(), 1)),
            Err(DropReason::OffPlan),
            "not from its tick"
        );
        assert!(links.on_topology(&topology(&names, planned, 0)).is_ok());
        assert_eq!(links.stats.graphs_received, 1);
    }

    #[test]
    fn topologies_that_do_not_fit_the_experiment_are_rejected() {
        let exp = five();
        let mut links = Links::new(&exp, 0).expect("links");
        links.plan = None; // graphs of the test's own
        // Four robots for five; a robot the experiment does not know; a negative weight.
        assert_eq!(
            links.on_topology(&topology(&["r1", "r2", "r3", "r4"], vec![0.0; 16], 0)),
            Err(DropReason::TopologyMismatch)
        );
        assert_eq!(
            links.on_topology(&topology(&["r1", "r2", "r3", "r4", "zz"], ring5(), 0)),
            Err(DropReason::TopologyMismatch)
        );
        let mut negative = ring5();
        negative[1] = -1.0;
        assert_eq!(
            links.on_topology(&topology(&["r1", "r2", "r3", "r4", "r5"], negative, 0)),
            Err(DropReason::BadWeights)
        );
        assert_eq!(links.stats.graphs_received, 0);
    }

    #[test]
    fn a_topology_in_another_robot_order_is_mapped_to_the_config_order() {
        let exp = five();
        let mut links = Links::new(&exp, 0).expect("links");
        links.plan = None; // graphs of the test's own
        links.subscribed = vec![true; 5];
        // Listed r5…r1: row 0 of the message is r5. Give r5 → r1 weight 2 only.
        let mut a = vec![0.0; 25];
        a[4] = 2.0; // message (r5, r1)
        a[4 * 5] = 3.0; // message (r1, r5)
        links.on_topology(&topology(&["r5", "r4", "r3", "r2", "r1"], a, 7)).unwrap();
        links.on_clock(7, Some(7));
        let (from, graph) = links.lockstep_graph(7, &exp).expect("graph of tick 7");
        assert_eq!(from, Some(7));
        assert_eq!(graph.weight(4, 0), 2.0);
        assert_eq!(graph.weight(0, 4), 3.0);
        assert_eq!(graph.weight(0, 1), 0.0);
        // A repeat of the same graph is not counted again; a new robot to listen to is reported.
        assert_eq!(
            links.on_topology(&topology(
                &["r5", "r4", "r3", "r2", "r1"],
                {
                    let mut a = vec![0.0; 25];
                    a[4] = 2.0;
                    a[20] = 3.0;
                    a
                },
                7
            )),
            Ok(vec![])
        );
        assert_eq!(links.stats.graphs_received, 1);
        let mut fresh = Links::new(&exp, 0).expect("links");
        fresh.plan = None; // graphs of the test's own
        assert_eq!(
            fresh.on_topology(&topology(&["r1", "r2", "r3", "r4", "r5"], ring5(), 0)),
            Ok(vec![1, 4])
        );
    }

    #[test]
    fn lockstep_waits_for_the_clock_and_the_graph_it_names() {
        let exp = five();
        let mut links = Links::new(&exp, 0).expect("links");
        links.plan = None; // graphs of the test's own
        assert!(links.lockstep_graph(3, &exp).is_none(), "no clock of tick 3 yet");
        assert_eq!(links.describe_missing(3).as_deref(), Some("clock of tick 3"));
        links.on_clock(3, Some(0));
        assert!(links.lockstep_graph(3, &exp).is_none(), "the graph of tick 0 has not come");
        assert_eq!(links.describe_missing(3).as_deref(), Some("topology of tick 0"));
        links.on_topology(&topology(&["r1", "r2", "r3", "r4", "r5"], ring5(), 0)).unwrap();
        // Ring neighbours of r1: r2 and r5. Their states of tick 2 are needed.
        assert_eq!(links.lockstep_states(3, &exp).unwrap_err(), Some(1));
        assert_eq!(links.lockstep_states(5, &exp).unwrap_err(), None, "no clock of tick 5");
        // A clock without topology_tick: the configured σ(t) (L1: r1 listens to r3, r4, r5).
        links.on_clock(4, None);
        let (from, graph) = links.lockstep_graph(4, &exp).unwrap();
        assert_eq!(from, None);
        assert_eq!(graph.weight(0, 2), 1.0);
    }

    #[test]
    fn lockstep_states_reject_stale_and_duplicate_ticks() {
        let exp = five();
        let mut links = Links::new(&exp, 0).expect("links");
        links.plan = None; // graphs of the test's own
        let p = Some([1.0, 2.0]);
        assert_eq!(links.on_state(1, 5, p, true, 10), Err(DropReason::StaleTick));
        assert_eq!(links.on_state(1, 9, p, true, 10), Ok(()));
        assert_eq!(links.on_state(1, 9, p, true, 10), Err(DropReason::DuplicateTick));
        // Not localized: present (the tick need not wait) but not used.
        assert_eq!(links.on_state(4, 9, None, true, 10), Ok(()));
        links.on_topology(&topology(&["r1", "r2", "r3", "r4", "r5"], ring5(), 0)).unwrap();
        links.on_clock(10, Some(0));
        let got = links.lockstep_states(10, &exp).unwrap();
        assert_eq!(got.states.len(), 1);
        assert_eq!((got.states[0].index, got.states[0].position), (1, [1.0, 2.0]));
        assert_eq!((got.unlocalized, got.cut), (1, 0));
        // Without a medium every state heard is the tick before's.
        assert_eq!(links.heard, vec![(1, 0), (4, 0)]);
    }

    #[test]
    fn realtime_tells_gone_from_slow_and_records_the_gap_when_data_resume() {
        let exp = five(); // neighbour_timeout_s = 0.2
        let mut links = Links::new(&exp, 0).expect("links");
        links.plan = None; // graphs of the test's own
        let (_, states, unusable) = links.realtime_states(0, 0.0);
        assert!(states.is_empty() && unusable == 0);
        assert_eq!(links.stats.ticks_without_topology, 1);
        links.on_topology(&topology(&["r1", "r2", "r3", "r4", "r5"], ring5(), 0)).unwrap();
        links
            .on_topology(&topology(
                &["r1", "r2", "r3", "r4", "r5"],
                ring5().iter().map(|w| w * 2.0).collect(),
                40,
            ))
            .unwrap();
        links.on_alive(1, true);
        links.on_alive(4, true);
        links.on_state(1, 1, Some([0.5, 0.5]), false, 0).unwrap();
        links.on_state(4, 1, Some([0.1, 0.1]), false, 0).unwrap();
        assert_eq!(links.on_state(4, 1, Some([0.1, 0.1]), false, 0), Err(DropReason::StaleTick));
        let (from, states, unusable) = links.realtime_states(1, 1.0);
        assert_eq!(from, Some(40), "the newest graph holds");
        assert_eq!((states.len(), unusable), (2, 0));
        assert_eq!(states[0].weight, 2.0);
        // r5's token goes: gone at once; r2 goes silent: slow after the timeout.
        links.on_alive(4, false);
        std::thread::sleep(Duration::from_millis(250));
        let (_, states, unusable) = links.realtime_states(2, 1.3);
        assert_eq!((states.len(), unusable), (0, 2));
        assert_eq!((links.stats.gone, links.stats.slow), (1, 1));
        assert_eq!(links.stats.left.get("r5"), Some(&1));
        // Both come back: used again, the silence is a gap dated by the next tick.
        links.on_alive(4, true);
        links.on_state(1, 20, Some([0.5, 0.5]), false, 0).unwrap();
        links.on_state(4, 20, Some([0.1, 0.1]), false, 0).unwrap();
        let (_, states, _) = links.realtime_states(21, 1.5);
        assert_eq!(states.len(), 2);
        assert_eq!(links.stats.returned.get("r5"), Some(&1));
        assert_eq!(links.stats.gaps.len(), 2);
        assert!(links.stats.gaps.iter().all(|g| g.duration_s > 0.2 && g.resumed_at_s == 1.5));
        // The older graph is forgotten.
        assert_eq!(links.graphs.len(), 1);
    }
}
