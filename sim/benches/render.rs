//! The camera renderer: one 640×480 frame of Exp. 1's view (robot 1 at 3 m,
//! robot 2 beside it), with the default style (antialiased silhouettes, sensor noise) and with
//! blur, by both engines in one run (the ray caster, then the raster).
//!
//! `cargo bench -p advswarm-sim --bench render`; figures in BENCHMARKS.md. In test mode
//! (`cargo test --benches`) each benchmark runs once.

use advswarm_agent::camera::PinholeCamera;
use advswarm_sim::render::{DronePose, Engine, RenderConfig, Renderer, Style, View};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{UnitQuaternion, Vector3};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("render");
    for (name, engine) in [("raycast", Engine::Raycast), ("raster", Engine::Raster)] {
        let cfg = RenderConfig { engine, ..RenderConfig::default() };
        let r = Renderer::new(PinholeCamera::reference(), cfg, [0.47, 0.28], [0.175, 0.041])
            .expect("valid renderer");
        let att = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let view = View { position: Vector3::new(0.45, -3.0, 0.7), r_wc: r.camera().r_wc(&att) };
        let other = [DronePose { position: Vector3::new(-0.75, -3.3, 0.7), attitude: att }];
        let mut img = Vec::new();
        g.bench_function(format!("{name}/exp1_view_640x480"), |b| {
            b.iter(|| black_box(r.render(&view, &other, None, 3, &mut img)))
        });
        // The ends of Exp. 1's sweep (y from about -2.1 to -5.5 m): near, the landmark's
        // rectangle is four times the pixels it is at 3 m.
        for (range, y) in [("near_2.1m", -2.1), ("far_5.5m", -5.5)] {
            let view = View { position: Vector3::new(0.3, y, 0.7), r_wc: view.r_wc };
            let other = [DronePose { position: Vector3::new(-0.6, y - 0.05, 0.7), attitude: att }];
            g.bench_function(format!("{name}/exp1_{range}_640x480"), |b| {
                b.iter(|| black_box(r.render(&view, &other, None, 3, &mut img)))
            });
        }
        let blurred = Style { blur_px: 2, ..Style::default() };
        g.bench_function(format!("{name}/exp1_view_640x480_blur2"), |b| {
            b.iter(|| black_box(r.render(&view, &other, Some(&blurred), 3, &mut img)))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
