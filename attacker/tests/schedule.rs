//! Bin(n, p) schedules: blocks of K/n ticks, counts, and independence when n = K.

mod common;

use advswarm_attacker::Tamper;
use common::*;

fn active_ticks(t: &Tamper) -> Vec<bool> {
    (0..K).map(|k| t.misclassification_active_at(k)).collect()
}

/// (start, length) of the runs of active ticks.
fn runs(active: &[bool]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    let mut start = None;
    for (k, &a) in active.iter().chain(std::iter::once(&false)).enumerate() {
        match (a, start) {
            (true, None) => start = Some(k),
            (false, Some(s)) => {
                out.push((s, k - s));
                start = None;
            }
            _ => {}
        }
    }
    out
}

#[test]
fn blocks_of_five_aligned_and_count_within_3_sigma() {
    let (n, p) = (200u64, 0.2);
    let t = Tamper::new(&misclass(n, p, Some(4)), K, 42, 1).unwrap();
    let active = active_ticks(&t);
    let rs = runs(&active);
    assert!(!rs.is_empty());
    for (s, len) in &rs {
        assert_eq!(s % 5, 0, "run starting at {s} not aligned");
        assert_eq!(len % 5, 0, "run of length {len} not a multiple of 5");
    }
    let trials = t.misclassification_schedule().unwrap().trials();
    assert_eq!(trials.len(), n as usize);
    let on = trials.iter().filter(|&&a| a).count() as f64;
    assert_eq!(active.iter().filter(|&&a| a).count() as f64, 5.0 * on);
    let sigma = (n as f64 * p * (1.0 - p)).sqrt();
    assert!((on - n as f64 * p).abs() <= 3.0 * sigma, "{on} active trials");
}

#[test]
fn mean_active_fraction_over_seeds() {
    let (n, p, seeds) = (200u64, 0.2, 200u64);
    let mut sum = 0.0;
    for seed in 0..seeds {
        let t = Tamper::new(&misclass(n, p, Some(4)), K, seed, 0).unwrap();
        sum += active_ticks(&t).iter().filter(|&&a| a).count() as f64 / K as f64;
    }
    let mean = sum / seeds as f64;
    let sigma = (p * (1.0 - p) / n as f64).sqrt();
    assert!((mean - p).abs() <= 3.0 * sigma / (seeds as f64).sqrt(), "mean {mean}");
}

#[test]
fn n_equals_k_is_independent_per_tick() {
    let p = 0.4;
    let mut ones = 0usize;
    let mut total = 0usize;
    let mut on = 0usize;
    for seed in 0..20 {
        let t = Tamper::new(&misclass(K, p, None), K, seed, 3).unwrap();
        let active = active_ticks(&t);
        on += active.iter().filter(|&&a| a).count();
        let rs = runs(&active);
        total += rs.len();
        ones += rs.iter().filter(|(_, l)| *l == 1).count();
    }
    // Run lengths of i.i.d. Bernoulli(p) are geometric: P(length 1) = 1 − p.
    let frac = ones as f64 / total as f64;
    let tol = 4.0 * ((1.0 - p) * p / total as f64).sqrt();
    assert!((frac - (1.0 - p)).abs() < tol, "fraction of length-1 runs {frac} over {total} runs");
    let frac_on = on as f64 / (20 * K) as f64;
    assert!((frac_on - p).abs() < 4.0 * (p * (1.0 - p) / (20 * K) as f64).sqrt());
}

#[test]
fn absent_n_means_k() {
    let mut cfg = misclass(K, 0.5, None);
    let a = Tamper::new(&cfg, K, 9, 0).unwrap();
    cfg.misclassification.as_mut().unwrap().n = None;
    let b = Tamper::new(&cfg, K, 9, 0).unwrap();
    assert_eq!(a.misclassification_schedule(), b.misclassification_schedule());
}

#[test]
fn p95_active_count_equals_ticks_in_active_blocks() {
    let n = 200u64;
    let mut t = Tamper::new(&misclass(n, 0.95, Some(4)), K, 7, 1).unwrap();
    let trials = t.misclassification_schedule().unwrap().trials().to_vec();
    let expected = trials.iter().filter(|&&a| a).count() as u64 * (K / n);
    let mut count = 0u64;
    let mut relabelled = 0u64;
    for k in 0..K {
        let o = t.apply(k, &[target(), drone()], W, H);
        if o.misclassification_active {
            count += 1;
            assert!(o.boxes.iter().all(|d| d.class != 81));
        } else {
            assert!(o.boxes.iter().any(|d| d.class == 81));
        }
        relabelled += u64::from(o.relabelled);
    }
    assert_eq!(count, expected);
    assert_eq!(relabelled, expected);
    assert!(count < K, "p = 0.95 over 200 trials should leave some ticks clean");
}

#[test]
fn ticks_past_k_use_last_trial() {
    let t = Tamper::new(&misclass(200, 0.5, Some(4)), K, 11, 0).unwrap();
    let last = t.misclassification_active_at(K - 1);
    for k in [K, K + 1, 10 * K, u64::MAX] {
        assert_eq!(t.misclassification_active_at(k), last);
    }
}

#[test]
fn p_zero_and_one() {
    let never = Tamper::new(&misclass(100, 0.0, None), K, 1, 0).unwrap();
    let always = Tamper::new(&misclass(100, 1.0, None), K, 1, 0).unwrap();
    assert!((0..K).all(|k| !never.misclassification_active_at(k)));
    assert!((0..K).all(|k| always.misclassification_active_at(k)));
}

#[test]
fn spurious_schedule_blocks() {
    let sched = advswarm_attacker::ScheduleConfig { n: 400, p: 0.3 };
    let mut t = Tamper::new(&spurious(3, 0.3, Some(sched)), K, 5, 0).unwrap();
    let mut on = 0;
    for k in 0..K {
        let o = t.apply(k, &[target()], W, H);
        assert_eq!(o.spurious_added > 0, t.spurious_active_at(k));
        on += usize::from(o.spurious_added > 0);
    }
    // 400 trials over 1000 ticks: blocks of 2 or 3 ticks; expect about 300 active ticks.
    assert!(on > 150 && on < 450, "{on}");
}
