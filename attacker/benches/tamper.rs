//! `Tamper::apply` per message: pass-through, b = 10 and b = 1 000 spurious boxes on a frame
//! with one target box (K = 1000).

use std::hint::black_box;

use advswarm_attacker::{AttackConfig, Detection, SpuriousConfig, Tamper};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};

const K: u64 = 1000;

fn bench_apply(c: &mut Criterion) {
    let frame = [Detection { class: 81, conf: 0.8, xywh: [320.0, 240.0, 50.0, 30.0] }];
    let mut group = c.benchmark_group("tamper_apply");
    for b in [0u32, 10, 1000] {
        let cfg = if b == 0 {
            AttackConfig::default()
        } else {
            AttackConfig {
                spurious: Some(SpuriousConfig {
                    b,
                    q: 0.75,
                    noise_scale: Default::default(),
                    schedule: None,
                    window: None,
                }),
                ..AttackConfig::default()
            }
        };
        let mut tamper = Tamper::new(&cfg, K, 1, 0).expect("valid config");
        group.throughput(Throughput::Elements(u64::from(b.max(1))));
        let mut tick = 0u64;
        group.bench_function(BenchmarkId::new("spurious_b", b), |bench| {
            bench.iter(|| {
                tick = (tick + 1) % K;
                black_box(tamper.apply(black_box(tick), black_box(&frame), 640, 480))
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_apply);
criterion_main!(benches);
