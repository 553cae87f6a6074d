//! The per-tick cost of every attack monitor together (`Monitors::step`: the NIS window, both
//! CUSUMs, the observability band, the sight check of every neighbour's claim against the
//! frame's drone boxes and the residual observer of every neighbour's state) at N = 7 and N = 50 neighbours. `cargo bench -p advswarm-agent --bench
//! monitors`; in test mode (`cargo test --benches`) each benchmark runs once.

use advswarm_agent::camera::{CameraConfig, PinholeCamera};
use advswarm_agent::localization::BoxObservation;
use advswarm_agent::monitor::residual::Reported;
use advswarm_agent::monitor::sight::{Claim, SightInput};
use advswarm_agent::monitor::{MonitorConfig, Monitors, TickObservation};
use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let camera = PinholeCamera::new(&CameraConfig::default()).expect("camera");
    // Camera z forward = world y, x right = world x, y down = −z.
    let r_wc = Rotation3::from_matrix_unchecked(Matrix3::new(
        1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0,
    ));
    let own = Vector3::new(0.0, -4.0, 0.7);
    for n in [7usize, 50] {
        // Neighbours spread ahead of the camera, the first three seen as drone boxes.
        let claims: Vec<Claim> = (0..n)
            .map(|j| Claim {
                neighbour: j + 1,
                position: own
                    + Vector3::new(0.4 * (j as f64 - n as f64 / 2.0), 1.0 + 0.1 * j as f64, 0.0),
                cov: Matrix3::identity() * 0.01,
            })
            .collect();
        let boxes: Vec<BoxObservation> = claims
            .iter()
            .take(3)
            .filter_map(|cl| {
                let p_c = r_wc.inverse() * (cl.position - own);
                let (u, v) = camera.project(&p_c)?;
                let w = camera.fx * 0.175 / p_c.z;
                Some(BoxObservation { class: 80, conf: 0.9, xywh: [u, v, w, w * 0.041 / 0.175] })
            })
            .chain(std::iter::once(BoxObservation {
                class: 81,
                conf: 0.95,
                xywh: [320.0, 240.0, 60.0, 30.0],
            }))
            .collect();
        let mut reported: Vec<Reported> = claims
            .iter()
            .map(|cl| Reported {
                neighbour: cl.neighbour,
                t: 0.0,
                position: cl.position.xy(),
                velocity: Vector2::zeros(),
            })
            .collect();
        let mut monitors = Monitors::new(&MonitorConfig::default()).expect("defaults");
        let mut k = 0u64;
        c.bench_function(&format!("monitors_step_all_n{n}"), |b| {
            b.iter(|| {
                k += 1;
                for r in &mut reported {
                    r.t = k as f64 * 0.035;
                }
                let obs = TickObservation {
                    nis: Some(2.5 + (k % 7) as f64 * 0.1),
                    measured: !k.is_multiple_of(10),
                    any_gated: k.is_multiple_of(20),
                    dt: 0.035,
                    sight: Some(SightInput {
                        camera: &camera,
                        r_wc,
                        boxes: &boxes,
                        own_position: own,
                        own_cov: Matrix3::identity() * 0.01,
                        claims: &claims,
                    }),
                    reported: &reported,
                };
                black_box(monitors.step(k, black_box(&obs)))
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
