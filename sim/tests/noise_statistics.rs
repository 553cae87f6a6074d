//! Sample statistics of the sensor noise against the configured σ (within 10 %).

mod common;

use advswarm_sim::WorldConfig;
use common::{one, quiet};
use nalgebra::{Quaternion, UnitQuaternion};

const N: usize = 20_000;

/// Sample mean and standard deviation.
fn mean_std(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

fn assert_sigma(name: &str, xs: &[f64], sigma: f64) {
    let (mean, std) = mean_std(xs);
    assert!((std / sigma - 1.0).abs() < 0.1, "{name}: std {std} vs σ {sigma}");
    // The mean of N draws has std σ/√N; 5 of those is a generous bound.
    assert!(mean.abs() < 5.0 * sigma / (xs.len() as f64).sqrt(), "{name}: mean {mean}");
}

fn quat(q: [f64; 4]) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
}

#[test]
fn vio_and_height_noise_have_the_configured_sigma() {
    let mut cfg = quiet();
    cfg.vio = WorldConfig::default().vio;
    let mut w = one(&cfg, [-2.0, 0.5, 1.0], 0.4);
    let truth = w.truth(0).unwrap();
    let q_true = quat(truth.attitude);
    let mut v = [vec![], vec![], vec![]];
    let mut att = [vec![], vec![], vec![]];
    let mut h = vec![];
    for _ in 0..N {
        let s = w.sense(0).unwrap();
        assert_eq!(s.velocity_var, [0.05f64.powi(2); 3]);
        for ((v, sensed), true_v) in v.iter_mut().zip(s.velocity).zip(truth.velocity) {
            v.push(sensed - true_v);
        }
        // The error rotation R_err = R_sensed R_true⁻¹, as roll/pitch/yaw.
        let (r, p, y) = (quat(s.attitude) * q_true.inverse()).euler_angles();
        att[0].push(r);
        att[1].push(p);
        att[2].push(y);
        h.push(s.height - truth.position[2]);
    }
    for k in 0..3 {
        assert_sigma(&format!("velocity[{k}]"), &v[k], 0.05);
        assert_sigma(&format!("attitude[{k}]"), &att[k], 0.2f64.to_radians());
    }
    assert_sigma("height", &h, 0.01);
}

#[test]
fn oracle_noise_has_the_configured_sigma() {
    let mut cfg = quiet();
    cfg.oracle.centre_sigma_px = 1.0;
    cfg.oracle.size_sigma_rel = 0.01;
    let mut w = one(&cfg, [-2.0, 0.0, 1.0], 0.0);
    // The noise-free box (see tests/oracle.rs).
    let (x0, y0, w0, h0) = (312.89515447, 409.948817259, 134.545018197, 80.139096351);
    let mut e = [vec![], vec![], vec![], vec![]];
    for _ in 0..N {
        let [x, y, bw, bh] = w.sense(0).unwrap().detections[0].xywh;
        e[0].push(x - x0);
        e[1].push(y - y0);
        e[2].push(bw / w0 - 1.0);
        e[3].push(bh / h0 - 1.0);
    }
    assert_sigma("centre x", &e[0], 1.0);
    assert_sigma("centre y", &e[1], 1.0);
    assert_sigma("width", &e[2], 0.01);
    assert_sigma("height", &e[3], 0.01);
}

#[test]
fn zero_sigma_means_no_noise() {
    let mut w = one(&quiet(), [-2.0, 0.0, 1.0], 0.4);
    let truth = w.truth(0).unwrap();
    for _ in 0..10 {
        let s = w.sense(0).unwrap();
        assert_eq!((s.velocity, s.velocity_var, s.height), (truth.velocity, [0.0; 3], 1.0));
        assert_eq!(s.attitude, truth.attitude);
    }
}
