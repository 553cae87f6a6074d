//! `graph.csv`: per tick, the communication graph as configured (σ(t)) and as it delivered —
//! a_ij^eff = a_ij^σ(t) where robot i's log says it heard robot j that tick, 0 where the link
//! lost, delayed past use, or cut the message — with the measures consensus depends on: λ₂ of
//! each, the delivered graph's components, whether the union of the delivered graphs over the
//! last window has a spanning tree (joint connectivity, which switching-graph consensus needs),
//! and the formation disagreement on ground truth.

use super::LogRow;
use crate::Experiment;
use crate::topology::Graph;
use serde::{Deserialize, Serialize};

/// One tick of `graph.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraphRow {
    /// Tick k.
    pub tick: u64,
    /// Time of the tick, s.
    pub t: f64,
    /// Directed links the graph of σ(t) gives (a_ij > 0, i ≠ j).
    pub configured_links: u32,
    /// Directed links that delivered: robot i heard robot j, a_ij > 0.
    pub delivered_links: u32,
    /// λ₂ of the graph of σ(t) (of (A + Aᵀ)/2). After a `[[faults]]` crash, this, λ₂ of the
    /// delivered graph and its components are the surviving robots' (the crashed one is no
    /// vertex any more); the link counts keep every robot.
    pub lambda2_configured: f64,
    /// λ₂ of the delivered graph; 0 exactly when it is disconnected.
    pub lambda2_delivered: f64,
    /// Connected components of the delivered graph.
    pub components: u32,
    /// The union of the delivered graphs over the last window (ticks k − W + 1 … k) is
    /// connected: it has a spanning tree.
    pub jointly_connected: bool,
    /// Σ over robot pairs of ‖(x_i − p*_i) − (x_j − p*_j)‖² on the true x-y positions, m²,
    /// over the robots whose agents run this tick (a crashed or paused one of `[[faults]]` is
    /// left out); empty when one of those has no truth this tick.
    pub disagreement_m2: Option<f64>,
    /// How many robots `disagreement_m2` is over.
    pub disagreement_robots: u32,
    /// The `[[faults]]` in force (`partition[0] isolate[2]`), empty for none.
    pub faults: String,
}

/// λ₂ of both graphs as last computed: for the members (crashed robots, σ(t)'s segment) and
/// the delivered links they were computed for.
type Lambda2Cache = ((usize, u64), Vec<bool>, f64, f64);

/// The rows of `graph.csv` from the joined log (sorted by tick, as `log.csv` is), with a joint
/// connectivity window of `window_ticks` (≥ 1).
pub fn graph_rows(exp: &Experiment, rows: &[LogRow], window_ticks: u64) -> Vec<GraphRow> {
    let n = exp.robots.len();
    let window = window_ticks.max(1) as usize;
    let mut out = Vec::new();
    // Ticks delivered per directed link over the window, and the window's graphs.
    let mut in_window = vec![0u32; n * n];
    let mut recent: std::collections::VecDeque<Vec<bool>> = std::collections::VecDeque::new();
    // λ₂ is an eigenproblem of size n: computed again only when σ(t)'s segment or the delivered
    // links change, which on most ticks they do not.
    let mut cache: Option<Lambda2Cache> = None;
    let mut start = 0;
    while start < rows.len() {
        let k = rows[start].tick;
        let end = start + rows[start..].iter().take_while(|r| r.tick == k).count();
        let tick_rows = &rows[start..end];
        start = end;
        let Some(segment) = exp.schedule().at(k) else { continue };
        let configured = &segment.graph;
        let mut delivered = vec![false; n * n];
        for row in tick_rows {
            let Some(i) = exp.robot_index(&row.robot) else { continue };
            for h in &row.links.heard {
                if let Some(j) = exp.robot_index(&h.robot)
                    && configured.weight(i, j) > 0.0
                {
                    delivered[i * n + j] = true;
                }
            }
        }
        // A crashed robot is no member any more: both graphs are the survivors'.
        let crashed: Vec<bool> =
            (0..n).map(|i| exp.fault_plan().crash_tick(i).is_some_and(|c| k >= c)).collect();
        let members = (crashed.iter().filter(|c| **c).count(), segment.from_tick);
        let kept = configured.keep(|i, j| delivered[i * n + j]).without(&crashed);
        let (l2, l2_configured) = match &cache {
            Some((from, d, l2, l2c)) if *from == members && *d == delivered => (*l2, *l2c),
            Some((from, _, _, l2c)) if *from == members => (kept.lambda2(), *l2c),
            _ => (kept.lambda2(), configured.without(&crashed).lambda2()),
        };
        cache = Some((members, delivered.clone(), l2, l2_configured));
        for (c, &d) in in_window.iter_mut().zip(&delivered) {
            *c += u32::from(d);
        }
        recent.push_back(delivered.clone());
        if recent.len() > window
            && let Some(old) = recent.pop_front()
        {
            for (c, &d) in in_window.iter_mut().zip(&old) {
                *c -= u32::from(d);
            }
        }
        let union = Graph::complete(n).keep(|i, j| in_window[i * n + j] > 0);
        let t = tick_rows[0].t;
        out.push(GraphRow {
            tick: k,
            t,
            configured_links: count(configured.flat().iter().map(|w| *w > 0.0)),
            delivered_links: count(delivered.iter().copied()),
            lambda2_configured: l2_configured,
            lambda2_delivered: l2,
            components: u32::try_from(kept.component_count()).unwrap_or(u32::MAX),
            jointly_connected: n < 2 || union.component_count() == 1,
            disagreement_m2: disagreement(exp, k, tick_rows),
            disagreement_robots: count((0..n).map(|i| !exp.fault_plan().silent(k, i))),
            faults: {
                let names: Vec<&str> =
                    exp.fault_plan().active(k).map(|f| f.name.as_str()).collect();
                names.join(" ")
            },
        });
    }
    out
}

fn count(it: impl Iterator<Item = bool>) -> u32 {
    u32::try_from(it.filter(|b| *b).count()).unwrap_or(u32::MAX)
}

/// Σ_{i<j} ‖(x_i − p*_i) − (x_j − p*_j)‖² on truth over the robots whose agents run at tick
/// k, when every one of them has it.
fn disagreement(exp: &Experiment, k: u64, tick_rows: &[LogRow]) -> Option<f64> {
    let n = exp.robots.len();
    let mut e = vec![None; n];
    for row in tick_rows {
        let i = exp.robot_index(&row.robot)?;
        let p = exp.robots[i].offset;
        e[i] = Some([row.truth.x? - p[0], row.truth.y? - p[1]]);
    }
    let e: Vec<[f64; 2]> = e
        .into_iter()
        .enumerate()
        .filter(|(i, _)| !exp.fault_plan().silent(k, *i))
        .map(|(_, e)| e)
        .collect::<Option<_>>()?;
    let n = e.len();
    let mut sum = 0.0;
    for i in 0..n {
        for j in i + 1..n {
            sum += (e[i][0] - e[j][0]).powi(2) + (e[i][1] - e[j][1]).powi(2);
        }
    }
    Some(sum)
}

/// How long the formation took to converge again after one event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reconvergence {
    /// What happened: `topology switch`, `links switch`, `partition[0] healed`.
    pub event: String,
    /// Its tick.
    pub tick: u64,
    /// Its time, s.
    pub t: f64,
    /// When the per-pair RMS disagreement was first at most `[topology] converged_m` again, s;
    /// empty when it never was before the run ended (or the next event).
    pub converged_at_s: Option<f64>,
    /// `converged_at_s − t`, s.
    pub took_s: Option<f64>,
}

/// After each switch of σ(t), each switch of `[network.links]`'s schedule and each fault's end,
/// the time until the RMS over robot pairs of the formation disagreement is at most
/// `converged_m` again (0 when it never left).
pub fn reconvergence(exp: &Experiment, graph: &[GraphRow]) -> Vec<Reconvergence> {
    let pairs = |g: &GraphRow| {
        let r = g.disagreement_robots as f64;
        (r * (r - 1.0) / 2.0).max(1.0)
    };
    let eps = exp.topology.converged_m;
    let mut events: Vec<(u64, String)> = Vec::new();
    for s in exp.schedule().segments().iter().skip(1) {
        events.push((s.from_tick, "topology switch".to_owned()));
    }
    if let Some(plan) = exp.link_plan() {
        for k in plan.switch_ticks().into_iter().skip(1) {
            events.push((k, "links switch".to_owned()));
        }
    }
    for f in &exp.fault_plan().faults {
        match f.cut {
            // A crash never heals: what the survivors do after it is the event.
            crate::faults::Cut::Crash(_) => events.push((f.from_tick, f.name.clone())),
            _ => events.push((f.until_tick, format!("{} healed", f.name))),
        }
    }
    events.sort();
    let mut out = Vec::new();
    for (i, (tick, event)) in events.iter().enumerate() {
        let Some(start) = graph.iter().position(|g| g.tick >= *tick) else { continue };
        // Up to the next event: a later switch is that event's to answer for.
        let end = events.get(i + 1).map_or(u64::MAX, |(k, _)| *k);
        let converged = graph[start..]
            .iter()
            .take_while(|g| g.tick < end)
            .find(|g| g.disagreement_m2.is_some_and(|d| (d / pairs(g)).sqrt() <= eps));
        let t = graph[start].t;
        out.push(Reconvergence {
            event: event.clone(),
            tick: *tick,
            t,
            converged_at_s: converged.map(|g| g.t),
            took_s: converged.map(|g| g.t - t),
        });
    }
    out
}
