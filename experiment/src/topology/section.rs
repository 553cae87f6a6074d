//! `[topology]`: the communication graph a_ij^σ(t) as configured, and its resolution into the
//! [`Schedule`] the simulator publishes and the agents follow.

use crate::header::default_seed;
use crate::topology::{Generator, Graph, Schedule, Segment};
use anyhow::{Context, bail, ensure};
use serde::{Deserialize, Serialize};

/// `[topology]`: the communication graph a_ij^σ(t) — one graph from tick 0 (`adjacency` or a
/// `generator`; neither = complete), then either a `schedule` of switches or `random` switching.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopologySection {
    /// Adjacency from tick 0 (row i gives a_ij; the diagonal is ignored).
    #[serde(default)]
    pub adjacency: Vec<Vec<f64>>,
    /// A generated graph from tick 0 instead of `adjacency`.
    #[serde(default)]
    pub generator: Option<Generator>,
    /// The star generator's centre (robot index).
    #[serde(default)]
    pub hub: usize,
    /// Edge weight of generated graphs.
    #[serde(default = "default_weight")]
    pub weight: f64,
    /// Switches σ(t): from `from_tick` (or `from_s`) on, the entry's graph applies (sorted).
    #[serde(default)]
    pub schedule: Vec<TopologySwitch>,
    /// Random connected switching instead of a schedule.
    #[serde(default)]
    pub random: Option<RandomSwitching>,
    /// The formation counts as converged when the RMS over robot pairs of
    /// ‖(x_i − p*_i) − (x_j − p*_j)‖ on truth is at most this, m (default 0.1): the time to get
    /// there after each switch of σ(t) or of the links, and after each fault heals, is in
    /// `reconvergence.csv`.
    #[serde(default = "default_converged_m")]
    pub converged_m: f64,
}

fn default_converged_m() -> f64 {
    0.1
}

fn default_weight() -> f64 {
    1.0
}

impl Default for TopologySection {
    fn default() -> Self {
        Self {
            adjacency: Vec::new(),
            generator: None,
            hub: 0,
            weight: default_weight(),
            schedule: Vec::new(),
            random: None,
            converged_m: default_converged_m(),
        }
    }
}

/// One entry of the topology schedule σ(t).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TopologySwitch {
    /// First tick at which this graph holds.
    #[serde(default)]
    pub from_tick: Option<u64>,
    /// First time at which this graph holds, s (rounded to the nearest tick; exclusive with
    /// `from_tick`).
    #[serde(default)]
    pub from_s: Option<f64>,
    /// Adjacency, as in `[topology].adjacency`.
    #[serde(default)]
    pub adjacency: Vec<Vec<f64>>,
    /// A generated graph instead of `adjacency`.
    #[serde(default)]
    pub generator: Option<Generator>,
    /// The star generator's centre (robot index).
    #[serde(default)]
    pub hub: usize,
    /// Edge weight of generated graphs.
    #[serde(default = "default_weight")]
    pub weight: f64,
}

/// `[topology.random]`: a fresh random connected graph (a random spanning tree plus each other
/// pair with `edge_probability`) every dwell, from its own seed so that the graph sequence stays
/// the same when the run's seed changes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomSwitching {
    /// Ticks each graph holds.
    #[serde(default)]
    pub dwell_ticks: Option<u64>,
    /// Seconds each graph holds (exclusive with `dwell_ticks`).
    #[serde(default)]
    pub dwell_s: Option<f64>,
    /// Probability of each edge beyond the spanning tree.
    #[serde(default)]
    pub edge_probability: f64,
    /// Edge weight.
    #[serde(default = "default_weight")]
    pub weight: f64,
    /// Seed of the graph sequence.
    #[serde(default = "default_seed")]
    pub seed: u64,
}

impl TopologySection {
    /// σ(t) for `robots` robots over `ticks` ticks of `tick_s` seconds: generators and
    /// adjacencies become graphs, times become ticks, random switching becomes its graph
    /// sequence. Errors name the offending field.
    pub fn resolve_schedule(
        &self,
        robots: usize,
        ticks: u64,
        tick_s: f64,
    ) -> anyhow::Result<Schedule> {
        ensure!(
            self.converged_m.is_finite() && self.converged_m > 0.0,
            "topology.converged_m = {}: must be finite and > 0 m",
            self.converged_m
        );
        let n = robots;
        let graph = |adjacency: &Vec<Vec<f64>>, generator: Option<Generator>, hub, weight| match (
            adjacency.is_empty(),
            generator,
        ) {
            (false, Some(_)) => bail!("give either adjacency or generator, not both"),
            (false, None) => {
                ensure!(adjacency.len() == n, "{} adjacency rows for {n} robots", adjacency.len());
                Graph::from_rows(adjacency)
            }
            (true, Some(g)) => Graph::generate(g, n, hub, weight),
            (true, None) => Ok(Graph::complete(n)),
        };
        let to_tick = |s: f64| -> anyhow::Result<u64> {
            ensure!(s.is_finite() && s >= 0.0, "times must be finite and >= 0 ({s})");
            Ok((s / tick_s).round() as u64)
        };
        let first = graph(&self.adjacency, self.generator, self.hub, self.weight).context(
            if self.adjacency.is_empty() { "topology.generator" } else { "topology.adjacency" },
        )?;
        if let Some(r) = &self.random {
            ensure!(self.schedule.is_empty(), "topology: give either schedule or random, not both");
            let dwell = match (r.dwell_ticks, r.dwell_s) {
                (Some(d), None) => d,
                (None, Some(s)) => to_tick(s).context("topology.random.dwell_s")?.max(1),
                _ => bail!("topology.random: give exactly one of dwell_ticks and dwell_s"),
            };
            return crate::topology::random_switching(
                n,
                ticks,
                dwell,
                r.edge_probability,
                r.weight,
                r.seed,
            )
            .context("topology.random");
        }
        let mut segments = vec![Segment { from_tick: 0, graph: first }];
        for (s, sw) in self.schedule.iter().enumerate() {
            let from_tick = match (sw.from_tick, sw.from_s) {
                (Some(k), None) => k,
                (None, Some(t)) => {
                    to_tick(t).with_context(|| format!("topology.schedule[{s}].from_s"))?
                }
                _ => bail!("topology.schedule[{s}]: give exactly one of from_tick and from_s"),
            };
            let graph = graph(&sw.adjacency, sw.generator, sw.hub, sw.weight)
                .with_context(|| format!("topology.schedule[{s}]"))?;
            if from_tick == 0 {
                segments[0].graph = graph; // an entry at tick 0 replaces the initial graph
            } else {
                segments.push(Segment { from_tick, graph });
            }
        }
        Schedule::new(segments).context("topology.schedule (must be sorted by time)")
    }
}
