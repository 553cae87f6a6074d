//! The bank's bookkeeping, the configuration, and the sight check's geometry.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

use super::sight::{Claim, SightConfig, SightGeometry, SightInput, SightOutcome};
use super::*;
use crate::camera::PinholeCamera;
use crate::localization::BoxObservation;

fn tick(measured: bool) -> TickObservation<'static> {
    TickObservation { measured, dt: 1.0 / 30.0, ..TickObservation::default() }
}

#[test]
fn defaults_round_trip_through_toml() {
    let cfg = MonitorConfig::default();
    let text = toml::to_string(&cfg).unwrap();
    let back: MonitorConfig = toml::from_str(&text).unwrap();
    assert_eq!(back, cfg, "{text}");
    // A section given in part keeps its own defaults: gated's p0 is 0.05, not misses' 0.1.
    let part: MonitorConfig = toml::from_str("[gated]\np1 = 0.6\n").unwrap();
    assert_eq!((part.gated.p0, part.gated.p1, part.misses.p0), (0.05, 0.6, 0.1));
    assert_eq!(toml::from_str::<MonitorConfig>("").unwrap(), cfg);
    assert!(toml::from_str::<MonitorConfig>("[nis]\nwindows = 3\n").is_err());
}

#[test]
fn a_bad_config_names_its_field() {
    let bad = |text: &str| {
        let cfg: MonitorConfig = toml::from_str(text).unwrap();
        Monitors::new(&cfg).unwrap_err().to_string()
    };
    assert_eq!(bad("[misses]\np0 = 0.0\n"), "misses.p0 must be in (0, 1), got 0.0");
    assert_eq!(bad("[nis]\nwindow = 0\n"), "nis.window must be in [1, 100000], got 0");
    assert_eq!(bad("[gated]\np0 = 0.6\n"), "gated.p1 must be in (0.6, 1), got 0.5");
    assert!(bad("[sight]\nfloor = 0.0\n").starts_with("sight.floor"));
    // The values left to the perception source are still checked when given.
    assert!(bad("[sight]\ndepth_error = 20.0\n").starts_with("sight.depth_error"));
    assert!(bad("[residual]\nsigma_m = -1.0\n").starts_with("residual.sigma_m"));
    assert!(bad("[sight]\nwindow = 100001\n").starts_with("sight.window"));
    assert!(bad("[sight]\nwindow_false_alarm = 0.0\n").starts_with("sight.window_false_alarm"));
    assert!(bad("[observability]\nfalse_alarm = 0.9\n").starts_with("observability.false_alarm"));
    // A disabled monitor's config is still checked.
    assert!(bad("[nis]\nenabled = false\nwindow = 0\n").starts_with("nis.window"));
}

#[test]
fn an_alarm_starts_once_and_clears() {
    let cfg = MonitorConfig {
        nis: NisConfig { enabled: false, ..NisConfig::default() },
        observability: ObservabilityConfig { enabled: false, ..ObservabilityConfig::default() },
        ..MonitorConfig::default()
    };
    let mut m = Monitors::new(&cfg).unwrap();
    // Misses: S = k ln 5 after k misses; 6 ln 5 = 9.657 > h = 9.210 at the sixth (tick 5).
    for t in 0..20 {
        let r = m.step(t, &tick(false));
        let alarm = r.iter().any(|r| r.kind == MonitorKind::Misses && r.alarm);
        assert_eq!(alarm, t >= 5, "tick {t}");
    }
    let active: Vec<_> = m.alarms().map(|a| (a.kind, a.since)).collect();
    assert_eq!(active, [(MonitorKind::Misses, 5)]);
    // S is held at 2h = 18.42; clean ticks take off 0.5878 each: the 16th falls below h.
    for t in 20..35 {
        m.step(t, &tick(true));
    }
    assert_eq!(m.alarms().count(), 1);
    m.step(35, &tick(true));
    assert_eq!(m.alarms().count(), 0);
    // Cleared, the CUSUM restarts at 0: six misses again for a second onset, at tick 41.
    for t in 36..41 {
        m.step(t, &tick(false));
    }
    assert_eq!(m.alarms().count(), 0);
    m.step(41, &tick(false));
    let counts = m.counts(MonitorKind::Misses);
    assert_eq!((counts.evaluated, counts.onsets, counts.alarm_ticks), (42, 2, 15 + 15 + 1));
    assert_eq!(m.alarms().next().map(|a| a.since), Some(41));
    assert_eq!(m.ticks(), 42);
    // The gated CUSUM saw no event; disabled monitors are never evaluated.
    assert_eq!(
        m.counts(MonitorKind::Gated),
        MonitorCounts { evaluated: 42, ..MonitorCounts::default() }
    );
    assert_eq!(m.counts(MonitorKind::Observability).evaluated, 0);
}

#[test]
fn non_finite_inputs_are_counted_not_read() {
    let mut m = Monitors::new(&MonitorConfig::default()).unwrap();
    for t in 0..100 {
        let obs = TickObservation {
            nis: Some(if t % 2 == 0 { f64::NAN } else { 2.0 }),
            measured: true,
            any_gated: false,
            dt: if t % 10 == 0 { f64::INFINITY } else { 0.03 },
            sight: None,
            reported: &[],
        };
        for r in m.step(t, &obs) {
            assert!(r.statistic.is_finite() && r.threshold.is_finite(), "{r:?}");
        }
    }
    assert_eq!(m.ignored(), 50 + 10);
    // 50 usable NIS: the window of 20 is full from the 20th, then evaluated 31 times.
    assert_eq!(m.counts(MonitorKind::Nis).evaluated, 31);
}

// ------------------------------------------------------------------------------------ sight

/// Robot i's camera yawed 0.5 rad: R_WC = R_WB R_BC.
fn camera() -> (PinholeCamera, Rotation3<f64>) {
    let cam = PinholeCamera::reference();
    let r_wc = cam.r_wc(&UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5));
    (cam, r_wc)
}

/// The box a W × H drone at offset d (world) makes: centre projected, w = f_x W / z_C.
fn drone_box(cam: &PinholeCamera, r_wc: &Rotation3<f64>, d: &Vector3<f64>) -> BoxObservation {
    let p_c = r_wc.inverse_transform_vector(d);
    let (u, v) = cam.project(&p_c).unwrap();
    let (w, h) = (cam.fx * 0.175 / p_c.z, cam.fy * 0.041 / p_c.z);
    BoxObservation { class: 80, conf: 0.9, xywh: [u, v, w, h] }
}

/// 3 m ahead along the yawed optical axis, a little left and up.
fn offset() -> Vector3<f64> {
    Rotation3::from_euler_angles(0.0, 0.0, 0.5) * Vector3::new(3.0, 0.4, 0.1)
}

const OWN: Vector3<f64> = Vector3::new(-4.0, 1.0, 1.0);

fn claim(neighbour: usize, d: Vector3<f64>) -> Claim {
    Claim { neighbour, position: OWN + d, cov: Matrix3::identity() * 0.01 }
}

fn input<'a>(
    cam: &'a PinholeCamera,
    r_wc: Rotation3<f64>,
    boxes: &'a [BoxObservation],
    claims: &'a [Claim],
) -> SightInput<'a> {
    SightInput {
        camera: cam,
        r_wc,
        boxes,
        own_position: OWN,
        own_cov: Matrix3::identity() * 0.01,
        claims,
    }
}

#[test]
fn a_drone_box_localizes_back_to_its_offset() {
    let (cam, r_wc) = camera();
    let g = SightGeometry::new(&SightConfig::default()).unwrap();
    let d = offset();
    let seen = g.localize(&cam, &r_wc, 4, &drone_box(&cam, &r_wc, &d)).unwrap().unwrap();
    assert!((seen.offset - d).norm() / d.norm() < 0.01, "{seen:?} vs {d}");
    assert!((seen.offset - d).norm() < 1e-9 && seen.index == 4);
    // Depth along the optical axis (11° down), not range: z_C = 3 cos 11° − 0.1 sin 11° = 2.9258.
    assert!((seen.depth - 2.9258).abs() < 1e-4, "{}", seen.depth);
    let landmark = BoxObservation { class: 81, ..drone_box(&cam, &r_wc, &d) };
    assert_eq!(g.localize(&cam, &r_wc, 0, &landmark), None);
    let broken = BoxObservation { xywh: [f64::NAN, 1.0, 1.0, 1.0], ..landmark };
    assert_eq!(g.localize(&cam, &r_wc, 0, &BoxObservation { class: 80, ..broken }), Some(None));
}

#[test]
fn a_true_claim_matches_and_one_off_by_1_5_m_does_not() {
    let (cam, r_wc) = camera();
    let g = SightGeometry::new(&SightConfig::default()).unwrap();
    let d = offset();
    let boxes = [drone_box(&cam, &r_wc, &d)];
    let honest = [claim(1, d)];
    let c = g.check(&input(&cam, r_wc, &boxes, &honest));
    assert_eq!(c.claims[0].outcome, SightOutcome::Match);
    assert!(c.claims[0].d2.is_some_and(|d2| d2 < 1e-12));
    // Half as far again along the line of sight (4.5 m instead of 3, still in view), the
    // estimates' stated σ = 0.1 m and ε = 5 %: S = (2 · 0.1² + (0.05 · 2.9258)² + 0.05²) I =
    // 0.043901 I at the seen box's depth, and |d / 2|² = 9.17 / 4 = 2.2925 m², so d² = 52.22 > 16.27
    // (χ²₃ at 0.999).
    let liar = [claim(2, d * 1.5)];
    let c = g.check(&input(&cam, r_wc, &boxes, &liar));
    assert_eq!(c.claims[0].outcome, SightOutcome::Mismatch);
    let d2 = c.claims[0].d2.unwrap();
    assert!((d2 - 52.22).abs() < 0.01, "{d2}");
    // 1.5 m aside puts the claim out of view: the box is no drone that claim could be, and
    // its absence there no evidence.
    let aside = [claim(2, d + Vector3::new(0.0, 1.5, 0.0))];
    let c = g.check(&input(&cam, r_wc, &boxes, &aside));
    assert_eq!(c.claims[0].outcome, SightOutcome::OutOfView);
    // With the covariances as claimed (P_i = P_j = 0.01 I) and ε = 10 %: S = (0.01 + 0.01 +
    // 0.08560 + 0.0025) I = 0.10810 I, d² = 2.2925 / 0.10810 = 21.21.
    let claimed = SightGeometry::new(&SightConfig {
        estimate_sigma: 0.0,
        depth_error: Some(0.1),
        ..SightConfig::default()
    })
    .unwrap();
    let d2 = claimed.check(&input(&cam, r_wc, &boxes, &liar)).claims[0].d2.unwrap();
    assert!((d2 - 21.21).abs() < 0.01, "{d2}");
    // Both at once: the box goes to the honest claim; the liar's place, 1.5 m farther along
    // the view and so in view, is empty: its nearest box is beyond the gate.
    let both = [claim(1, d), claim(2, d * 1.5)];
    let c = g.check(&input(&cam, r_wc, &boxes, &both));
    let outcomes: Vec<_> = c.claims.iter().map(|c| c.outcome).collect();
    assert_eq!(outcomes, [SightOutcome::Match, SightOutcome::Mismatch]);
}

#[test]
fn a_drone_not_seen_where_it_should_be_is_absent() {
    let (cam, r_wc) = camera();
    let g = SightGeometry::new(&SightConfig::default()).unwrap();
    let d = offset();
    let claims = [claim(1, d), claim(2, -d), claim(3, d * 3.0)];
    let c = g.check(&input(&cam, r_wc, &[], &claims));
    let outcomes: Vec<_> = c.claims.iter().map(|c| c.outcome).collect();
    // In view; behind the camera; 9 m away, beyond max_range.
    assert_eq!(outcomes, [SightOutcome::Absent, SightOutcome::OutOfView, SightOutcome::OutOfView]);
    // A repeated neighbour and a non-finite claim are ignored.
    let bad = [claim(1, d), claim(1, d), claim(4, Vector3::new(f64::NAN, 0.0, 0.0))];
    let c = g.check(&input(&cam, r_wc, &[], &bad));
    assert_eq!((c.claims.len(), c.ignored), (1, 2));
}

#[test]
fn a_lying_neighbour_raises_its_own_alarm_only() {
    let (cam, r_wc) = camera();
    let mut m = Monitors::new(&MonitorConfig::default()).unwrap();
    let d = offset();
    let boxes = [drone_box(&cam, &r_wc, &d)];
    let claims = [claim(1, d), claim(2, d * 1.5)];
    for t in 0..10 {
        let obs = TickObservation {
            measured: true,
            dt: 1.0 / 30.0,
            sight: Some(input(&cam, r_wc, &boxes, &claims)),
            ..TickObservation::default()
        };
        m.step(t, &obs);
    }
    // Neighbour 2 fails every check: S = k ln 5 passes h = ln 10⁴ at k = 6 (tick 5).
    let active: Vec<_> = m.alarms().map(|a| (a.kind, a.since)).collect();
    assert_eq!(active, [(MonitorKind::Sight { neighbour: 2 }, 5)]);
    assert_eq!(m.counts(MonitorKind::Sight { neighbour: 1 }).evaluated, 10);
    assert_eq!(m.counts(MonitorKind::Sight { neighbour: 1 }).onsets, 0);
    let outcomes: Vec<_> = m.last_sight().unwrap().claims.iter().map(|c| c.outcome).collect();
    assert_eq!(outcomes, [SightOutcome::Match, SightOutcome::Mismatch]);
}

#[test]
fn a_claim_a_little_off_passes_every_check_and_fails_the_window() {
    let (cam, r_wc) = camera();
    let mut m = Monitors::new(&MonitorConfig::default()).unwrap();
    let d = offset();
    // Neighbour 2 on the other side of the view, at the same depth (2.9258 m).
    let e = Rotation3::from_euler_angles(0.0, 0.0, 0.5) * Vector3::new(3.0, -0.4, 0.1);
    let boxes = [drone_box(&cam, &r_wc, &d), drone_box(&cam, &r_wc, &e)];
    // It claims 17 % farther along its line of sight: |δ|² = 0.17² · 9.17 = 0.26501 m², S =
    // 0.043901 I (as above), d² = 6.0366 — inside the χ²₃ gate (16.27) on every check, so the
    // failed-check CUSUM stays at 0; the window's 20 checks sum to 120.73 > χ²₆₀ at 1 − 10⁻⁴ =
    // 109.50.
    let claims = [claim(1, d), claim(2, e * 1.17)];
    for t in 0..30 {
        let obs = TickObservation {
            measured: true,
            dt: 1.0 / 30.0,
            sight: Some(input(&cam, r_wc, &boxes, &claims)),
            ..TickObservation::default()
        };
        let readings = m.step(t, &obs);
        let window = readings.iter().find(|r| r.kind == MonitorKind::SightWindow { neighbour: 2 });
        if t < 19 {
            assert!(window.is_none(), "tick {t}: the window is not full yet");
        } else {
            let w = window.expect("a full window is tested each check");
            assert!((w.statistic - 120.73).abs() < 0.01 && (w.threshold - 109.50).abs() < 0.01);
        }
    }
    let active: Vec<_> = m.alarms().map(|a| (a.kind, a.since)).collect();
    assert_eq!(active, [(MonitorKind::SightWindow { neighbour: 2 }, 19)]);
    assert_eq!(m.counts(MonitorKind::Sight { neighbour: 2 }).alarm_ticks, 0);
    assert_eq!(m.counts(MonitorKind::SightWindow { neighbour: 1 }).evaluated, 11);
    assert_eq!(m.counts(MonitorKind::SightWindow { neighbour: 1 }).onsets, 0);
    // Without a window there is no such test.
    let mut cfg = MonitorConfig::default();
    cfg.sight.window = 0;
    let mut plain = Monitors::new(&cfg).unwrap();
    for t in 0..30 {
        let obs = TickObservation {
            sight: Some(input(&cam, r_wc, &boxes, &claims)),
            ..TickObservation::default()
        };
        assert!(
            plain.step(t, &obs).iter().all(|r| !matches!(r.kind, MonitorKind::SightWindow { .. }))
        );
    }
}

#[test]
fn a_box_cut_by_the_border_or_overlapping_another_is_no_evidence() {
    let (cam, r_wc) = camera();
    let g = SightGeometry::new(&SightConfig::default()).unwrap();
    let d = offset();
    let liar = [claim(2, d * 1.5)];
    let whole = drone_box(&cam, &r_wc, &d);
    assert_eq!(
        g.check(&input(&cam, r_wc, &[whole], &liar)).claims[0].outcome,
        SightOutcome::Mismatch
    );
    // The same box slid to the right border (1 px from it, inside EDGE_PX): the border may be
    // cutting the drone, so its width, and with it its depth, is no evidence.
    let [_, y, w, h] = whole.xywh;
    let cut = BoxObservation { xywh: [cam.width - w / 2.0 - 1.0, y, w, h], ..whole };
    let c = g.check(&input(&cam, r_wc, &[cut], &liar));
    assert!(!c.seen[0].whole);
    assert_eq!(c.claims[0].outcome, SightOutcome::Ambiguous);
    assert!(!c.claims[0].own_box);
    // Two drone boxes that overlap: neither is whole.
    let [x, ..] = whole.xywh;
    let beside = BoxObservation { xywh: [x + w * 0.8, y, w, h], ..whole };
    let c = g.check(&input(&cam, r_wc, &[whole, beside], &liar));
    assert!(c.seen.iter().all(|s| !s.whole));
    assert_eq!(c.claims[0].outcome, SightOutcome::Ambiguous);
    // Apart, both are whole again.
    let apart = BoxObservation { xywh: [x + w * 1.2, y, w, h], ..whole };
    let c = g.check(&input(&cam, r_wc, &[whole, apart], &liar));
    assert!(c.seen.iter().all(|s| s.whole));
}

#[test]
fn the_perception_source_fills_what_the_configuration_left_out() {
    let oracle = MonitorConfig::default().for_perception(false);
    assert_eq!(oracle.sight.depth_error, Some(0.05));
    assert_eq!(oracle.residual.sigma_m, Some(0.05));
    let detector = MonitorConfig::default().for_perception(true);
    assert_eq!(detector.sight.depth_error, Some(0.15));
    assert_eq!(detector.residual.sigma_m, Some(0.15));
    let mut own = MonitorConfig::default();
    own.sight.depth_error = Some(0.02);
    own.residual.sigma_m = Some(0.3);
    let kept = own.for_perception(true);
    assert_eq!((kept.sight.depth_error, kept.residual.sigma_m), (Some(0.02), Some(0.3)));
    // Out of range when given: named.
    let mut bad = MonitorConfig::default();
    bad.sight.window_false_alarm = 0.9;
    assert!(Monitors::new(&bad).unwrap_err().to_string().contains("sight.window_false_alarm"));
}
