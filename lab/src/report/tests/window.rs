//! The second window of the P metrics: sup and Σ of ‖P_k‖₂ from the robot's first
//! associated position on, beside the paper's k ≥ 1.

use super::*;

/// Robot 2 of [`known_rows`] blind for its first 20 ticks, with ‖P_k‖₂ = 2 + k meanwhile (a
/// filter that has not locked on): k ≥ 1 takes those ticks in, "from the first fix" does not.
#[test]
fn the_from_fix_window_starts_at_the_first_associated_position() {
    let robots = robots();
    let mut rows = known_rows();
    for r in rows.iter_mut().filter(|r| r.robot == "r2" && r.tick < 20) {
        r.association.accepted = false;
        r.uncertainty.norm2 = 2.0 + r.tick as f64;
    }
    let s = summarize(&input(&robots, &rows));
    let r2 = &s.per_robot[1];
    // Tick 20 is one of robot 2's misses (k mod 5 = 0): the first fix is k = 21.
    assert_eq!(r2.measurements.first_fix_tick, Some(21));
    // k ≥ 1: the sup is k = 19's 21; Σ = Σ_{k=1}^{19} (2 + k) + Σ_{k=20}^{599} (0.1 + 0.001 (k mod 50))
    // = 228 + 58.0 + 0.001 (Σ_{20}^{49} r + 11 · Σ_{0}^{49} r) = 228 + 58.0 + 14.51.
    assert_close(r2.covariance.p_norm.sup, 21.0);
    assert_close(r2.covariance.p_norm.sum, 300.51);
    assert_eq!(r2.covariance.p_norm.count, 599);
    // From the first fix: ticks 21…599 only, Σ = 57.9 + 0.001 (Σ_{21}^{49} r + 11 · 1225).
    assert_close(r2.covariance.p_norm_from_fix.sup, 0.149);
    assert_close(r2.covariance.p_norm_from_fix.sum, 72.39);
    assert_eq!(r2.covariance.p_norm_from_fix.count, 579);
    // Robot 1 fixes at k = 0, so its two windows agree (both leave out k = 0).
    assert_eq!(s.per_robot[0].measurements.first_fix_tick, Some(0));
    assert_eq!(s.per_robot[0].covariance.p_norm_from_fix, s.per_robot[0].covariance.p_norm);
}

#[test]
fn a_robot_that_never_fixes_has_an_empty_from_fix_window() {
    let robots = robots();
    let mut rows = known_rows();
    for r in rows.iter_mut().filter(|r| r.robot == "r2") {
        r.association.accepted = false;
    }
    let s = summarize(&input(&robots, &rows));
    let r2 = &s.per_robot[1];
    assert_eq!(r2.measurements.first_fix_tick, None);
    assert_eq!(
        (r2.covariance.p_norm_from_fix.sup, r2.covariance.p_norm_from_fix.sum),
        (None, None)
    );
    assert_eq!(r2.covariance.p_norm_from_fix.count, 0);
    assert!(r2.covariance.p_norm.sup.is_some(), "the paper's window still has every tick k ≥ 1");
}
