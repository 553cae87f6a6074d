//! The camera renderer (issue 7): one 640×480 frame of Exp. 1's view (robot 1 at 3 m, robot 2
//! beside it), with the default style (antialiased silhouettes, sensor noise) and with blur.
//!
//! `cargo bench -p advswarm-sim --bench render`; figures in BENCHMARKS.md. In test mode
//! (`cargo test --benches`) each benchmark runs once.

use advswarm_agent::camera::PinholeCamera;
use advswarm_sim::render::{DronePose, RenderConfig, Renderer, Style, View};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector3};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let r = Renderer::new(
        PinholeCamera::reference(),
        RenderConfig::default(),
        [0.47, 0.28],
        [0.175, 0.041],
    )
    .expect("valid renderer");
    let att = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    let view = View { position: Vector3::new(0.45, -3.0, 0.7), r_wc: r.camera().r_wc(&att) };
    let other = [DronePose { position: Vector3::new(-0.75, -3.3, 0.7), attitude: att }];
    let mut img = Vec::new();
    let mut g = c.benchmark_group("render");
    g.bench_function("exp1_view_640x480", |b| {
        b.iter(|| black_box(r.render(&view, &other, None, 3, &mut img)))
    });
    let blurred = Style { blur_px: 2, ..Style::default() };
    g.bench_function("exp1_view_640x480_blur2", |b| {
        b.iter(|| black_box(r.render(&view, &other, Some(&blurred), 3, &mut img)))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
