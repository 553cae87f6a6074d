//! The communication graph in the report: what σ(t) was, how connected (λ₂, components), whether
//! each agent used the graph in force, and how far the team was from agreement inside each
//! connected component — the measure that matters when the graph splits.

use super::RobotInfo;
use super::rows::{Indexed, consensus_errors};
use advswarm_experiment::runlog::LogRow;
use advswarm_experiment::summary::{FollowSummary, SegmentSummary, TopologySummary};
use advswarm_experiment::topology::Schedule;
use nalgebra::Vector2;

/// Run time of each tick, from robot 1's rows.
fn tick_time(index: &Indexed, k: u64) -> Option<f64> {
    let rows = index.per_robot.first()?;
    rows.range(k..).next().map(|(_, r)| r.t).filter(|t| t.is_finite())
}

/// RMS over robots of the truth consensus error inside each component (`labels`, as from
/// [`advswarm_experiment::topology::Graph::components`]) at one tick; None where a truth is missing.
pub(super) fn component_consensus(
    labels: &[usize],
    robots: &[RobotInfo],
    rows: &[&LogRow],
) -> Option<f64> {
    let truth: Option<Vec<Vector2<f64>>> =
        rows.iter().map(|r| Some(Vector2::new(r.truth.x?, r.truth.y?))).collect();
    let truth = truth?;
    let mut sum = 0.0;
    for c in 0..=labels.iter().copied().max()? {
        let members: Vec<usize> =
            (0..robots.len()).filter(|&i| labels.get(i) == Some(&c)).collect();
        let p: Vec<Vector2<f64>> = members.iter().map(|&i| truth[i]).collect();
        let info: Vec<RobotInfo> = members.iter().map(|&i| robots[i].clone()).collect();
        sum += consensus_errors(&p, &info).iter().map(|e| e.norm_squared()).sum::<f64>();
    }
    Some((sum / robots.len().max(1) as f64).sqrt())
}

/// The rows of every robot at tick k, or None if one is missing.
pub(super) fn rows_at<'a>(index: &Indexed<'a>, k: u64) -> Option<Vec<&'a LogRow>> {
    index.per_robot.iter().map(|m| m.get(&k).copied()).collect()
}

/// The topology part of the summary; None without a schedule.
pub(super) fn summarize(
    schedule: Option<&Schedule>,
    robots: &[RobotInfo],
    index: &Indexed,
) -> Option<TopologySummary> {
    let schedule = schedule?;
    let segs = schedule.segments();
    let last_tick =
        index.per_robot.iter().filter_map(|m| m.keys().next_back()).max().copied().unwrap_or(0);
    let mut segments = Vec::new();
    for (s, seg) in segs.iter().enumerate() {
        let end =
            segs.get(s + 1).map_or(last_tick, |n| n.from_tick.saturating_sub(1)).min(last_tick);
        let labels = seg.graph.components();
        let consensus = (seg.from_tick..=end).rev().take(50).find_map(|k| {
            rows_at(index, k).and_then(|rows| component_consensus(&labels, robots, &rows))
        });
        segments.push(SegmentSummary {
            from_tick: seg.from_tick,
            from_t_s: tick_time(index, seg.from_tick),
            edges: seg.graph.edges().len(),
            components: seg.graph.component_count(),
            lambda2: seg.graph.lambda2(),
            component_consensus_end_m: consensus.filter(|v| v.is_finite()),
        });
    }
    let per_robot = robots
        .iter()
        .zip(&index.per_robot)
        .map(|(info, rows)| {
            let (mut on, mut off, mut none) = (0, 0, 0);
            for (k, row) in rows {
                match (row.links.topology_tick, schedule.at(*k)) {
                    (None, _) => none += 1,
                    (Some(t), Some(seg)) if t == seg.from_tick => on += 1,
                    _ => off += 1,
                }
            }
            let lag = segs
                .iter()
                .skip(1)
                .filter_map(|seg| {
                    rows.range(seg.from_tick..)
                        .find(|(_, r)| r.links.topology_tick.is_some_and(|t| t >= seg.from_tick))
                        .map(|(k, _)| k - seg.from_tick)
                })
                .max();
            FollowSummary {
                name: info.name.clone(),
                on_schedule: on,
                off_schedule: off,
                without_graph: none,
                max_switch_lag_ticks: lag,
            }
        })
        .collect();
    let min_lambda2 = segments.iter().map(|s| s.lambda2).fold(f64::INFINITY, f64::min);
    Some(TopologySummary {
        segments,
        min_lambda2: if min_lambda2.is_finite() { min_lambda2 } else { 0.0 },
        per_robot,
    })
}
