use super::*;
use std::path::Path;

/// configs/paper/expNN.toml with textual replacements, loaded as an experiment.
fn paper(exp: u32, edits: &[(&str, &str)]) -> Experiment {
    let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .join(format!("configs/paper/exp{exp:02}.toml"));
    let mut text = std::fs::read_to_string(&path).unwrap();
    for (from, to) in edits {
        assert!(text.contains(from), "{} has no {from:?}", path.display());
        text = text.replacen(from, to, 1);
    }
    let dir = tempfile::TempDir::new().unwrap();
    let file = dir.path().join("exp.toml");
    std::fs::write(&file, text).unwrap();
    Experiment::load(&file).unwrap()
}

#[test]
fn one_step_without_a_position_is_the_hand_derived_riccati_step() {
    // Two ticks, robot 2 misclassified at both: P_0 = diag(I, 0.05 I) after the velocity update,
    // then one prediction (T_s = 0.035, Q = diag(0.05, 0.04)) and one velocity update
    // (R_vel = 0.078). Per axis, by hand: b_0 = 0.05 − 0.05²/0.128 = 0.030469;
    // a' = 1 + T² b_0 + 0.05 = 1.0500373, c' = T b_0 = 0.0010664, b' = b_0 + 0.04 = 0.070469;
    // after the update a = a' − c'²/(b' + 0.078) = 1.0500297, c = c' · 0.078/(b' + 0.078) =
    // 0.00056025, b = 0.037022, whose larger eigenvalue is 1.0500300 = ‖P_1‖₂ (the three axes
    // are alike) = sup = Σ over k ≥ 1.
    let exp = paper(2, &[("ticks = 1000", "ticks = 2"), ("n = 1000\np = 0.2", "n = 2\np = 1.0")]);
    let (robot, s) = samples(&exp, [1]).unwrap();
    assert_eq!(robot, "r2");
    assert!((s[0].sum - 1.050_030_0).abs() < 1e-6, "{}", s[0].sum);
    assert_eq!(s[0].sup, s[0].sum);
    assert_eq!((s[0].missed, s[0].first_fix), (2, None));
    // Without a fix there is no "from the fix" window.
    assert_eq!((s[0].sup_from_fix, s[0].sum_from_fix), (0.0, 0.0));
}

#[test]
fn the_prior_waits_for_the_gate_and_the_first_detection_does_not() {
    // Exp. 1, no attack: robot 2 starts 3.4 m from x̂_0 = 0, so with P_0 = I its boxes fall
    // outside the gate (d² = 11.9 / (P + R) > τ² = 5.99) until P has grown past ~2.
    let prior = predict(&paper(1, &[]), 1..=3).unwrap();
    let first = prior.first_fix_tick.unwrap();
    assert!(first.mean > 5.0 && first.mean < 40.0, "first fix at {first:?}");
    assert!(prior.sup_p.unwrap().mean > 1.5, "{:?}", prior.sup_p);
    // Once locked on, P settles far below its start: the paper's window and ours differ by
    // those ticks alone.
    let fix = prior.sup_p_from_fix.unwrap().mean;
    assert!(fix < prior.sup_p.unwrap().mean, "{fix}");
    let detection =
        predict(&paper(1, &[("init = \"prior\"", "init = \"first_detection\"")]), 1..=3).unwrap();
    assert_eq!(detection.first_fix_tick.unwrap().mean, 0.0);
    assert!(detection.sup_p.unwrap().mean < 0.5, "{:?}", detection.sup_p);
    assert!(detection.sum_p.unwrap().mean < prior.sum_p.unwrap().mean);
}

#[test]
fn more_misclassification_costs_more_and_longer_blocks_cost_more_still() {
    let sum = |exp| predict(&paper(exp, &[]), 1..=20).unwrap().sum_p.unwrap().mean;
    let n1000: Vec<f64> = (2..=6).map(sum).collect();
    let n200: Vec<f64> = (7..=11).map(sum).collect();
    assert!(n1000.windows(2).all(|w| w[0] < w[1]), "{n1000:?}");
    assert!(n200.windows(2).all(|w| w[0] < w[1]), "{n200:?}");
    assert!(n200.iter().zip(&n1000).all(|(a, b)| a > b), "{n200:?} vs {n1000:?}");
}

#[test]
fn a_sample_draws_what_the_run_of_its_seed_draws() {
    // The misses after the first fix are the attacker's β_k = 1 ticks of the same seed (p_detect
    // = 1, and the gate admits the noise-free box once locked on).
    let exp = paper(8, &[]);
    let (_, s) = samples(&exp, [4]).unwrap();
    let again = samples(&exp, [4]).unwrap().1;
    assert_eq!(s, again, "deterministic");
    let a = exp.attack.as_ref().unwrap();
    let tamper = Tamper::new(a, exp.experiment.ticks, 4, 1).unwrap();
    let first = s[0].first_fix.unwrap();
    let beta = (first..exp.experiment.ticks).filter(|&k| tamper.misclassification_active_at(k));
    assert_eq!(s[0].missed, first + beta.count() as u64);
    // Another seed, another schedule.
    assert_ne!(samples(&exp, [5]).unwrap().1[0].sum, s[0].sum);
}

#[test]
fn bad_arguments_are_clear_errors() {
    let args = |config: &str, samples, first_seed| PredictArgs {
        config: Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join(config),
        samples,
        first_seed,
        json: false,
    };
    let message = |a: &PredictArgs| format!("{:#}", run(a).unwrap_err());
    let m = message(&args("configs/paper/exp08.toml", 0, 1));
    assert!(m.contains("--samples must be from 1 to 1000000, not 0"), "{m}");
    let m = message(&args("configs/paper/exp08.toml", 2_000_000, 1));
    assert!(m.contains("not 2000000"), "{m}");
    let m = message(&args("configs/paper/exp08.toml", 2, u64::MAX));
    assert!(m.contains("--first-seed too large"), "{m}");
    let m = message(&args("configs/paper/no-such.toml", 2, 1));
    assert!(m.contains("no-such.toml"), "{m}");
}
