//! Tests of the run metrics (paper Tables I–III and their footnotes). Hand-derived numbers in the
//! comments.

use advswarm_agent::metrics::{
    CovarianceStats, FormationRms, FormationRmsConfig, IterationTimes, RunMetrics,
};
use nalgebra::{Vector2, Vector3};
use serde::Deserialize;
use serde::de::value::{Error as ValueError, MapDeserializer};

fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

fn assert_close(a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() <= tol, "{a} vs {b} (tol {tol})");
}

#[test]
fn formation_rms_defaults_are_the_papers() {
    let c = FormationRmsConfig::default();
    assert_eq!(c.t_start_s, 10.0);
    assert_eq!(c.desired_offset_21, [-0.9, 0.0]);
}

#[test]
fn formation_rms_on_a_hand_made_series() {
    let mut rms = FormationRms::default();
    let p1 = v(1.0, 2.0); // robot 1 anywhere: only p̂_2 − p̂_1 matters
    let at = |e: Vector2<f64>| p1 + v(-0.9, 0.0) + e; // p̂_2 giving error e
    // t = 5 s: before t_start, a huge error that must not count.
    assert!(!rms.push(5.0, &p1, &at(v(100.0, 100.0))));
    // t = 10 s (t ≥ t_start, included): e = (0.3, 0.4), ‖e‖² = 0.25.
    assert!(rms.push(10.0, &p1, &at(v(0.3, 0.4))));
    // e = (0.6, −0.8): 1.0;  e = 0: 0;  e = (−0.5, 0.5): 0.5.
    rms.push(11.0, &p1, &at(v(0.6, -0.8)));
    rms.push(12.0, &p1, &at(v(0.0, 0.0)));
    rms.push(13.0, &p1, &at(v(-0.5, 0.5)));
    // NaN sample: skipped and counted.
    assert!(!rms.push(14.0, &p1, &v(f64::NAN, 0.0)));
    assert!(!rms.push(f64::NAN, &p1, &p1));
    // sqrt((0.25 + 1.0 + 0 + 0.5)/4) = sqrt(0.4375) = 0.6614378278.
    assert_close(rms.rms().unwrap(), 0.661_437_827_8, 1e-9);
    assert_eq!((rms.samples(), rms.before_start(), rms.invalid()), (4, 1, 2));
    let s = rms.summary();
    assert_eq!(s.rms_m, rms.rms());
    assert_eq!(s.samples, 4);
}

#[test]
fn formation_rms_is_of_the_error_vector_and_ignores_z() {
    // One sample e = (0.3, 0.4): RMS of the vector = ‖e‖ = 0.5 (per-axis RMS would be 0.3536).
    let mut rms =
        FormationRms::new(FormationRmsConfig { t_start_s: 0.0, desired_offset_21: [-0.9, 0.0] });
    rms.push_xyz(0.0, &Vector3::new(0.0, 0.0, 0.7), &Vector3::new(-0.6, 0.4, 5.0));
    assert_close(rms.rms().unwrap(), 0.5, 1e-12);
    // push_error directly.
    let mut r2 =
        FormationRms::new(FormationRmsConfig { t_start_s: 0.0, desired_offset_21: [0.0, 0.0] });
    r2.push_error(1.0, &v(3.0, 4.0));
    assert_close(r2.rms().unwrap(), 5.0, 1e-12);
}

#[test]
fn formation_rms_none_without_qualifying_samples() {
    let mut rms = FormationRms::default();
    assert_eq!(rms.rms(), None);
    rms.push(9.99, &v(0.0, 0.0), &v(0.0, 0.0));
    assert_eq!(rms.rms(), None);
    // A non-finite desired offset cannot produce NaN: every sample is invalid.
    let mut bad = FormationRms::new(FormationRmsConfig {
        t_start_s: 0.0,
        desired_offset_21: [f64::NAN, 0.0],
    });
    bad.push(1.0, &v(0.0, 0.0), &v(0.0, 0.0));
    assert_eq!((bad.rms(), bad.invalid()), (None, 1));
}

#[test]
fn formation_config_deserializes_with_deny_unknown_fields() {
    // Only f64 values fit MapDeserializer<(&str, f64)>, so test rejection of an unknown key.
    let r = FormationRmsConfig::deserialize(MapDeserializer::<_, ValueError>::new(
        [("t_start_s", 10.0), ("bogus", 1.0)].into_iter(),
    ));
    assert!(r.is_err());
}

#[test]
fn covariance_sup_and_sum_skip_k0() {
    // ‖P_0‖ = 1.0 (P_0 = diag(I3, 0.05 I3)) is excluded; k = 1..4: 0.09, 0.5, NaN, 0.2.
    let s = CovarianceStats::from_series(&[1.0, 0.09, 0.5, f64::NAN, 0.2]);
    assert_eq!(s.sup(), Some(0.5)); // not 1.0
    assert_close(s.sum(), 0.79, 1e-12); // 0.09 + 0.5 + 0.2
    assert_eq!((s.count(), s.invalid()), (3, 1));

    let mut t = CovarianceStats::new();
    assert!(!t.push(0, 99.0));
    assert_eq!(t.sup(), None);
    assert_eq!(t.sum(), 0.0);
    assert!(!t.push(1, -0.1)); // a norm is never negative
    assert!(!t.push(2, f64::INFINITY));
    assert!(t.push(3, 0.07));
    assert_eq!(t.summary().sup, Some(0.07));
    assert_eq!(t.summary().invalid, 2);
}

#[test]
fn iteration_times_on_known_lists() {
    // [3, 1, 2] s: sorted [1, 2, 3]; mean 2, median 2, p99 at rank 0.99·2 = 1.98 → 2 + 0.98 = 2.98.
    let mut t = IterationTimes::new();
    for d in [3.0, 1.0, 2.0] {
        assert!(t.push(d));
    }
    assert!(!t.push(f64::NAN));
    assert!(!t.push(-1.0));
    let s = t.summary().unwrap();
    assert_eq!((s.count, s.min_s, s.max_s), (3, 1.0, 3.0));
    assert_close(s.mean_s, 2.0, 1e-12);
    assert_close(s.median_s, 2.0, 1e-12);
    assert_close(s.p99_s, 2.98, 1e-12);
    assert_eq!(t.invalid(), 2);

    // 1..=100 ms in reverse: median at rank 49.5 → (50 + 51)/2 = 50.5 ms;
    // p99 at rank 98.01 → 99 + 0.01·1 = 99.01 ms; mean 50.5 ms.
    let mut t = IterationTimes::new();
    for i in (1..=100).rev() {
        t.push(f64::from(i) * 1e-3);
    }
    let s = t.summary().unwrap();
    assert_close(s.median_s, 0.0505, 1e-12);
    assert_close(s.p99_s, 0.099_01, 1e-12);
    assert_close(s.mean_s, 0.0505, 1e-12);
    assert_eq!((s.min_s, s.max_s), (0.001, 0.1));
}

#[test]
fn iteration_times_single_and_empty() {
    assert_eq!(IterationTimes::new().summary(), None);
    let mut t = IterationTimes::new();
    t.push(0.035);
    let s = t.summary().unwrap();
    assert_eq!((s.median_s, s.p99_s, s.min_s, s.max_s), (0.035, 0.035, 0.035, 0.035));
}

#[test]
fn run_metrics_bundle() {
    fn assert_serialize<T: serde::Serialize>(_: &T) {}
    let mut rms = FormationRms::default();
    rms.push(10.0, &v(0.0, 0.0), &v(-0.6, 0.4)); // e = (0.3, 0.4) → 0.5
    let cov = CovarianceStats::from_series(&[1.0, 0.2, 0.3]);
    let mut times = IterationTimes::new();
    times.push(0.03);
    times.push(f64::NAN);
    let m = RunMetrics::collect(&rms, None, &cov, &times);
    assert_serialize(&m);
    assert_close(m.formation.rms_m.unwrap(), 0.5, 1e-12);
    assert_eq!(m.formation_truth, None);
    assert_eq!(m.covariance.sup, Some(0.3));
    assert_close(m.covariance.sum, 0.5, 1e-12);
    assert_eq!(m.iteration_times.unwrap().count, 1);
    assert_eq!(m.iteration_times_invalid, 1);
    let with_truth = RunMetrics::collect(&rms, Some(&rms), &cov, &times);
    assert_eq!(with_truth.formation_truth, Some(m.formation));
}
