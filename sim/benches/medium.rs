//! The medium between robots: the cost of one message's fate on one link, for a perfect link,
//! independent loss, a Gilbert–Elliott link with normal jitter, and every law at once (loss,
//! delay with jitter, rate limit, logistic range).
//!
//! `cargo bench -p advswarm-sim --bench medium`; figures in BENCHMARKS.md. In test mode
//! (`cargo test --benches`) each benchmark runs once.

use advswarm_sim::medium::{Channel, GilbertElliott, Jitter, LinkParams, Loss, Range};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let ge = GilbertElliott { good_to_bad: 0.05, bad_to_good: 0.3, loss_good: 0.01, loss_bad: 0.9 };
    let cases = [
        ("perfect", LinkParams::default()),
        ("bernoulli", LinkParams { loss: Some(Loss::Bernoulli(0.2)), ..LinkParams::default() }),
        (
            "gilbert_elliott_normal_jitter",
            LinkParams {
                loss: Some(Loss::GilbertElliott(ge)),
                delay_s: 0.02,
                jitter: Some(Jitter::Normal { scale_s: 0.005 }),
                ..LinkParams::default()
            },
        ),
        (
            "every_law",
            LinkParams {
                loss: Some(Loss::GilbertElliott(ge)),
                delay_s: 0.02,
                jitter: Some(Jitter::Uniform { scale_s: 0.01 }),
                rate_hz: Some(40.0),
                range: Some(Range::Logistic { d50_m: 3.0, width_m: 0.4 }),
            },
        ),
    ];
    let mut g = c.benchmark_group("medium");
    for (name, params) in cases {
        let mut ch = Channel::new(1, 2, 0);
        let mut k = 0u64;
        g.bench_function(format!("{name}/per_message"), |b| {
            b.iter(|| {
                k += 1;
                let times = ((k - 1) * 20_000_000, k * 20_000_000);
                black_box(ch.send(k, times, &|_| params, Some(2.5)))
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
