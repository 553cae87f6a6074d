//! One agent iteration at m candidate boxes: localize every candidate, gate and associate, filter,
//! observability (the [`Estimator`] step), then the consensus law with four neighbours, tilt
//! saturation and the Tello rc mapping — everything the paper's 35 ms loop did after the detector.
//!
//! The m boxes are one true jackal box plus m − 1 spurious boxes made as the attack model says
//! (each corner c → clamp(c + U(−q c, q c)), q = 0.75, same class, confidence min(1.1 pr, 0.99)),
//! so a quarter of them are degenerate or off the image and most of the rest are gated out: the
//! overload case of Exp. 12–16 scaled up. `cargo bench --bench iteration`; figures in
//! BENCHMARKS.md.
//!
//! Two groups: `iteration` joins the stages by hand (the estimator step and the coordination
//! chain), `pipeline` runs the agent crate's [`Pipeline::tick`], the code the agents run, on the
//! same frames; their ratio is what the pipeline's own bookkeeping costs.

use advswarm_agent::camera::PinholeCamera;
use advswarm_agent::coordination::consensus::{ConsensusController, Neighbour, OwnEstimate};
use advswarm_agent::coordination::reference::ReferenceVelocity;
use advswarm_agent::coordination::tello_rc::TelloRcConfig;
use advswarm_agent::coordination::tilt::{TiltSaturation, tilt_from_acceleration};
use advswarm_agent::estimator::{Estimator, EstimatorConfig, StepInput};
use advswarm_agent::initiation::TrackStart;
use advswarm_agent::localization::BoxObservation;
use advswarm_agent::pipeline::{
    CoordinationConfig, NeighbourState, Odometry, Pipeline, PipelineConfig, TickInput,
};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use nalgebra::{Rotation3, Vector2, Vector3};
use std::hint::black_box;

/// Frames generated per size; the benchmark cycles through them so that the gate sees fresh
/// geometry every iteration without the generator inside the timed loop.
const FRAMES: usize = 32;
/// Robot minus landmark (m, world): 2.2 m behind the jackal, 0.75 m up, as in the paper's flights.
const P_TRUE: [f64; 3] = [-2.2, 0.1, 0.75];
const SPURIOUS_Q: f64 = 0.75;

/// xorshift64*: reproducible test data without a dependency; not used for anything but inputs.
struct XorShift(u64);

impl XorShift {
    fn next_f64(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

/// The jackal's box seen from `P_TRUE` through the level reference camera, with pixel noise.
fn true_box(camera: &PinholeCamera, r_wc: &Rotation3<f64>, rng: &mut XorShift) -> BoxObservation {
    let landmark_c = -(r_wc.inverse() * Vector3::from(P_TRUE));
    let (u, v) = camera.project(&landmark_c).unwrap_or((camera.cx, camera.cy));
    let w = camera.fx * 0.47 / landmark_c.z;
    let h = camera.fy * 0.28 / landmark_c.z;
    BoxObservation {
        class: 81,
        conf: rng.uniform(0.75, 0.95),
        xywh: [u + rng.uniform(-1.0, 1.0), v + rng.uniform(-1.0, 1.0), w, h],
    }
}

/// One spurious box from the nominal one (DESIGN.md, "Attack model").
fn spurious(nominal: &BoxObservation, rng: &mut XorShift) -> BoxObservation {
    let [x, y, w, h] = nominal.xywh;
    let corners = [x - w / 2.0, y - h / 2.0, x + w / 2.0, y + h / 2.0];
    let limits = [640.0, 480.0, 640.0, 480.0];
    let mut c = [0.0; 4];
    for i in 0..4 {
        let d = SPURIOUS_Q * corners[i];
        c[i] = (corners[i] + rng.uniform(-d, d)).clamp(0.0, limits[i]);
    }
    BoxObservation {
        class: 81,
        conf: (1.1 * nominal.conf).min(0.99),
        xywh: [(c[0] + c[2]) / 2.0, (c[1] + c[3]) / 2.0, c[2] - c[0], c[3] - c[1]],
    }
}

fn frames(m: usize, camera: &PinholeCamera, r_wc: &Rotation3<f64>) -> Vec<Vec<BoxObservation>> {
    let mut rng = XorShift(0x9E37_79B9_7F4A_7C15 ^ m as u64);
    (0..FRAMES)
        .map(|_| {
            let nominal = true_box(camera, r_wc, &mut rng);
            let mut boxes = Vec::with_capacity(m);
            boxes.push(nominal);
            boxes.extend((1..m).map(|_| spurious(&nominal, &mut rng)));
            // The true box anywhere in the list, as a detector would emit it.
            let at = (rng.next_f64() * m as f64) as usize;
            boxes.swap(0, at.min(m - 1));
            boxes
        })
        .collect()
}

/// The coordination half of the iteration: eq. ctrl_pr over four neighbours of the reference
/// five-drone graph, v̇_ref, tilt with saturation and the rc mapping.
struct Coordination {
    controller: ConsensusController,
    reference: ReferenceVelocity,
    saturation: TiltSaturation,
    rc: TelloRcConfig,
    neighbours: [Neighbour; 4],
}

impl Coordination {
    fn new() -> Self {
        let n = |x: f64, y: f64| {
            Neighbour::new(1.0, Vector2::new(x - 2.2, y), Vector2::new(x + 0.02, y - 0.01))
        };
        Self {
            controller: ConsensusController::default(),
            reference: ReferenceVelocity::default(),
            saturation: TiltSaturation::default(),
            rc: TelloRcConfig::default(),
            neighbours: [n(-0.9, 0.0), n(0.9, 0.0), n(0.0, 0.9), n(0.0, -0.9)],
        }
    }

    fn step(&self, k: u64, dt: f64, x: &[f64; 6]) -> i8 {
        let v_ref = self.reference.velocity(k);
        let own = OwnEstimate::from_absolute_velocity(
            Vector2::new(x[0], x[1]),
            Vector2::new(x[3], x[4]),
            v_ref,
        );
        let rate = self.reference.rate(k, dt).unwrap_or_default();
        let out = self.controller.control(&own, &Vector2::zeros(), self.neighbours, &rate);
        let u = out.map(|o| o.u).unwrap_or_default();
        let tilt = tilt_from_acceleration(&u, 0.0).unwrap_or_default();
        let (tilt, _) = self.saturation.apply(&tilt);
        self.rc.from_tilt(&tilt, 0.0, 0.0).command.roll
    }
}

fn iteration(c: &mut Criterion) {
    let camera = PinholeCamera::reference();
    let r_wc = camera.r_bc; // level body, yaw 0: R_WC = R_BC
    let coordination = Coordination::new();
    let mut group = c.benchmark_group("iteration");
    for m in [1usize, 10, 100, 1_000, 10_000] {
        let frames = frames(m, &camera, &r_wc);
        let mut estimator = match Estimator::new(&EstimatorConfig::default()) {
            Ok(e) => e,
            Err(e) => panic!("the default configuration is valid: {e}"),
        };
        // Sanity, outside the timing: the pipeline must lock onto the true box, not drift off it.
        let (mut t, mut accepted) = (0.0, 0);
        for (j, boxes) in frames.iter().cycle().take(4 * FRAMES).enumerate() {
            t += 0.035;
            let input = StepInput { t, r_wc, velocity: Some(Vector3::zeros()), boxes };
            if let Ok(out) = estimator.step(&input) {
                accepted += usize::from(j >= FRAMES && out.accepted.is_some());
            }
        }
        eprintln!("m = {m}: {accepted}/{} steady-state frames associated", 3 * FRAMES);
        assert!(10 * accepted >= 9 * 3 * FRAMES, "the benchmark no longer tracks its true box");
        let mut i = 0usize;
        group.throughput(Throughput::Elements(m as u64));
        group.bench_with_input(BenchmarkId::from_parameter(m), &m, |b, _| {
            b.iter(|| {
                t += 0.035;
                let input = StepInput {
                    t,
                    r_wc,
                    velocity: Some(Vector3::zeros()),
                    boxes: &frames[i % FRAMES],
                };
                i += 1;
                let out = estimator.step(black_box(&input));
                let x = out.map(|o| (o.k, o.dt, o.state.x)).ok();
                x.map(|(k, dt, x)| coordination.step(k, dt, &x.into()))
            })
        });
    }
    group.finish();
}

/// The same frames through [`Pipeline::tick`] with four neighbours, as an agent runs them.
fn pipeline(c: &mut Criterion) {
    let camera = PinholeCamera::reference();
    let offsets = [(0.0, 0.0), (-0.9, 0.0), (0.9, 0.0), (0.0, 0.9), (0.0, -0.9)];
    let cfg = PipelineConfig {
        estimator: EstimatorConfig::default(),
        coordination: CoordinationConfig::default(),
        // Steer from the first tick, so that every timed tick runs the consensus law.
        start: TrackStart::Prior,
        nominal_dt: 0.035,
        offsets: offsets.iter().map(|&(x, y)| Vector2::new(x, y)).collect(),
        index: 0,
    };
    let neighbours: Vec<NeighbourState> = offsets[1..]
        .iter()
        .enumerate()
        .map(|(j, &(x, y))| NeighbourState { index: j + 1, weight: 1.0, position: [x - 2.2, y] })
        .collect();
    let odometry = Odometry {
        attitude: nalgebra::UnitQuaternion::identity(),
        velocity: Vector3::zeros(),
        height: Some(P_TRUE[2]),
    };
    let mut group = c.benchmark_group("pipeline");
    for m in [1usize, 10, 100, 1_000, 10_000] {
        let frames = frames(m, &camera, &camera.r_bc);
        let mut pipeline = match Pipeline::new(&cfg) {
            Ok(p) => p,
            Err(e) => panic!("the default configuration is valid: {e}"),
        };
        let (mut t, mut k, mut accepted) = (0.0, 0u64, 0);
        for (j, boxes) in frames.iter().cycle().take(4 * FRAMES).enumerate() {
            t += 0.035;
            let input = TickInput { k, t, boxes, odometry: &odometry, neighbours: &neighbours };
            k += 1;
            if let Ok(report) = pipeline.tick(&input) {
                accepted += usize::from(j >= FRAMES && report.accepted());
            }
        }
        assert!(10 * accepted >= 9 * 3 * FRAMES, "the pipeline no longer tracks its true box");
        group.throughput(Throughput::Elements(m as u64));
        group.bench_with_input(BenchmarkId::from_parameter(m), &m, |b, _| {
            b.iter(|| {
                t += 0.035;
                let boxes = &frames[k as usize % FRAMES];
                let input = TickInput { k, t, boxes, odometry: &odometry, neighbours: &neighbours };
                k += 1;
                pipeline.tick(black_box(&input)).map(|r| r.rc.roll).ok()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, iteration, pipeline);
criterion_main!(benches);
