//! A run's rows as every part of the report reads them: by robot (config order) and tick, the
//! estimate and the truth of a row in the plane, a pair's samples, the team's consensus errors.

use super::RobotInfo;
use advswarm_experiment::runlog::LogRow;
use nalgebra::Vector2;
use std::collections::btree_map::Entry;
use std::collections::{BTreeMap, HashMap};

/// The rows of the configured robots, by robot (config order) and tick.
pub(super) struct Indexed<'a> {
    /// `per_robot[i]`: robot i's rows by tick.
    pub per_robot: Vec<BTreeMap<u64, &'a LogRow>>,
    /// Rows of robots not in the config.
    pub unknown_robot_rows: usize,
    /// Repeated (robot, tick) rows.
    pub duplicate_rows: usize,
}

impl<'a> Indexed<'a> {
    /// Indexes `rows`; a robot name given twice in `robots` gets its rows at its first entry.
    pub fn new(robots: &[RobotInfo], rows: &'a [LogRow]) -> Self {
        let mut by_name: HashMap<&str, usize> = HashMap::new();
        for (i, r) in robots.iter().enumerate() {
            by_name.entry(r.name.as_str()).or_insert(i);
        }
        let mut per_robot = vec![BTreeMap::new(); robots.len()];
        let (mut unknown_robot_rows, mut duplicate_rows) = (0, 0);
        for row in rows {
            match by_name.get(row.robot.as_str()) {
                None => unknown_robot_rows += 1,
                Some(&i) => match per_robot[i].entry(row.tick) {
                    Entry::Vacant(e) => {
                        e.insert(row);
                    }
                    Entry::Occupied(_) => duplicate_rows += 1,
                },
            }
        }
        Self { per_robot, unknown_robot_rows, duplicate_rows }
    }
}

/// x-y of the estimate.
pub(super) fn est_xy(row: &LogRow) -> Vector2<f64> {
    Vector2::new(row.estimate.x, row.estimate.y)
}

/// x-y of the truth, when both are present.
pub(super) fn truth_xy(row: &LogRow) -> Option<Vector2<f64>> {
    Some(Vector2::new(row.truth.x?, row.truth.y?))
}

/// One tick of a pair (robot i, reference).
pub(super) struct PairSample {
    /// t of the reference's row, s.
    pub t: f64,
    /// (p̂_i − p̂_1) − p*_i1.
    pub est: Vector2<f64>,
    /// (p_i − p_1) − p*_i1 on truth, when both truths are present.
    pub truth: Option<Vector2<f64>>,
}

/// The per-tick formation errors of robot `other` against `reference`, in tick order, and the
/// number of rows of either left unpaired. Each reference row is paired with `other`'s row of
/// the same tick or, when robots tick on their own camera frames, its latest row of the
/// `within` ticks up to it (1: the same tick only).
pub(super) fn pair_samples(
    reference: &BTreeMap<u64, &LogRow>,
    other: &BTreeMap<u64, &LogRow>,
    desired: Vector2<f64>,
    within: u64,
) -> (Vec<PairSample>, usize) {
    let mut samples = Vec::new();
    let mut used = std::collections::BTreeSet::new();
    for (&tick, r1) in reference {
        let from = tick.saturating_sub(within.max(1) - 1);
        let Some((&k, ri)) = other.range(from..=tick).next_back() else { continue };
        used.insert(k);
        let est = (est_xy(ri) - est_xy(r1)) - desired;
        let truth = truth_xy(ri).zip(truth_xy(r1)).map(|(pi, p1)| (pi - p1) - desired);
        samples.push(PairSample { t: r1.t, est, truth });
    }
    let unpaired = (reference.len() - samples.len()) + (other.len() - used.len());
    (samples, unpaired)
}

/// The non-finite numbers of a row (each numeric column once; empty options do not count).
pub(super) fn non_finite_values(row: &LogRow) -> usize {
    let always = [
        row.t,
        row.estimate.x,
        row.estimate.y,
        row.estimate.z,
        row.estimate.vx,
        row.estimate.vy,
        row.estimate.vz,
        row.uncertainty.x,
        row.uncertainty.y,
        row.uncertainty.z,
        row.uncertainty.vx,
        row.uncertainty.vy,
        row.uncertainty.vz,
        row.uncertainty.norm2,
        row.uncertainty.obs_ratio,
        row.command.tilt_pitch,
        row.command.tilt_roll,
        row.command.vertical_speed,
        row.iter_us,
    ];
    let optional = [
        row.association.nis,
        row.truth.x,
        row.truth.y,
        row.truth.z,
        row.truth.vx,
        row.truth.vy,
        row.truth.vz,
    ];
    always.iter().chain(optional.iter().flatten()).filter(|v| !v.is_finite()).count()
}

/// The per-robot consensus errors e_i = d_i − mean_j d_j of one complete tick, in robot order.
pub(super) fn consensus_errors(
    positions: &[Vector2<f64>],
    robots: &[RobotInfo],
) -> Vec<Vector2<f64>> {
    let d: Vec<Vector2<f64>> =
        positions.iter().zip(robots).map(|(p, r)| p - Vector2::from(r.offset)).collect();
    let mean = d.iter().sum::<Vector2<f64>>() / d.len().max(1) as f64;
    d.iter().map(|di| di - mean).collect()
}

/// The t ≥ threshold actually used: a non-finite `rms_from_s` counts every sample (as in
/// [`FormationRms::new`]).
pub(super) fn effective_rms_from(rms_from_s: f64) -> f64 {
    if rms_from_s.is_finite() { rms_from_s } else { 0.0 }
}
