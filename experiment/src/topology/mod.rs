//! The communication graph a_ij^σ(t) of eq. ctrl_pr: graphs, the generators a topology section
//! can name (ring, path, star, complete), random connected switching, and the resolved schedule
//! σ(t) — a list of (first tick, graph) that the simulator publishes on `topology` and every agent
//! follows.
//!
//! Graph measures are those of the undirected graph (A + Aᵀ)/2: components (weak connectivity)
//! and the algebraic connectivity λ₂ of its Laplacian, which is 0 exactly when the graph is
//! disconnected and bounds how fast consensus converges.

mod section;

pub use section::TopologySection;

use anyhow::{bail, ensure};
use nalgebra::DMatrix;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// A named graph family over the robots in config order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Generator {
    /// i ↔ i+1 and n−1 ↔ 0.
    Ring,
    /// i ↔ i+1.
    Path,
    /// hub ↔ every other robot.
    Star,
    /// Every pair.
    Complete,
}

/// A weighted directed graph over n robots: `a[i * n + j]` is the weight robot i gives robot j.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Graph {
    n: usize,
    a: Vec<f64>,
}

impl Graph {
    /// The graph of a row-major adjacency (diagonal forced to 0); rows must be n long.
    pub fn from_rows(rows: &[Vec<f64>]) -> anyhow::Result<Graph> {
        let n = rows.len();
        let mut a = Vec::with_capacity(n * n);
        for (i, row) in rows.iter().enumerate() {
            ensure!(row.len() == n, "row {i} has {} entries for {n} robots", row.len());
            for (j, &w) in row.iter().enumerate() {
                ensure!(
                    w.is_finite() && w >= 0.0,
                    "a[{i}][{j}] = {w}: weights must be finite and >= 0"
                );
                a.push(if i == j { 0.0 } else { w });
            }
        }
        Ok(Graph { n, a })
    }

    /// A generated graph with every edge weighted `weight` (both directions).
    pub fn generate(g: Generator, n: usize, hub: usize, weight: f64) -> anyhow::Result<Graph> {
        ensure!(weight.is_finite() && weight > 0.0, "weight must be positive");
        ensure!(g != Generator::Star || hub < n, "star hub {hub} is not one of the {n} robots");
        let mut graph = Graph { n, a: vec![0.0; n * n] };
        let mut link = |i: usize, j: usize| {
            if i != j {
                graph.a[i * n + j] = weight;
                graph.a[j * n + i] = weight;
            }
        };
        match g {
            Generator::Ring | Generator::Path => {
                for i in 0..n.saturating_sub(1) {
                    link(i, i + 1);
                }
                if g == Generator::Ring && n > 2 {
                    link(n - 1, 0);
                }
            }
            Generator::Star => (0..n).for_each(|j| link(hub, j)),
            Generator::Complete => {
                for i in 0..n {
                    for j in i + 1..n {
                        link(i, j);
                    }
                }
            }
        }
        Ok(graph)
    }

    /// A random connected undirected graph: a uniformly shuffled spanning tree (so it is always
    /// connected, with no rejection loop) plus every other pair with probability `p`.
    pub fn random_connected(n: usize, p: f64, weight: f64, rng: &mut ChaCha8Rng) -> Graph {
        let mut graph = Graph { n, a: vec![0.0; n * n] };
        let mut order: Vec<usize> = (0..n).collect();
        order.shuffle(rng);
        for k in 1..n {
            let (i, j) = (order[k], order[rng.random_range(0..k)]);
            graph.a[i * n + j] = weight;
            graph.a[j * n + i] = weight;
        }
        for i in 0..n {
            for j in i + 1..n {
                if graph.a[i * n + j] == 0.0 && rng.random_bool(p) {
                    graph.a[i * n + j] = weight;
                    graph.a[j * n + i] = weight;
                }
            }
        }
        graph
    }

    /// The complete graph with unit weights.
    pub fn complete(n: usize) -> Graph {
        let a = (0..n * n).map(|x| if x / n.max(1) == x % n.max(1) { 0.0 } else { 1.0 }).collect();
        Graph { n, a }
    }

    /// Number of robots.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether the graph has no robot.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// a_ij (0 outside the graph).
    pub fn weight(&self, i: usize, j: usize) -> f64 {
        if i < self.n && j < self.n { self.a[i * self.n + j] } else { 0.0 }
    }

    /// Row-major weights.
    pub fn flat(&self) -> &[f64] {
        &self.a
    }

    /// Undirected edges {i, j}, i < j, present in either direction.
    pub fn edges(&self) -> Vec<(usize, usize)> {
        let mut e = Vec::new();
        for i in 0..self.n {
            for j in i + 1..self.n {
                if self.weight(i, j) > 0.0 || self.weight(j, i) > 0.0 {
                    e.push((i, j));
                }
            }
        }
        e
    }

    /// The graph on the vertices not `gone` (re-indexed in order), with their links.
    pub fn without(&self, gone: &[bool]) -> Graph {
        let kept: Vec<usize> =
            (0..self.n).filter(|&i| !gone.get(i).copied().unwrap_or(false)).collect();
        let a = kept.iter().flat_map(|&i| kept.iter().map(move |&j| self.weight(i, j)));
        Graph { n: kept.len(), a: a.collect() }
    }

    /// The graph with only the links `keep(i, j)` says to keep (their weights unchanged).
    pub fn keep(&self, keep: impl Fn(usize, usize) -> bool) -> Graph {
        let n = self.n;
        let a = self.a.iter().enumerate().map(|(x, &w)| if keep(x / n, x % n) { w } else { 0.0 });
        Graph { n, a: a.collect() }
    }

    /// Component label of every robot (weak connectivity), labels 0.. in order of first robot.
    pub fn components(&self) -> Vec<usize> {
        let mut label = vec![usize::MAX; self.n];
        let mut next = 0;
        for start in 0..self.n {
            if label[start] != usize::MAX {
                continue;
            }
            let mut stack = vec![start];
            label[start] = next;
            while let Some(i) = stack.pop() {
                for (j, l) in label.iter_mut().enumerate() {
                    if *l == usize::MAX && (self.weight(i, j) > 0.0 || self.weight(j, i) > 0.0) {
                        *l = next;
                        stack.push(j);
                    }
                }
            }
            next += 1;
        }
        label
    }

    /// Number of connected components.
    pub fn component_count(&self) -> usize {
        self.components().into_iter().max().map_or(0, |m| m + 1)
    }

    /// Algebraic connectivity λ₂: the second-smallest eigenvalue of the Laplacian of (A + Aᵀ)/2
    /// (0 for one robot or a disconnected graph).
    pub fn lambda2(&self) -> f64 {
        let n = self.n;
        if n < 2 {
            return 0.0;
        }
        let sym = |i: usize, j: usize| 0.5 * (self.weight(i, j) + self.weight(j, i));
        let laplacian = DMatrix::from_fn(n, n, |i, j| {
            if i == j { (0..n).map(|k| sym(i, k)).sum() } else { -sym(i, j) }
        });
        let mut eig: Vec<f64> = laplacian.symmetric_eigen().eigenvalues.iter().copied().collect();
        eig.sort_by(f64::total_cmp);
        // Round-off leaves ±1e-15 where the exact value is 0.
        if eig[1].abs() < 1e-9 { 0.0 } else { eig[1] }
    }
}

/// One segment of σ(t): `graph` holds from tick `from_tick` until the next segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    /// First tick of the segment.
    pub from_tick: u64,
    /// The graph in force.
    pub graph: Graph,
}

/// The resolved schedule σ(t): segments sorted by `from_tick`, the first at tick 0.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Schedule {
    segments: Vec<Segment>,
}

impl Schedule {
    /// A schedule from segments; the first must start at tick 0 and ticks must increase.
    pub fn new(segments: Vec<Segment>) -> anyhow::Result<Schedule> {
        let Some(first) = segments.first() else { bail!("a schedule needs a graph at tick 0") };
        ensure!(first.from_tick == 0, "the first graph must hold from tick 0");
        for w in segments.windows(2) {
            ensure!(
                w[1].from_tick > w[0].from_tick,
                "switch ticks must increase (tick {} after tick {})",
                w[1].from_tick,
                w[0].from_tick
            );
            ensure!(w[1].graph.len() == w[0].graph.len(), "every graph must have the same robots");
        }
        Ok(Schedule { segments })
    }

    /// Every segment, in order.
    pub fn segments(&self) -> &[Segment] {
        &self.segments
    }

    /// The segment in force at tick k.
    pub fn at(&self, k: u64) -> Option<&Segment> {
        let idx = self.segments.partition_point(|s| s.from_tick <= k);
        idx.checked_sub(1).map(|i| &self.segments[i])
    }

    /// Why W-MSR with `f` has no guarantee on this σ(t): the first graph that is not
    /// (f + 1, f + 1)-robust, with the two sets that show it (robots named by `names`); `None`
    /// when every graph is robust enough (or too large to check).
    pub fn wmsr_unsupported(&self, f: usize, names: &[String]) -> Option<String> {
        use advswarm_agent::coordination::{Robustness, robustness};
        let name = |ids: &[usize]| {
            ids.iter()
                .map(|&i| names.get(i).map_or("?", String::as_str))
                .collect::<Vec<_>>()
                .join(", ")
        };
        self.segments.iter().find_map(|seg| {
            let g = &seg.graph;
            match robustness(g.len(), |i, j| g.weight(i, j), f + 1, f + 1) {
                Robustness::Fails { s1, s2 } => Some(format!(
                    "W-MSR with f = {f} holds only on ({r}, {r})-robust graphs, and the graph from \
                     tick {} is not: in {{{}}} and {{{}}} no robot has {r} neighbours outside \
                     its set, so W-MSR would trim neighbours the formation needs",
                    seg.from_tick,
                    name(&s1),
                    name(&s2),
                    r = f + 1,
                )),
                _ => None,
            }
        })
    }

    /// Whether a new graph starts exactly at tick k.
    pub fn switches_at(&self, k: u64) -> bool {
        self.segments.binary_search_by_key(&k, |s| s.from_tick).is_ok()
    }
}

/// Random connected switching: a fresh random connected graph every dwell.
pub fn random_switching(
    n: usize,
    ticks: u64,
    dwell_ticks: u64,
    edge_probability: f64,
    weight: f64,
    seed: u64,
) -> anyhow::Result<Schedule> {
    ensure!(dwell_ticks > 0, "the dwell must be at least one tick");
    ensure!((0.0..=1.0).contains(&edge_probability), "edge_probability must be in [0, 1]");
    ensure!(weight.is_finite() && weight > 0.0, "weight must be positive");
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let segments = (0..ticks.div_ceil(dwell_ticks))
        .map(|s| Segment {
            from_tick: s * dwell_ticks,
            graph: Graph::random_connected(n, edge_probability, weight, &mut rng),
        })
        .collect();
    Schedule::new(segments)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn lambda2_matches_closed_forms() {
        // Path P_n: 2 − 2cos(π/n); ring C_n: 2 − 2cos(2π/n); complete K_n: n; star: 1.
        use std::f64::consts::PI;
        for n in 3..9 {
            let nf = n as f64;
            let path = Graph::generate(Generator::Path, n, 0, 1.0).unwrap();
            assert!(close(path.lambda2(), 2.0 - 2.0 * (PI / nf).cos()), "path {n}");
            let ring = Graph::generate(Generator::Ring, n, 0, 1.0).unwrap();
            assert!(close(ring.lambda2(), 2.0 - 2.0 * (2.0 * PI / nf).cos()), "ring {n}");
            let k = Graph::generate(Generator::Complete, n, 0, 1.0).unwrap();
            assert!(close(k.lambda2(), nf), "complete {n}");
            assert_eq!(Graph::complete(n), k);
            let star = Graph::generate(Generator::Star, n, n - 1, 1.0).unwrap();
            assert!(close(star.lambda2(), 1.0), "star {n}");
            // Weights scale the Laplacian.
            let heavy = Graph::generate(Generator::Ring, n, 0, 2.5).unwrap();
            assert!(close(heavy.lambda2(), 2.5 * ring.lambda2()));
        }
    }

    #[test]
    fn the_reference_five_robot_graph_is_connected() {
        // L1 of the runtime issue: A = D − L.
        let rows = vec![
            vec![0.0, 0.0, 1.0, 1.0, 1.0],
            vec![0.0, 0.0, 1.0, 0.0, 1.0],
            vec![1.0, 1.0, 0.0, 0.0, 1.0],
            vec![1.0, 0.0, 0.0, 0.0, 1.0],
            vec![1.0, 1.0, 1.0, 1.0, 0.0],
        ];
        let g = Graph::from_rows(&rows).unwrap();
        assert_eq!(g.component_count(), 1);
        assert_eq!(g.edges().len(), 7);
        // The spectrum of L1 is {0, 3 − √2, 3, 3 + √2, 5} (its characteristic polynomial factors
        // as λ(λ − 3)(λ − 5)(λ² − 6λ + 7)), so λ₂ = 3 − √2.
        assert!(close(g.lambda2(), 3.0 - 2f64.sqrt()), "{}", g.lambda2());
    }

    #[test]
    fn split_graphs_have_zero_lambda2_and_two_components() {
        let rows = vec![
            vec![0.0, 1.0, 0.0, 0.0],
            vec![1.0, 0.0, 0.0, 0.0],
            vec![0.0, 0.0, 0.0, 1.0],
            vec![0.0, 0.0, 1.0, 0.0],
        ];
        let g = Graph::from_rows(&rows).unwrap();
        assert_eq!(g.components(), vec![0, 0, 1, 1]);
        assert_eq!(g.lambda2(), 0.0);
        // A one-way edge still joins the components (weak connectivity).
        let mut one_way = rows.clone();
        one_way[1][2] = 1.0;
        assert_eq!(Graph::from_rows(&one_way).unwrap().component_count(), 1);
    }

    #[test]
    fn bad_adjacency_is_an_error_naming_the_entry() {
        let err = Graph::from_rows(&[vec![0.0, -1.0], vec![1.0, 0.0]]).unwrap_err();
        assert!(err.to_string().contains("a[0][1]"), "{err}");
        let err = Graph::from_rows(&[vec![0.0, 1.0], vec![1.0]]).unwrap_err();
        assert!(err.to_string().contains("row 1"), "{err}");
        assert!(Graph::generate(Generator::Star, 3, 3, 1.0).is_err());
        // The diagonal is dropped, not an error.
        assert_eq!(Graph::from_rows(&[vec![5.0]]).unwrap().weight(0, 0), 0.0);
    }

    #[test]
    fn random_switching_is_connected_seeded_and_switches_every_dwell() {
        let a = random_switching(20, 1000, 150, 0.05, 1.0, 7).unwrap();
        let b = random_switching(20, 1000, 150, 0.05, 1.0, 7).unwrap();
        let c = random_switching(20, 1000, 150, 0.05, 1.0, 8).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        let ticks: Vec<u64> = a.segments().iter().map(|s| s.from_tick).collect();
        assert_eq!(ticks, vec![0, 150, 300, 450, 600, 750, 900]);
        for s in a.segments() {
            assert_eq!(s.graph.component_count(), 1);
            assert!(s.graph.lambda2() > 0.0);
            assert!(s.graph.edges().len() >= 19);
            // Undirected: symmetric weights.
            for (i, j) in s.graph.edges() {
                assert_eq!(s.graph.weight(i, j), s.graph.weight(j, i));
            }
        }
        // Not all the same graph.
        assert!(a.segments().windows(2).any(|w| w[0].graph != w[1].graph));
    }

    #[test]
    fn schedule_lookup_takes_the_last_segment_at_or_before_k() {
        let g = |family| Graph::generate(family, 4, 0, 1.0).unwrap();
        let s = Schedule::new(vec![
            Segment { from_tick: 0, graph: g(Generator::Ring) },
            Segment { from_tick: 10, graph: g(Generator::Star) },
            Segment { from_tick: 20, graph: g(Generator::Path) },
        ])
        .unwrap();
        assert_eq!(s.at(0).unwrap().from_tick, 0);
        assert_eq!(s.at(9).unwrap().from_tick, 0);
        assert_eq!(s.at(10).unwrap().from_tick, 10);
        assert_eq!(s.at(10_000).unwrap().from_tick, 20);
        assert!(s.switches_at(20) && !s.switches_at(21));
        assert!(Schedule::new(vec![Segment { from_tick: 3, graph: g(Generator::Ring) }]).is_err());
    }
}
