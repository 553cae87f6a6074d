//! W-MSR's consensus term against eq. ctrl_pr's plain one, at N = 7 and N = 50 neighbours, and
//! the exhaustive (f+1, f+1)-robustness check of a graph at 7 and 12 robots (run once per graph
//! of σ(t), not per tick). `cargo bench -p advswarm-agent --bench resilient`; in test mode
//! (`cargo test --benches`) each benchmark runs once.

use advswarm_agent::coordination::{ConsensusTerm, Neighbour, robustness, trimmed_term};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector2;
use std::hint::black_box;

/// `n` neighbours spread around the own value, one of them lying by 100 m.
fn neighbours(n: usize) -> Vec<Neighbour> {
    (0..n)
        .map(|j| {
            let s = (j as f64 * 1.7).sin();
            let lie = if j == 0 { 100.0 } else { 0.0 };
            Neighbour::new(1.0, Vector2::new(0.3 * s + lie, -0.2 * s), Vector2::zeros())
        })
        .collect()
}

fn bench(c: &mut Criterion) {
    let own = Vector2::new(0.01, -0.02);
    let zero = Vector2::zeros();
    for n in [7, 50] {
        let ns = neighbours(n);
        c.bench_function(&format!("consensus_term_plain_n{n}"), |b| {
            b.iter(|| ConsensusTerm::compute(black_box(&own), &zero, black_box(&ns)))
        });
        c.bench_function(&format!("consensus_term_wmsr_f1_n{n}"), |b| {
            b.iter(|| trimmed_term(black_box(&own), &zero, black_box(&ns), 1))
        });
    }
    for n in [7, 12] {
        let complete = move |i: usize, j: usize| if i != j { 1.0 } else { 0.0 };
        c.bench_function(&format!("robustness_2_2_complete_n{n}"), |b| {
            b.iter(|| robustness(black_box(n), complete, 2, 2))
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
