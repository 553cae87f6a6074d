//! `summary.json`: the [`Summary`] of a run and how it is computed from the log rows.
//!
//! Conventions: every float in a [`Summary`] is finite; a statistic over no sample, or over
//! samples that are all invalid, is `None` (JSON `null`), never NaN (serde_json would write NaN
//! as `null` into a field that then cannot be read back as a number). Time filters use t ≥
//! `rms_from_s`. Pair and team metrics match rows by tick; on ground truth they match the
//! truth by tick (`coverage::TruthIndex`), so a robot whose agent stopped still counts there.

use super::coverage::{self, TruthAt, TruthIndex};
use super::rows::{
    Indexed, consensus_errors, effective_rms_from, est_xy, non_finite_values, pair_samples,
    truth_xy,
};
use super::{ReportInput, RobotInfo};
use advswarm_agent::metrics::{CovarianceStats, FormationRms, FormationRmsConfig, IterationTimes};
use advswarm_experiment::runlog::LogRow;
use advswarm_experiment::summary::{
    ConsensusSummary, CovarianceReport, DataQuality, FormationReport, IterationSummary,
    LogCoverage, Measurements, ObservabilityReport, PNormSummary, PairSummary, PositionError,
    RobotSummary, Summary, TimingReport, pair_key,
};
use nalgebra::Vector2;
use std::collections::{BTreeMap, BTreeSet};

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn finite_pair(v: [f64; 2]) -> Option<[f64; 2]> {
    v.iter().all(|c| c.is_finite()).then_some(v)
}

fn p_norm_summary(stats: &CovarianceStats) -> PNormSummary {
    let cov = stats.summary();
    PNormSummary {
        sup: cov.sup,
        sum: (cov.count > 0).then_some(cov.sum).and_then(finite),
        count: cov.count,
        invalid: cov.invalid,
    }
}

fn rms_config(t_start_s: f64) -> FormationRmsConfig {
    FormationRmsConfig { t_start_s, desired_offset_21: [0.0, 0.0] }
}

fn robot_summary(info: &RobotInfo, rows: &BTreeMap<u64, &LogRow>, t_start_s: f64) -> RobotSummary {
    let mut covariance = CovarianceStats::new();
    // The second window of the P metrics: from the first associated position on.
    let first_fix = rows.iter().find(|(_, r)| r.association.accepted).map(|(&tick, _)| tick);
    let mut from_fix = CovarianceStats::new();
    let mut times = IterationTimes::new();
    // Errors are formed here (p̂ − p), so the accumulators' own p* is zero.
    let mut err_xy = FormationRms::new(rms_config(t_start_s));
    // 3-D through the same accumulator: ‖(e_x, ‖(e_y, e_z)‖)‖ = ‖e‖.
    let mut err_xyz = FormationRms::new(rms_config(t_start_s));
    let (mut missed, mut pd_losses, mut truth_missing, mut non_finite) = (0, 0, 0, 0);
    let (mut candidates, mut rejected, mut stale) = (0u64, 0u64, 0u64);
    let (mut nis_sum, mut nis_samples) = (0.0, 0usize);
    let (mut obs_final, mut obs_min) = (None, None::<f64>);
    for (&tick, row) in rows {
        non_finite += non_finite_values(row);
        missed += usize::from(!row.association.accepted);
        pd_losses += usize::from(!row.uncertainty.positive_definite);
        candidates += u64::from(row.association.candidates);
        rejected += u64::from(row.association.rejected);
        stale += u64::from(row.links.stale);
        covariance.push(tick, row.uncertainty.norm2);
        if first_fix.is_some_and(|f| tick >= f) {
            from_fix.push(tick, row.uncertainty.norm2);
        }
        // µs go in as they are: the accumulator's statistics do not depend on the unit.
        times.push(row.iter_us);
        if row.association.accepted
            && let Some(nis) = row.association.nis.filter(|v| v.is_finite())
        {
            nis_sum += nis;
            nis_samples += 1;
        }
        if row.uncertainty.obs_ratio.is_finite() {
            obs_final = Some(row.uncertainty.obs_ratio);
            obs_min = Some(
                obs_min.map_or(row.uncertainty.obs_ratio, |m| m.min(row.uncertainty.obs_ratio)),
            );
        }
        match truth_xy(row) {
            None => truth_missing += 1,
            Some(p) => {
                let e = est_xy(row) - p;
                err_xy.push_error(row.t, &e);
                if let Some(z) = row.truth.z {
                    let ez = row.estimate.z - z;
                    err_xyz.push_error(row.t, &Vector2::new(e.x, e.y.hypot(ez)));
                }
            }
        }
    }
    let n = rows.len();
    RobotSummary {
        name: info.name.clone(),
        offset_m: finite_pair(info.offset),
        log: LogCoverage {
            ticks_logged: n,
            first_tick: rows.keys().next().copied(),
            last_tick: rows.keys().next_back().copied(),
            non_finite_values: non_finite,
        },
        measurements: Measurements {
            missed,
            missed_rate: (n > 0).then(|| missed as f64 / n as f64),
            first_fix_tick: first_fix,
            nis_mean: (nis_samples > 0).then(|| nis_sum / nis_samples as f64).and_then(finite),
            nis_samples,
            candidates_total: candidates,
            rejected_total: rejected,
        },
        covariance: CovarianceReport {
            p_norm: p_norm_summary(&covariance),
            p_norm_from_fix: p_norm_summary(&from_fix),
            positive_definite_losses: pd_losses,
        },
        observability: ObservabilityReport { obs_ratio_final: obs_final, obs_ratio_min: obs_min },
        timing: TimingReport {
            iteration_us: times
                .summary()
                .map(|s| IterationSummary {
                    count: s.count,
                    mean: s.mean_s,
                    min: s.min_s,
                    max: s.max_s,
                    p50: s.median_s,
                    p99: s.p99_s,
                })
                .filter(|s| [s.mean, s.min, s.max, s.p50, s.p99].iter().all(|v| v.is_finite())),
            iteration_invalid: times.invalid(),
        },
        neighbours_stale_total: stale,
        position_error: PositionError {
            rms_xyz_m: err_xyz.rms(),
            rms_xy_m: err_xy.rms(),
            samples: err_xy.samples(),
            before_start: err_xy.before_start(),
            truth_missing,
            invalid: err_xy.invalid(),
        },
    }
}

fn pair_summary(
    reference: (&RobotInfo, &BTreeMap<u64, &LogRow>, &BTreeMap<u64, TruthAt>),
    other: (&RobotInfo, &BTreeMap<u64, &LogRow>, &BTreeMap<u64, TruthAt>),
    t_start_s: f64,
    within: u64,
) -> PairSummary {
    let desired = Vector2::from(other.0.offset) - Vector2::from(reference.0.offset);
    let (samples, unpaired) = pair_samples(reference.1, other.1, desired, within);
    let mut est = FormationRms::new(rms_config(t_start_s));
    for s in &samples {
        est.push_error(s.t, &s.est);
    }
    let truth_missing = samples.iter().filter(|s| s.truth.is_none()).count();
    let mut truth = FormationRms::new(rms_config(t_start_s));
    let mut truth_ticks = 0;
    for (tick, p1) in reference.2 {
        let Some(pi) = other.2.get(tick) else { continue };
        truth_ticks += 1;
        truth.push_error(p1.t, &((pi.xy - p1.xy) - desired));
    }
    PairSummary {
        robot: other.0.name.clone(),
        reference: reference.0.name.clone(),
        desired_offset_m: finite_pair([desired.x, desired.y]),
        paired_ticks: samples.len(),
        unpaired_ticks: unpaired,
        estimate: est.summary(),
        truth: (truth_ticks > 0).then(|| truth.summary()),
        truth_ticks,
        truth_missing,
    }
}

fn consensus_summary(
    robots: &[RobotInfo],
    index: &Indexed,
    truth_index: &TruthIndex,
    t_start_s: f64,
) -> Option<ConsensusSummary> {
    if robots.len() < 2 {
        return None;
    }
    let all_ticks: BTreeSet<u64> = index.per_robot.iter().flat_map(|m| m.keys().copied()).collect();
    let mut est = FormationRms::new(rms_config(t_start_s));
    let mut complete = 0;
    for tick in &all_ticks {
        let Some(rows) =
            index.per_robot.iter().map(|m| m.get(tick).copied()).collect::<Option<Vec<_>>>()
        else {
            continue;
        };
        complete += 1;
        let t = rows[0].t;
        let est_p: Vec<_> = rows.iter().map(|r| est_xy(r)).collect();
        for e in consensus_errors(&est_p, robots) {
            est.push_error(t, &e);
        }
    }
    // Complete ticks without the truth of every robot (the ticks of truth are another set).
    let truth_of = |tick: &u64| {
        truth_index.per_robot.iter().map(|m| m.get(tick).copied()).collect::<Option<Vec<_>>>()
    };
    let truth_missing = all_ticks
        .iter()
        .filter(|k| index.per_robot.iter().all(|m| m.contains_key(k)) && truth_of(k).is_none())
        .count();
    let mut truth = FormationRms::new(rms_config(t_start_s));
    let mut truth_ticks = 0;
    for tick in truth_index.per_robot.first().into_iter().flat_map(|m| m.keys()) {
        let Some(at) = truth_of(tick) else { continue };
        truth_ticks += 1;
        let true_p: Vec<_> = at.iter().map(|a| a.xy).collect();
        for e in consensus_errors(&true_p, robots) {
            truth.push_error(at[0].t, &e);
        }
    }
    Some(ConsensusSummary {
        complete_ticks: complete,
        incomplete_ticks: all_ticks.len() - complete,
        estimate: est.summary(),
        truth: (truth_ticks > 0).then(|| truth.summary()),
        truth_ticks,
        truth_missing,
    })
}

pub(super) fn summarize(input: &ReportInput) -> Summary {
    let t_start_s = effective_rms_from(input.rms_from_s);
    let index = Indexed::new(input.robots, input.rows);
    let truth = TruthIndex::new(input.robots, &index, input.truth);
    let per_robot: Vec<RobotSummary> = input
        .robots
        .iter()
        .zip(&index.per_robot)
        .map(|(info, rows)| robot_summary(info, rows, t_start_s))
        .collect();
    let kept = || index.per_robot.iter().flat_map(|m| m.values());
    let ticks = kept().map(|r| r.tick.saturating_add(1)).max().unwrap_or(0);
    let duration_s = kept().map(|r| r.t).filter(|t| t.is_finite()).reduce(f64::max);

    let mut pairs = BTreeMap::new();
    if let Some((first, rest)) = input.robots.split_first() {
        for (i, info) in rest.iter().enumerate() {
            let pair = pair_summary(
                (first, &index.per_robot[0], &truth.per_robot[0]),
                (info, &index.per_robot[i + 1], &truth.per_robot[i + 1]),
                t_start_s,
                input.frame_ticks,
            );
            pairs.insert(pair_key(&info.name, &first.name), pair);
        }
    }
    let missing =
        coverage::missing(input.robots, &index, &truth, input.expected_ticks, input.frame_ticks);

    Summary {
        experiment: input.experiment.to_owned(),
        description: input.description.to_owned(),
        config: input.config_path.to_owned(),
        seed: input.seed,
        clock: input.clock.to_owned(),
        bus: input.bus.to_owned(),
        robots: input.robots.iter().map(|r| r.name.clone()).collect(),
        ticks,
        duration_s,
        rms_from_s: t_start_s,
        data: DataQuality {
            rows: input.rows.len(),
            unknown_robot_rows: index.unknown_robot_rows,
            duplicate_rows: index.duplicate_rows,
            non_finite_values: per_robot.iter().map(|r| r.log.non_finite_values).sum(),
        },
        partial: !missing.is_empty() || input.run.outcome.is_failure(),
        missing,
        formation: FormationReport {
            reference: input.robots.first().map(|r| r.name.clone()),
            pairs,
            consensus: consensus_summary(input.robots, &index, &truth, t_start_s),
        },
        per_robot,
        topology: super::topology::summarize(input.schedule, input.robots, &index),
        run: input.run.clone(),
    }
}
