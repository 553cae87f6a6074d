//! What the logs of a run cover: the ground truth by (robot, tick) that the formation metrics
//! on truth are computed from, and the ticks missing from each robot's log and from the truth
//! (`summary.json` → `missing`, and `partial`).
//!
//! The truth is the simulator's (`truth.csv`), which it logs for every robot at every tick it
//! ran, whatever became of the agents: a robot whose agent died still has a true position, so
//! the formation error on truth is known at every tick the simulator ran, not only at those
//! its agent logged. Where a truth row is absent, the truth columns of the agents' rows stand
//! in (a report made from a `log.csv` alone).

use super::RobotInfo;
use super::rows::{Indexed, truth_xy};
use advswarm_experiment::runlog::TruthRow;
use advswarm_experiment::summary::{MissingLog, MissingTicks};
use nalgebra::Vector2;
use std::collections::{BTreeMap, HashMap};

/// At most this many ranges per entry of [`MissingTicks::ranges`].
const MAX_RANGES: usize = 16;

/// One robot's true x-y at one tick, and the time of that tick.
#[derive(Debug, Clone, Copy)]
pub(super) struct TruthAt {
    /// s: the agent's row's t where it logged the tick (as the metrics on estimates use),
    /// else the simulator's.
    pub t: f64,
    /// True x-y, m.
    pub xy: Vector2<f64>,
}

/// Every robot's truth by tick, robots in config order.
pub(super) struct TruthIndex {
    /// `per_robot[i]`: robot i's truth by tick.
    pub per_robot: Vec<BTreeMap<u64, TruthAt>>,
}

impl TruthIndex {
    /// The truth columns of the indexed rows, then the simulator's rows for the (robot, tick)s
    /// those lack; rows of robots not in `robots` are ignored, a repeated (robot, tick) keeps
    /// its first.
    pub fn new(robots: &[RobotInfo], index: &Indexed, truth: &[TruthRow]) -> Self {
        let mut per_robot: Vec<BTreeMap<u64, TruthAt>> = index
            .per_robot
            .iter()
            .map(|rows| {
                rows.iter()
                    .filter_map(|(&k, row)| Some((k, TruthAt { t: row.t, xy: truth_xy(row)? })))
                    .collect()
            })
            .collect();
        let mut by_name: HashMap<&str, usize> = HashMap::new();
        for (i, r) in robots.iter().enumerate() {
            by_name.entry(r.name.as_str()).or_insert(i);
        }
        for row in truth {
            if let Some(&i) = by_name.get(row.robot.as_str()) {
                let at = TruthAt { t: row.t, xy: Vector2::new(row.x, row.y) };
                per_robot[i].entry(row.tick).or_insert(at);
            }
        }
        Self { per_robot }
    }
}

/// The ticks of `0..expected` not in `have`, as ranges, leaving out runs shorter than
/// `allowed` ticks (1: every tick counts; a camera-paced log skips the ticks between its
/// frames); `None` when none is missing.
fn gaps<V>(have: &BTreeMap<u64, V>, expected: u64, allowed: u64) -> Option<(u64, Vec<[u64; 2]>)> {
    let mut count = 0;
    let mut ranges = Vec::new();
    let mut next = 0;
    let mut close = |from: u64, to: u64, ranges: &mut Vec<[u64; 2]>| {
        if from < to && to - from >= allowed.max(1) {
            count += to - from;
            if ranges.len() < MAX_RANGES {
                ranges.push([from, to - 1]);
            }
        }
    };
    for &k in have.keys().take_while(|&&k| k < expected) {
        close(next, k, &mut ranges);
        next = k + 1;
    }
    close(next, expected, &mut ranges);
    (count > 0).then_some((count, ranges))
}

/// Per robot, the ticks of an experiment of `expected` ticks that its agent log and the truth
/// lack (agents first, then truth, each in robot order). An agent's last tick alone may be
/// missing (a realtime agent can see the stop before that tick's data, as the launcher
/// allows); the simulator logs every tick. Nothing is missing when `expected` is unknown.
pub(super) fn missing(
    robots: &[RobotInfo],
    index: &Indexed,
    truth: &TruthIndex,
    expected: Option<u64>,
    frame_ticks: u64,
) -> Vec<MissingTicks> {
    let Some(expected) = expected else { return Vec::new() };
    let mut out = Vec::new();
    let entry = |log, robot: &RobotInfo, (count, ranges)| MissingTicks {
        log,
        robot: robot.name.clone(),
        count,
        ranges,
    };
    for (robot, rows) in robots.iter().zip(&index.per_robot) {
        let end = expected.saturating_sub(frame_ticks.max(1));
        let g = match robot.absent.as_slice() {
            [] => gaps(rows, end, frame_ticks),
            // The planned absences count as logged.
            absent => {
                let mut have: BTreeMap<u64, ()> = rows.keys().map(|&k| (k, ())).collect();
                for &[from, until] in absent {
                    have.extend((from..until.min(end)).map(|k| (k, ())));
                }
                gaps(&have, end, frame_ticks)
            }
        };
        if let Some(g) = g {
            out.push(entry(MissingLog::Agent, robot, g));
        }
    }
    for (robot, ticks) in robots.iter().zip(&truth.per_robot) {
        if let Some(g) = gaps(ticks, expected, 1) {
            out.push(entry(MissingLog::Truth, robot, g));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::{ReportInput, summarize, tests::row};
    use super::*;
    use advswarm_experiment::runlog::{self, LogRow};
    use advswarm_experiment::stats::RunStats;

    const DT: f64 = 0.035;

    fn truth_row(robot: &str, tick: u64, x: f64) -> TruthRow {
        let t = tick as f64 * DT;
        TruthRow { robot: robot.into(), tick, t, x, y: 0.0, z: 0.7, vx: 0.0, vy: 0.0, vz: 0.0 }
    }

    /// r1 and r2 logged for `r2_ticks` and `r1_ticks`, the simulator for 400 ticks: r2 always
    /// 0.5 m off its place in x (formation error on truth 0.5 m, consensus error 0.25 m).
    fn partial_run(r1_ticks: u64, r2_ticks: u64) -> (Vec<LogRow>, Vec<TruthRow>) {
        let truth: Vec<TruthRow> = (0..400)
            .flat_map(|k| [truth_row("r1", k, 0.0), truth_row("r2", k, -0.9 + 0.5)])
            .collect();
        let mut rows: Vec<LogRow> = (0..r1_ticks).map(|k| row("r1", k)).collect();
        rows.extend((0..r2_ticks).map(|k| row("r2", k)));
        runlog::fill_truth(&mut rows, &truth);
        (rows, truth)
    }

    fn input<'a>(
        robots: &'a [RobotInfo],
        rows: &'a [LogRow],
        truth: &'a [TruthRow],
    ) -> ReportInput<'a> {
        ReportInput {
            experiment: "exp01",
            description: "",
            config_path: "",
            seed: 1,
            clock: "realtime",
            bus: "usrpwd",
            robots,
            rows,
            truth,
            expected_ticks: Some(400),
            frame_ticks: 1,
            rms_from_s: 10.0,
            schedule: None,
            run: RunStats {
                outcome: advswarm_experiment::outcome::Outcome::Completed,
                ..RunStats::default()
            },
        }
    }

    fn robots() -> Vec<RobotInfo> {
        vec![
            RobotInfo { name: "r1".into(), offset: [0.0, 0.0], absent: Vec::new() },
            RobotInfo { name: "r2".into(), offset: [-0.9, 0.0], absent: Vec::new() },
        ]
    }

    #[test]
    fn a_robot_whose_agent_stopped_still_counts_on_truth_and_marks_the_run_partial() {
        // r2's agent logged ticks 0..100 (t < 3.5 s), all before the RMS window (t >= 10 s).
        let robots = robots();
        let (rows, truth) = partial_run(400, 100);
        let s = summarize(&input(&robots, &rows, &truth));
        let pair = s.formation.pair_of("r2").unwrap();
        assert_eq!((pair.paired_ticks, pair.estimate.rms_m), (100, None));
        let on_truth = pair.truth.unwrap();
        assert!((on_truth.rms_m.unwrap() - 0.5).abs() < 1e-12, "{on_truth:?}");
        // t = k·0.035 >= 10 s from k = 286: 114 ticks in the window.
        assert_eq!((pair.truth_ticks, on_truth.samples), (400, 114));
        let team = s.formation.consensus.unwrap();
        assert!((team.truth.unwrap().rms_m.unwrap() - 0.25).abs() < 1e-12);
        assert_eq!(team.truth_ticks, 400);
        assert!(s.partial);
        // Ticks 100..=398 (the last one, 399, is allowed to an agent).
        let want = MissingTicks {
            log: MissingLog::Agent,
            robot: "r2".into(),
            count: 299,
            ranges: vec![[100, 398]],
        };
        assert_eq!(s.missing, vec![want]);

        // Without truth.csv the truth is only where the agents logged it: r2's is all early.
        let s = summarize(&input(&robots, &rows, &[]));
        let pair = s.formation.pair_of("r2").unwrap();
        assert_eq!(pair.truth_ticks, 100);
        assert_eq!(pair.truth.unwrap().rms_m, None);
        assert!(s.missing.iter().any(|m| m.log == MissingLog::Truth && m.count == 300));
    }

    #[test]
    fn a_whole_run_is_not_partial_and_a_failed_one_is() {
        let robots = robots();
        // The agents' last tick alone may be missing.
        let (rows, truth) = partial_run(399, 400);
        let s = summarize(&input(&robots, &rows, &truth));
        assert!(!s.partial && s.missing.is_empty(), "{:?}", s.missing);
        let on_truth = s.formation.pair_of("r2").unwrap().truth.unwrap();
        assert!((on_truth.rms_m.unwrap() - 0.5).abs() < 1e-12);

        // Complete logs, but the run failed: the numbers are not the run's whole result.
        let mut failed = input(&robots, &rows, &truth);
        failed.run.outcome =
            advswarm_experiment::outcome::Outcome::Interrupted { signal: "SIGINT".into() };
        assert!(summarize(&failed).partial);

        // A hole in the truth is named too.
        let truth: Vec<TruthRow> =
            truth.into_iter().filter(|t| !(t.robot == "r1" && t.tick == 7)).collect();
        let mut rows = rows;
        runlog::fill_truth(&mut rows, &truth);
        let s = summarize(&input(&robots, &rows, &truth));
        let want = MissingTicks {
            log: MissingLog::Truth,
            robot: "r1".into(),
            count: 1,
            ranges: vec![[7, 7]],
        };
        assert_eq!((s.partial, s.missing), (true, vec![want]));
    }

    fn ticks(ks: &[u64]) -> BTreeMap<u64, ()> {
        ks.iter().map(|&k| (k, ())).collect()
    }

    #[test]
    fn gaps_are_counted_and_given_as_ranges() {
        assert_eq!(gaps(&ticks(&[0, 1, 2]), 3, 1), None);
        assert_eq!(gaps(&ticks(&[0, 1, 2, 7]), 3, 1), None, "ticks past the end do not count");
        assert_eq!(gaps(&ticks(&[1, 2, 5]), 8, 1), Some((5, vec![[0, 0], [3, 4], [6, 7]])));
        assert_eq!(gaps(&ticks(&[]), 4, 1), Some((4, vec![[0, 3]])));
        assert_eq!(gaps(&ticks(&[]), 0, 1), None);
        // Every other tick missing: all counted, the first 16 ranges given.
        let even: Vec<u64> = (0..100).map(|k| 2 * k).collect();
        let (count, ranges) = gaps(&ticks(&even), 200, 1).unwrap();
        assert_eq!((count, ranges.len(), ranges[0]), (100, MAX_RANGES, [1, 1]));
        // Frames every 2 ticks: the ticks between frames are not missing, a longer gap is, and
        // so is a run of at least the frame's ticks at the start or the end.
        assert_eq!(gaps(&ticks(&even), 200, 2), None);
        assert_eq!(gaps(&ticks(&[0, 2, 4, 9, 10]), 11, 2), Some((4, vec![[5, 8]])));
        assert_eq!(gaps(&ticks(&[3, 5]), 6, 2), Some((3, vec![[0, 2]])));
    }
}
