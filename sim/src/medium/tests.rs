use super::*;

const TICK_NS: u64 = 20_000_000; // 50 Hz

/// The fates of ticks `ticks` of link 1 → 0 of seed 7 under fixed parameters, 1 m apart.
fn fates(params: LinkParams, ticks: impl Iterator<Item = u64>) -> Vec<(u64, Fate)> {
    let mut ch = Channel::new(7, 1, 0);
    ticks
        .map(|k| {
            let times = (k.saturating_sub(1) * TICK_NS, k * TICK_NS);
            (k, ch.send(k, times, &|_| params, Some(1.0)).expect("ticks in order"))
        })
        .collect()
}

fn lost_fraction(f: &[(u64, Fate)]) -> f64 {
    f.iter().filter(|(_, f)| matches!(f, Fate::Dropped(_))).count() as f64 / f.len() as f64
}

#[test]
fn bernoulli_loss_is_within_the_99_percent_binomial_interval() {
    let n = 20_000;
    for p in [0.05, 0.2, 0.5, 0.8] {
        let params = LinkParams { loss: Some(Loss::Bernoulli(p)), ..LinkParams::default() };
        let measured = lost_fraction(&fates(params, 0..n));
        // Normal approximation of the binomial: z(0.995) = 2.576.
        let half = 2.576 * (p * (1.0 - p) / n as f64).sqrt();
        assert!((measured - p).abs() <= half, "p = {p}: measured {measured} ± {half}");
    }
}

#[test]
fn gilbert_elliott_loses_its_stationary_rate_in_bursts() {
    let ge = GilbertElliott { good_to_bad: 0.02, bad_to_good: 0.2, loss_good: 0.0, loss_bad: 1.0 };
    assert!((ge.stationary_loss() - 0.02 / 0.22).abs() < 1e-12);
    let params = LinkParams { loss: Some(Loss::GilbertElliott(ge)), ..LinkParams::default() };
    let f = fates(params, 0..200_000);
    let measured = lost_fraction(&f);
    assert!((measured - ge.stationary_loss()).abs() < 0.01, "loss {measured}");
    // Bad spells last 1 / bad_to_good = 5 ticks on average, against 1 / (1 − p) ≈ 1.1 for
    // independent loss at the same rate.
    let mut runs = Vec::new();
    let mut run = 0;
    for (_, fate) in &f {
        if matches!(fate, Fate::Dropped(_)) {
            run += 1;
        } else if run > 0 {
            runs.push(run);
            run = 0;
        }
    }
    let mean_run = runs.iter().sum::<u32>() as f64 / runs.len() as f64;
    assert!((mean_run - 5.0).abs() < 0.3, "mean burst {mean_run}");
}

#[test]
fn a_message_s_fate_does_not_depend_on_which_other_ticks_were_judged() {
    let ge = GilbertElliott { good_to_bad: 0.1, bad_to_good: 0.3, loss_good: 0.05, loss_bad: 0.9 };
    let params = LinkParams {
        loss: Some(Loss::GilbertElliott(ge)),
        delay_s: 0.01,
        jitter: Some(Jitter::Normal { scale_s: 0.005 }),
        ..LinkParams::default()
    };
    let all = fates(params, 0..3000);
    let some = fates(params, (0..3000).step_by(7));
    for (k, fate) in some {
        assert_eq!(all[k as usize], (k, fate), "tick {k}");
    }
    // And a tick asked twice, or out of order, is refused.
    let mut ch = Channel::new(7, 1, 0);
    assert!(ch.send(5, (0, 0), &|_| params, None).is_some());
    assert_eq!(ch.send(5, (0, 0), &|_| params, None), None);
    assert_eq!(ch.send(2, (0, 0), &|_| params, None), None);
    assert_eq!(ch.next_tick(), 6);
}

#[test]
fn the_disc_cuts_exactly_the_links_longer_than_r() {
    let params = LinkParams { range: Some(Range::Disc { disc_m: 2.5 }), ..LinkParams::default() };
    let mut ch = Channel::new(1, 0, 1);
    for k in 0..2000u64 {
        let d = k as f64 * 0.0025; // 0 … 5 m, 2.5 m itself included
        let fate = ch.send(k, (0, 0), &|_| params, Some(d)).unwrap();
        assert_eq!(fate == Fate::Dropped(DropCause::Range), d > 2.5, "d = {d}");
    }
    // An unknown distance is out of range.
    assert_eq!(ch.send(2000, (0, 0), &|_| params, None), Some(Fate::Dropped(DropCause::Range)));
}

#[test]
fn the_logistic_range_delivers_half_at_d50_and_falls_with_distance() {
    let r = Range::Logistic { d50_m: 3.0, width_m: 0.5 };
    assert!((r.delivery_ratio(3.0) - 0.5).abs() < 1e-12);
    assert!((r.delivery_ratio(2.0) - 1.0 / (1.0 + (-2.0f64).exp())).abs() < 1e-12);
    let delivered_at = |d: f64| {
        let params = LinkParams { range: Some(r), ..LinkParams::default() };
        let mut ch = Channel::new(3, 2, 0);
        let n = 20_000;
        let ok = (0..n)
            .filter(|&k| {
                matches!(ch.send(k, (0, 0), &|_| params, Some(d)), Some(Fate::Delivered { .. }))
            })
            .count();
        ok as f64 / n as f64
    };
    for d in [2.0, 3.0, 4.0] {
        let p = r.delivery_ratio(d);
        let half = 2.576 * (p * (1.0 - p) / 20_000.0).sqrt();
        assert!((delivered_at(d) - p).abs() <= half, "d = {d}");
    }
}

#[test]
fn delays_are_the_fixed_part_plus_a_bounded_jitter() {
    let fixed = LinkParams { delay_s: 0.07, ..LinkParams::default() };
    assert!(
        fates(fixed, 0..100).iter().all(|(_, f)| *f == Fate::Delivered { delay_ns: 70_000_000 })
    );
    for jitter in [
        Jitter::Uniform { scale_s: 0.01 },
        Jitter::Normal { scale_s: 0.01 },
        Jitter::Exponential { scale_s: 0.01 },
    ] {
        let params = LinkParams { delay_s: 0.05, jitter: Some(jitter), ..LinkParams::default() };
        let delays: Vec<f64> = fates(params, 0..20_000)
            .iter()
            .map(|(_, f)| match f {
                Fate::Delivered { delay_ns } => *delay_ns as f64 * 1e-9,
                Fate::Dropped(c) => panic!("dropped: {c:?}"),
            })
            .collect();
        let (lo, hi) = match jitter {
            Jitter::Exponential { .. } => (0.05, 0.05 + jitter.max_s()),
            _ => (0.05 - jitter.max_s(), 0.05 + jitter.max_s()),
        };
        assert!(delays.iter().all(|d| (lo - 1e-9..=hi + 1e-9).contains(d)), "{jitter:?}");
        let mean = delays.iter().sum::<f64>() / delays.len() as f64;
        let expected = match jitter {
            Jitter::Exponential { scale_s } => 0.05 + scale_s,
            _ => 0.05,
        };
        assert!((mean - expected).abs() < 3e-4, "{jitter:?}: mean {mean}");
    }
    // A negative jitter never makes a message arrive before it was sent.
    let params =
        LinkParams { jitter: Some(Jitter::Uniform { scale_s: 0.02 }), ..LinkParams::default() };
    assert!(fates(params, 0..1000).iter().all(|(_, f)| matches!(f, Fate::Delivered { .. })));
}

#[test]
fn the_rate_limit_lets_exactly_rate_messages_a_second_through() {
    let params = LinkParams { rate_hz: Some(20.0), ..LinkParams::default() };
    // 50 Hz ticks over 10 s: 20 slots a second, each holding the first of its 2 or 3 ticks.
    let f = fates(params, 0..500);
    let passed = f.iter().filter(|(_, f)| matches!(f, Fate::Delivered { .. })).count();
    assert_eq!(passed, 200);
    assert!(f.iter().all(|(_, f)| !matches!(f, Fate::Dropped(c) if *c != DropCause::RateLimit)));
    // A limit above the tick rate drops nothing.
    let params = LinkParams { rate_hz: Some(60.0), ..LinkParams::default() };
    assert_eq!(lost_fraction(&fates(params, 0..500)), 0.0);
}

#[test]
fn validation_names_the_field() {
    let bad = |p: LinkParams, field: &str| {
        let e = p.validate().unwrap_err();
        assert!(e.starts_with(field), "{e}");
    };
    bad(LinkParams { loss: Some(Loss::Bernoulli(1.5)), ..LinkParams::default() }, "loss");
    let ge = GilbertElliott { good_to_bad: -0.1, bad_to_good: 0.5, loss_good: 0.0, loss_bad: 1.0 };
    bad(
        LinkParams { loss: Some(Loss::GilbertElliott(ge)), ..LinkParams::default() },
        "loss.good_to_bad",
    );
    bad(LinkParams { delay_s: -0.01, ..LinkParams::default() }, "delay_s");
    bad(LinkParams { delay_s: f64::NAN, ..LinkParams::default() }, "delay_s");
    bad(LinkParams { rate_hz: Some(0.0), ..LinkParams::default() }, "rate_hz");
    bad(
        LinkParams {
            range: Some(Range::Logistic { d50_m: 1.0, width_m: 0.0 }),
            ..LinkParams::default()
        },
        "range.width_m",
    );
    assert!(LinkParams::default().validate().is_ok() && LinkParams::default().is_perfect());
}

#[test]
fn the_toml_forms_parse() {
    #[derive(serde::Deserialize)]
    struct T {
        a: Loss,
        b: Loss,
        j: Jitter,
        d: Range,
        l: Range,
    }
    let t: T = toml::from_str(
        "a = 0.25\nb = { good_to_bad = 0.1, bad_to_good = 0.5 }\n\
         j = { law = \"normal\", scale_s = 0.002 }\nd = { disc_m = 3.0 }\n\
         l = { d50_m = 3.0, width_m = 0.4 }",
    )
    .expect("parses");
    assert_eq!(t.a, Loss::Bernoulli(0.25));
    assert!(matches!(t.b, Loss::GilbertElliott(g) if g.loss_bad == 1.0 && g.loss_good == 0.0));
    assert_eq!(t.j, Jitter::Normal { scale_s: 0.002 });
    assert_eq!(t.d, Range::Disc { disc_m: 3.0 });
    assert_eq!(t.l, Range::Logistic { d50_m: 3.0, width_m: 0.4 });
}
