//! Tests of the run report: hand-built rows with known metrics, edge cases, and the files.

use super::rows::non_finite_values;
use super::*;
use advswarm_experiment::runlog::{
    Association, Control, Estimate, Lie, LinkUse, Truth, Uncertainty,
};
use advswarm_experiment::summary::Summary;
use serde_json::{Value, json};

const DT: f64 = 0.035;
const N: u64 = 600;
/// Ticks with t = k·DT ≥ 10 s: k ≥ 286 (286·0.035 = 10.01, 285·0.035 = 9.975).
const AFTER: usize = 314;
const BEFORE: usize = 286;

pub(super) fn row(robot: &str, tick: u64) -> LogRow {
    LogRow {
        robot: robot.to_owned(),
        tick,
        t: tick as f64 * DT,
        estimate: Estimate { z: 1.0, ..Estimate::default() },
        uncertainty: Uncertainty {
            x: 0.01,
            y: 0.01,
            z: 0.01,
            vx: 0.01,
            vy: 0.01,
            vz: 0.01,
            norm2: 0.01,
            positive_definite: true,
            obs_ratio: 1.0,
        },
        association: Association {
            accepted: true,
            accepted_box: Some(0),
            candidates: 1,
            rejected: 0,
            nis: Some(1.0),
        },
        command: Control::default(),
        links: LinkUse { used: 1, ..LinkUse::default() },
        busy: false,
        lie: Lie::default(),
        alarms: Vec::new(),
        iter_us: 20.0,
        truth: Truth::default(),
    }
}

fn robots() -> Vec<RobotInfo> {
    vec![
        RobotInfo { name: "r1".into(), offset: [0.0, 0.0], absent: Vec::new() },
        RobotInfo { name: "r2".into(), offset: [-0.9, 0.0], absent: Vec::new() },
    ]
}

fn set_truth(r: &mut LogRow, p: [f64; 3]) {
    r.truth.x = Some(p[0]);
    r.truth.y = Some(p[1]);
    r.truth.z = Some(p[2]);
    r.truth.vx = Some(0.0);
    r.truth.vy = Some(0.0);
    r.truth.vz = Some(0.0);
}

/// Two robots over 600 ticks of 0.035 s. For t ≥ 10 s:
/// - estimates: p̂_2 = p̂_1 + (p*_2 − p*_1) + (0.03, −0.04), so RMS(p*_21, p̂_21) = 0.05;
/// - truth: p_1 = p̂_1 + (0.01, 0, 0), p_2 = p_1 + (p*_2 − p*_1) + (0, 0.02, 0.03), so the truth
///   formation RMS is 0.02, r1's position error 0.01 (3-D and x-y) and r2's p̂_2 − p_2 =
///   (0.02, −0.06, −0.03): x-y sqrt(0.004), 3-D 0.07.
///
/// Before 10 s robot 2's estimate is off by 5 m in x and its truth by 3 m in x.
/// ‖P_k‖₂: r1 0.09 (P_0: 1.0), r2 0.1 + 0.001·(k mod 50) (P_0: 7.0). r2 misses every fifth tick
/// (k mod 5 = 0) and carries a bogus NIS of 1000 there; elsewhere its NIS is 2. r1's NIS is
/// 1, 3, 1, 3 … Iteration times: r1 35 µs, r2 10 + (k mod 100) µs.
fn known_rows() -> Vec<LogRow> {
    let mut rows = Vec::new();
    for k in 0..N {
        let t = k as f64 * DT;
        let early = t < 10.0;
        let p1 = [(0.3 * t).sin(), (0.3 * t).cos(), 1.0];

        let mut r1 = row("r1", k);
        (r1.estimate.x, r1.estimate.y, r1.estimate.z) = (p1[0], p1[1], p1[2]);
        set_truth(&mut r1, [p1[0] + 0.01, p1[1], p1[2]]);
        r1.uncertainty.norm2 = if k == 0 { 1.0 } else { 0.09 };
        r1.association.nis = Some(if k % 2 == 0 { 1.0 } else { 3.0 });
        r1.iter_us = 35.0;

        let mut r2 = row("r2", k);
        let shift = if early { 5.0 } else { 0.0 };
        (r2.estimate.x, r2.estimate.y, r2.estimate.z) =
            (p1[0] - 0.9 + 0.03 + shift, p1[1] - 0.04, p1[2]);
        let tshift = if early { 3.0 } else { 0.0 };
        set_truth(&mut r2, [p1[0] + 0.01 - 0.9 + tshift, p1[1] + 0.02, p1[2] + 0.03]);
        r2.uncertainty.norm2 = if k == 0 { 7.0 } else { 0.1 + 0.001 * (k % 50) as f64 };
        r2.association.accepted = k % 5 != 0;
        r2.association.nis = Some(if r2.association.accepted { 2.0 } else { 1000.0 });
        r2.association.candidates = 2;
        r2.association.rejected = u32::from(!r2.association.accepted);
        r2.iter_us = 10.0 + (k % 100) as f64;
        r2.uncertainty.obs_ratio = 1.0 - k as f64 / 1000.0;
        r2.links.stale = u32::from(k % 10 == 0);
        r2.uncertainty.positive_definite = k != 100;
        rows.push(r1);
        rows.push(r2);
    }
    rows
}

fn input<'a>(robots: &'a [RobotInfo], rows: &'a [LogRow]) -> ReportInput<'a> {
    ReportInput {
        experiment: "exp01",
        description: "no attack | baseline",
        config_path: "configs/paper/exp01.toml",
        seed: 7,
        clock: "lockstep",
        bus: "none",
        robots,
        rows,
        truth: &[],
        expected_ticks: None,
        frame_ticks: 1,
        rms_from_s: 10.0,
        schedule: None,
        run: RunStats {
            wall_s: Some(12.5),
            outcome: advswarm_experiment::outcome::Outcome::Completed,
            netlab: Some(None),
            ..RunStats::default()
        },
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
}

#[track_caller]
fn assert_close(actual: Option<f64>, expected: f64) {
    let a = actual.unwrap_or_else(|| panic!("expected {expected}, got None"));
    assert!(close(a, expected), "expected {expected}, got {a}");
}

/// Equality of two JSON trees, numbers within 1e-12 relative: serde_json's default float
/// parser (no `float_roundtrip` feature) may be an ulp off on a 17-digit number.
fn assert_json_close(a: &Value, b: &Value, path: &str) {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) if x.is_f64() || y.is_f64() => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(close(x, y), "{path}: {x} != {y}");
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{path}: lengths");
            for (i, (x, y)) in x.iter().zip(y).enumerate() {
                assert_json_close(x, y, &format!("{path}[{i}]"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            let kx: Vec<_> = x.keys().collect();
            let ky: Vec<_> = y.keys().collect();
            assert_eq!(kx, ky, "{path}: keys");
            for (k, v) in x {
                assert_json_close(v, &y[k], &format!("{path}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{path}"),
    }
}

#[test]
fn headline_numbers_of_a_known_two_robot_run() {
    let robots = robots();
    let rows = known_rows();
    let s = summarize(&input(&robots, &rows));

    assert_eq!(s.robots, ["r1", "r2"]);
    assert_eq!(s.ticks, N);
    assert_close(s.duration_s, 599.0 * DT);
    assert_eq!(s.data.rows, 1200);
    assert_eq!(
        (s.data.unknown_robot_rows, s.data.duplicate_rows, s.data.non_finite_values),
        (0, 0, 0)
    );

    let [r1, r2] = &s.per_robot[..] else { panic!("two robots") };
    assert_eq!((r1.log.ticks_logged, r2.log.ticks_logged), (600, 600));
    assert_eq!((r1.log.first_tick, r1.log.last_tick), (Some(0), Some(599)));
    assert_eq!(r1.offset_m, Some([0.0, 0.0]));
    assert_eq!(r2.offset_m, Some([-0.9, 0.0]));

    // Missed measurements.
    assert_eq!((r1.measurements.missed, r2.measurements.missed), (0, 120));
    assert_close(r1.measurements.missed_rate, 0.0);
    assert_close(r2.measurements.missed_rate, 0.2);

    // ‖P_k‖₂, k ≥ 1: r1 599·0.09; r2 599·0.1 + 0.001·Σ_{k=1}^{599}(k mod 50) = 59.9 + 14.7.
    assert_close(r1.covariance.p_norm.sup, 0.09);
    assert_close(r1.covariance.p_norm.sum, 53.91);
    assert_close(r2.covariance.p_norm.sup, 0.149);
    assert_close(r2.covariance.p_norm.sum, 74.6);
    assert_eq!((r2.covariance.p_norm.count, r2.covariance.p_norm.invalid), (599, 0));

    // NIS over accepted rows only, observability, PD losses, stale neighbours, boxes.
    assert_close(r1.measurements.nis_mean, 2.0);
    assert_eq!(r1.measurements.nis_samples, 600);
    assert_close(r2.measurements.nis_mean, 2.0);
    assert_eq!(r2.measurements.nis_samples, 480);
    assert_close(r1.observability.obs_ratio_final, 1.0);
    assert_close(r2.observability.obs_ratio_final, 0.401);
    assert_close(r2.observability.obs_ratio_min, 0.401);
    assert_eq!(
        (r1.covariance.positive_definite_losses, r2.covariance.positive_definite_losses),
        (0, 1)
    );
    assert_eq!((r1.neighbours_stale_total, r2.neighbours_stale_total), (0, 60));
    assert_eq!((r2.measurements.candidates_total, r2.measurements.rejected_total), (1200, 120));

    // Iteration times: r2 is 10..=109 µs, each value six times.
    let it1 = r1.timing.iteration_us.expect("r1 times");
    assert_eq!((it1.count, it1.mean, it1.min, it1.max), (600, 35.0, 35.0, 35.0));
    let it = r2.timing.iteration_us.expect("r2 times");
    assert_eq!(it.count, 600);
    assert_close(Some(it.mean), 59.5);
    assert_eq!((it.min, it.max), (10.0, 109.0));
    assert_close(Some(it.p50), 59.5);
    // p99 at position 0.99·599 = 593.01 of the sorted list: 108 + 0.01·(109 − 108).
    assert!((it.p99 - 108.01).abs() < 1e-9, "p99 {}", it.p99);

    // Position error against truth, t ≥ 10 s.
    assert_close(r1.position_error.rms_xy_m, 0.01);
    assert_close(r1.position_error.rms_xyz_m, 0.01);
    assert_close(r2.position_error.rms_xy_m, 0.004f64.sqrt());
    assert_close(r2.position_error.rms_xyz_m, 0.07);
    assert_eq!(r2.position_error.samples, AFTER);
    assert_eq!(r2.position_error.truth_missing, 0);

    // Formation: the pair and the team.
    assert_eq!(s.formation.reference.as_deref(), Some("r1"));
    assert_eq!(s.formation.pairs.keys().collect::<Vec<_>>(), ["r2-r1"]);
    let p = &s.formation.pairs["r2-r1"];
    assert_eq!((p.robot.as_str(), p.reference.as_str()), ("r2", "r1"));
    assert_eq!(p.desired_offset_m, Some([-0.9, 0.0]));
    assert_eq!((p.paired_ticks, p.unpaired_ticks, p.truth_missing), (600, 0, 0));
    assert_close(p.estimate.rms_m, 0.05);
    assert_eq!((p.estimate.samples, p.estimate.invalid), (AFTER, 0));
    let truth = p.truth.expect("truth present");
    assert_close(truth.rms_m, 0.02);
    let c = s.formation.consensus.as_ref().expect("two robots");
    assert_eq!((c.complete_ticks, c.incomplete_ticks, c.truth_missing), (600, 0, 0));
    // Two robots: each deviates from the team mean by half the pair error.
    assert_close(c.estimate.rms_m, 0.025);
    assert_eq!(c.estimate.samples, 2 * AFTER);
    assert_close(c.truth.and_then(|t| t.rms_m), 0.01);

    assert_eq!(s.run.wall_s, Some(12.5));
}

#[test]
fn samples_before_rms_from_are_excluded() {
    let robots = robots();
    let rows = known_rows();
    let s = summarize(&input(&robots, &rows));
    let p = &s.formation.pairs["r2-r1"];
    assert_eq!(p.estimate.before_start, BEFORE);
    assert_eq!(p.truth.unwrap().before_start, BEFORE);
    assert_eq!(s.per_robot[1].position_error.before_start, BEFORE);
    assert_close(p.estimate.rms_m, 0.05);

    // The same rows with every sample counted: the 5 m (estimate) and 3 m (truth) errors of
    // the first 10 s show.
    let mut all = input(&robots, &rows);
    all.rms_from_s = 0.0;
    let s0 = summarize(&all);
    let p0 = &s0.formation.pairs["r2-r1"];
    assert_eq!(p0.estimate.samples, 600);
    assert!(p0.estimate.rms_m.unwrap() > 3.0, "{:?}", p0.estimate.rms_m);
    assert!(p0.truth.unwrap().rms_m.unwrap() > 1.5);
    assert!(s0.per_robot[1].position_error.rms_xy_m.unwrap() > 1.0);

    // A non-finite threshold counts every sample, and is written as 0.
    let mut nan = input(&robots, &rows);
    nan.rms_from_s = f64::NAN;
    let sn = summarize(&nan);
    assert_eq!(sn.rms_from_s, 0.0);
    assert_eq!(sn.formation.pairs["r2-r1"].estimate.samples, 600);
}

#[test]
fn rows_are_matched_by_tick_not_by_position() {
    let robots = robots();
    let rows = known_rows();
    let reference = summarize(&input(&robots, &rows));

    // Any order of the rows gives the same summary.
    let mut shuffled: Vec<LogRow> = rows.iter().rev().cloned().collect();
    shuffled.rotate_left(377);
    assert_eq!(summarize(&input(&robots, &shuffled)), reference);

    // Robot 2 without rows for ticks 300..310 and robot 1 without 500: those ticks are skipped
    // and counted, the rest still match by tick (by index they would pair r2's tick k + 10
    // with r1's tick k).
    let gappy: Vec<LogRow> = rows
        .iter()
        .filter(|r| !(r.robot == "r2" && (300..310).contains(&r.tick)))
        .filter(|r| !(r.robot == "r1" && r.tick == 500))
        .cloned()
        .collect();
    let s = summarize(&input(&robots, &gappy));
    let p = &s.formation.pairs["r2-r1"];
    assert_eq!((p.paired_ticks, p.unpaired_ticks), (589, 11));
    assert_eq!(p.estimate.samples, AFTER - 11);
    assert_close(p.estimate.rms_m, 0.05);
    assert_close(p.truth.unwrap().rms_m, 0.02);
    let c = s.formation.consensus.as_ref().unwrap();
    assert_eq!((c.complete_ticks, c.incomplete_ticks), (589, 11));
    assert_close(c.estimate.rms_m, 0.025);
    assert_eq!(s.per_robot[1].log.ticks_logged, 590);
}

#[test]
fn missing_truth_is_null_in_json() {
    let robots = robots();
    let mut rows = known_rows();
    for r in &mut rows {
        (r.truth.x, r.truth.y, r.truth.z) = (None, None, None);
        (r.truth.vx, r.truth.vy, r.truth.vz) = (None, None, None);
    }
    let s = summarize(&input(&robots, &rows));
    let v = serde_json::to_value(&s).unwrap();
    let pair = &v["formation"]["pairs"]["r2-r1"];
    assert!(pair["truth"].is_null(), "{pair}");
    assert_eq!(pair["truth_missing"], json!(600));
    assert!((pair["estimate"]["rms_m"].as_f64().unwrap() - 0.05).abs() < 1e-12);
    assert!(v["formation"]["consensus"]["truth"].is_null());
    for r in 0..2 {
        let pe = &v["per_robot"][r]["position_error"];
        assert!(pe["rms_xy_m"].is_null() && pe["rms_xyz_m"].is_null(), "{pe}");
        assert_eq!(pe["truth_missing"], json!(600));
    }

    // Truth only for robot 1: still no pair truth.
    let mut half = known_rows();
    for r in half.iter_mut().filter(|r| r.robot == "r2") {
        (r.truth.x, r.truth.y, r.truth.z) = (None, None, None);
    }
    let s = summarize(&input(&robots, &half));
    assert!(s.formation.pairs["r2-r1"].truth.is_none());
    assert!(s.per_robot[0].position_error.rms_xy_m.is_some());
    assert!(s.per_robot[1].position_error.rms_xy_m.is_none());
}

#[test]
fn non_finite_values_are_skipped_and_counted() {
    let robots = robots();
    let mut rows = known_rows();
    let at = |rows: &mut Vec<LogRow>, robot: &str, tick: u64| -> usize {
        rows.iter().position(|r| r.robot == robot && r.tick == tick).unwrap()
    };
    let i = at(&mut rows, "r2", 400);
    rows[i].estimate.x = f64::NAN;
    let i = at(&mut rows, "r2", 401);
    rows[i].uncertainty.norm2 = f64::INFINITY;
    let i = at(&mut rows, "r2", 402);
    rows[i].iter_us = f64::NAN;
    let i = at(&mut rows, "r2", 403);
    rows[i].t = f64::NAN;
    let i = at(&mut rows, "r2", 404);
    assert!(rows[i].association.accepted);
    rows[i].association.nis = Some(f64::NAN);
    let i = at(&mut rows, "r2", 599);
    rows[i].uncertainty.obs_ratio = f64::NAN;
    let i = at(&mut rows, "r2", 598);
    rows[i].truth.z = Some(f64::NEG_INFINITY);
    // An all-NaN column: r1's observability ratio.
    for r in rows.iter_mut().filter(|r| r.robot == "r1") {
        r.uncertainty.obs_ratio = f64::NAN;
    }

    let s = summarize(&input(&robots, &rows));
    let r2 = &s.per_robot[1];
    assert_eq!(r2.log.non_finite_values, 7);
    assert_eq!(s.per_robot[0].log.non_finite_values, 600);
    assert_eq!(s.data.non_finite_values, 607);
    assert_eq!((r2.covariance.p_norm.count, r2.covariance.p_norm.invalid), (598, 1));
    assert_close(r2.covariance.p_norm.sup, 0.149);
    assert_close(r2.covariance.p_norm.sum, 74.6 - (0.1 + 0.001 * 1.0));
    assert_eq!((r2.timing.iteration_us.unwrap().count, r2.timing.iteration_invalid), (599, 1));
    assert_eq!(r2.measurements.nis_samples, 479);
    assert_close(r2.measurements.nis_mean, 2.0);
    assert_close(r2.observability.obs_ratio_final, 1.0 - 0.598);
    assert!(
        s.per_robot[0].observability.obs_ratio_final.is_none()
            && s.per_robot[0].observability.obs_ratio_min.is_none()
    );
    // Position error: est NaN at 400 and t NaN at 403 are invalid; -inf z at 598 only spoils 3-D.
    assert_eq!(r2.position_error.invalid, 2);
    assert_close(r2.position_error.rms_xy_m, 0.004f64.sqrt());
    assert_close(r2.position_error.rms_xyz_m, 0.07);
    // The pair takes t from robot 1, so only the NaN estimate is invalid there.
    let p = &s.formation.pairs["r2-r1"];
    assert_eq!((p.estimate.samples, p.estimate.invalid), (AFTER - 1, 1));
    assert_close(p.estimate.rms_m, 0.05);

    let text = serde_json::to_string_pretty(&s).unwrap();
    assert!(!text.contains("NaN") && !text.contains("inf"), "{text}");
    let back: Summary = serde_json::from_str(&text).expect("valid, readable JSON");
    assert_json_close(
        &serde_json::to_value(&back).unwrap(),
        &serde_json::to_value(&s).unwrap(),
        "summary",
    );

    // Everything NaN: nothing but nulls and counts.
    let mut bad = known_rows();
    for r in &mut bad {
        r.t = f64::NAN;
        r.uncertainty.norm2 = f64::NAN;
        r.iter_us = f64::NAN;
        r.estimate.x = f64::NAN;
    }
    let s = summarize(&input(&robots, &bad));
    assert!(s.duration_s.is_none());
    assert!(
        s.per_robot[0].covariance.p_norm.sup.is_none()
            && s.per_robot[0].covariance.p_norm.sum.is_none()
    );
    assert!(s.per_robot[0].timing.iteration_us.is_none());
    assert!(s.formation.pairs["r2-r1"].estimate.rms_m.is_none());
    let back: Summary = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
    assert_eq!(back.per_robot[1].log.non_finite_values, s.per_robot[1].log.non_finite_values);
}

#[test]
fn non_finite_values_counts_each_column_once() {
    let mut r = row("r1", 3);
    assert_eq!(non_finite_values(&r), 0);
    r.uncertainty.vz = f64::NAN;
    r.association.nis = Some(f64::INFINITY);
    r.truth.vy = Some(f64::NAN);
    r.command.tilt_roll = f64::NEG_INFINITY;
    assert_eq!(non_finite_values(&r), 4);
}

#[test]
fn unknown_and_duplicate_rows_are_counted() {
    let robots = robots();
    let mut rows = known_rows();
    rows.push(row("intruder", 5));
    rows.push(row("intruder", 6));
    // A second row for (r2, 450), with a huge error: the first one is kept.
    let mut dup = rows.iter().find(|r| r.robot == "r2" && r.tick == 450).unwrap().clone();
    dup.estimate.x += 100.0;
    rows.push(dup);
    let s = summarize(&input(&robots, &rows));
    assert_eq!((s.data.rows, s.data.unknown_robot_rows, s.data.duplicate_rows), (1203, 2, 1));
    assert_eq!(s.per_robot[1].log.ticks_logged, 600);
    assert_close(s.formation.pairs["r2-r1"].estimate.rms_m, 0.05);
    assert_eq!(s.ticks, N);
}

fn png_size(bytes: &[u8]) -> (u32, u32) {
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "PNG signature");
    assert_eq!(&bytes[12..16], b"IHDR");
    let w = u32::from_be_bytes(bytes[16..20].try_into().unwrap());
    let h = u32::from_be_bytes(bytes[20..24].try_into().unwrap());
    (w, h)
}

#[track_caller]
fn assert_figures(dir: &Path) {
    for name in FIGURES {
        let png = std::fs::read(dir.join(format!("plots/{name}.png"))).expect(name);
        let (w, h) = png_size(&png);
        assert!(w >= 800 && h >= 400, "{name}.png is {w}x{h}");
        let svg = std::fs::read_to_string(dir.join(format!("plots/{name}.svg"))).expect(name);
        assert!(svg.starts_with("<svg") || svg.starts_with("<?xml"), "{name}.svg: {svg:.80}");
        assert!(svg.trim_end().ends_with("</svg>"), "{name}.svg is not complete");
    }
}

#[test]
fn write_report_writes_summary_markdown_and_figures() {
    let dir = tempfile::TempDir::new().unwrap();
    let robots = robots();
    let rows = known_rows();
    let inp = input(&robots, &rows);
    let returned = write_report(dir.path(), &inp).expect("report");
    assert_eq!(returned, summarize(&inp));

    let text = std::fs::read_to_string(dir.path().join("summary.json")).unwrap();
    let parsed: Summary = serde_json::from_str(&text).expect("summary.json parses as Summary");
    assert_json_close(
        &serde_json::to_value(&parsed).unwrap(),
        &serde_json::to_value(&returned).unwrap(),
        "summary",
    );
    assert_eq!(parsed.robots, returned.robots);
    assert_eq!(parsed.formation.pairs.keys().collect::<Vec<_>>(), ["r2-r1"]);
    let raw: Value = serde_json::from_str(&text).unwrap();
    assert_eq!(raw["run"], serde_json::to_value(&inp.run).unwrap());
    assert_eq!(raw["run"]["wall_s"], json!(12.5));
    assert_eq!(raw["config"], json!("configs/paper/exp01.toml"));
    assert_eq!(raw["seed"], json!(7));
    assert!(raw["per_robot"][1]["p_norm"]["sup"].is_number());

    let md = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(md.starts_with("# exp01: no attack \\| baseline"), "{md:.200}");
    for r in &robots {
        assert!(md.contains(&format!("| {} |", r.name)), "report.md lacks robot {}", r.name);
    }
    assert!(md.contains("configs/paper/exp01.toml") && md.contains("| Seed | 7 |"));
    // The headline row of robot 2: 120 of 600 missed, sup 0.149, Σ 74.60 (the same from its
    // first fix, at k = 1), RMS 0.050 / 0.020.
    assert!(
        md.contains(
            "| r2 | 120 / 600 (20.0 %) | 0.149 | 74.60 | 0.149 | 74.60 | 0.050 | 0.020 | 59.5 (10.0–109.0) |"
        ),
        "{md}"
    );
    for name in FIGURES {
        assert!(md.contains(&format!("](plots/{name}.png)")), "{name}.png not embedded");
        assert!(md.contains(&format!("(plots/{name}.svg)")), "{name}.svg not linked");
    }
    assert!(md.contains("\"wall_s\": 12.5"), "the run block is in report.md");
    assert_figures(dir.path());
}

#[test]
fn degenerate_inputs_give_ok_with_nulls() {
    let robots = robots();
    let one_robot = &robots[..1];
    let cases: Vec<(&str, &[RobotInfo], Vec<LogRow>)> = vec![
        ("zero rows", &robots, vec![]),
        ("no robots", &[], known_rows()),
        ("one robot", one_robot, known_rows()),
        ("one row", &robots, vec![row("r1", 0)]),
        ("one row at k = 1", &robots, vec![row("r2", 1)]),
        ("constant series", &robots, (0..50).flat_map(|k| [row("r1", k), row("r2", k)]).collect()),
        ("all NaN", &robots, {
            let mut rows = known_rows();
            for r in &mut rows {
                (r.t, r.estimate.x, r.estimate.y, r.uncertainty.norm2) =
                    (f64::NAN, f64::NAN, f64::NAN, f64::NAN);
                (r.uncertainty.obs_ratio, r.iter_us) = (f64::NAN, f64::INFINITY);
            }
            rows
        }),
        ("huge values", &robots, {
            let mut rows = known_rows();
            rows[7].estimate.x = 1e300;
            rows[8].uncertainty.norm2 = f64::MAX;
            rows[9].t = -1e200;
            rows
        }),
    ];
    for (what, robots, rows) in cases {
        let dir = tempfile::TempDir::new().unwrap();
        let inp = input(robots, &rows);
        let s = write_report(dir.path(), &inp).unwrap_or_else(|e| panic!("{what}: {e:#}"));
        let text = std::fs::read_to_string(dir.path().join("summary.json")).unwrap();
        let _: Summary = serde_json::from_str(&text).unwrap_or_else(|e| panic!("{what}: {e}"));
        assert_figures(dir.path());
        match what {
            "zero rows" => {
                assert_eq!(s.ticks, 0);
                assert!(s.duration_s.is_none());
                assert!(s.per_robot.iter().all(|r| r.covariance.p_norm.sup.is_none()
                    && r.measurements.missed_rate.is_none()
                    && r.timing.iteration_us.is_none()));
                assert!(s.formation.pairs["r2-r1"].estimate.rms_m.is_none());
                let svg = std::fs::read_to_string(dir.path().join("plots/p_norm.svg")).unwrap();
                assert!(svg.contains("no data"), "empty panels say so");
            }
            "no robots" => {
                assert!(s.per_robot.is_empty() && s.formation.pairs.is_empty());
                assert!(s.formation.reference.is_none() && s.formation.consensus.is_none());
                assert_eq!(s.data.unknown_robot_rows, 1200);
            }
            "one robot" => {
                assert!(s.formation.pairs.is_empty() && s.formation.consensus.is_none());
                assert_eq!(s.data.unknown_robot_rows, 600);
                assert_close(s.per_robot[0].covariance.p_norm.sup, 0.09);
            }
            "one row" => {
                assert_eq!(s.ticks, 1);
                assert_close(s.duration_s, 0.0);
                // k = 0 is P_0: excluded from sup and Σ.
                assert!(s.per_robot[0].covariance.p_norm.sup.is_none());
                assert_eq!(s.formation.pairs["r2-r1"].unpaired_ticks, 1);
            }
            "one row at k = 1" => {
                assert_close(s.per_robot[1].covariance.p_norm.sup, 0.01);
                assert_eq!(s.ticks, 2);
            }
            _ => {}
        }
    }
}

#[test]
fn markdown_lists_every_figure() {
    let robots = robots();
    let rows = known_rows();
    let inp = input(&robots, &rows);
    let md = markdown::render(&inp, &summarize(&inp));
    for name in FIGURES {
        assert_eq!(md.matches(&format!("](plots/{name}.png)")).count(), 1, "{name}");
    }
    assert!(md.contains(
        "| r1 | 0 / 600 (0.0 %) | 0.090 | 53.91 | 0.090 | 53.91 | reference | reference |"
    ));

    // The graph section takes each agent's links from its stats; an agent without shows zeros.
    let schedule = advswarm_experiment::topology::Schedule::new(vec![
        advswarm_experiment::topology::Segment {
            from_tick: 0,
            graph: advswarm_experiment::topology::Graph::complete(2),
        },
    ])
    .expect("one graph from tick 0");
    let mut inp = ReportInput { schedule: Some(&schedule), ..inp };
    let links = &mut inp.run.stats.agents.entry("r2".into()).or_default().links;
    (links.slow, links.gone) = (3, 1);
    links.left.insert("r1".into(), 2);
    let gap =
        advswarm_experiment::stats::Gap { robot: "r1".into(), resumed_at_s: 4.0, duration_s: 0.75 };
    links.gaps.push(gap);
    let md = markdown::render(&inp, &summarize(&inp));
    let row = |r: &str, tail: &str| md.lines().any(|l| l.starts_with(r) && l.ends_with(tail));
    assert!(row("| r2 |", "| 3 / 1 | 2 / 0 | 1 (0.75) |"), "{md}");
    assert!(row("| r1 |", "| 0 / 0 | 0 / 0 | 0 (—) |"), "{md}");
}

mod window;
