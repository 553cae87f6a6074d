//! Fuzz entry `config` (fuzz/fuzz_targets/config.rs runs it under libFuzzer,
//! experiment/tests/fuzz_regressions.rs over the corpus on stable): the input is a TOML file,
//! read three times: as `advswarm replay --config` reads it (an `EstimatorConfig`), as a whole
//! experiment file (`ExperimentConfig` and `Experiment::from_config`: every section, the
//! cross-section validation and σ(t)), and through the sections the libraries own
//! (`[estimator]`, `[coordination]`, `[world]`, `[attack]`, `[perception.detector]`,
//! `[perception.render]`, and `[experiment] ticks` and `seed`, which the attack is checked
//! against). Each is parsed as `advswarm_experiment::config::parse_toml` parses a file;
//! what validates is built and run briefly as the processes would: the world stepped and
//! sensed, one pipeline closing the loop on its boxes, the attack applied to them.
//!
//! Harness bound: the attack's trial schedule is drawn for at most 10⁴ ticks (its cost is linear
//! in K, up to the documented 10⁸), so that one input stays milliseconds.

use advswarm_agent::camera::PinholeCamera;
use advswarm_agent::estimator::{Estimator, EstimatorConfig};
use advswarm_agent::localization::BoxObservation;
use advswarm_agent::perception::config::DetectorConfig;
use advswarm_agent::pipeline::{
    CoordinationConfig, Odometry, Pipeline, PipelineConfig, TickInput, attitude_from_wxyz,
};
use advswarm_attacker::{AttackConfig, Tamper};
use advswarm_experiment::config::parse_toml;
use advswarm_experiment::{Experiment, ExperimentConfig};
use advswarm_protocol::Detection;
use advswarm_sim::render::{RenderConfig, Renderer};
use advswarm_sim::{DroneSpec, World, WorldConfig};
use nalgebra::{Vector2, Vector3};
use serde::Deserialize;

/// The sections of an experiment file the libraries own; the others are ignored here.
#[derive(Debug, Default, Deserialize)]
struct Sections {
    #[serde(default)]
    experiment: Header,
    estimator: Option<EstimatorConfig>,
    coordination: Option<CoordinationConfig>,
    world: Option<WorldConfig>,
    attack: Option<AttackConfig>,
    #[serde(default)]
    perception: Perception,
}

/// `[experiment]`: what the attack is checked against.
#[derive(Debug, Default, Deserialize)]
struct Header {
    ticks: Option<u64>,
    seed: Option<u64>,
}

/// `[perception]`: the library parts.
#[derive(Debug, Default, Deserialize)]
struct Perception {
    detector: Option<DetectorConfig>,
    render: Option<RenderConfig>,
}

/// Most ticks the attack's schedule is drawn for (see the module docs).
const MAX_FUZZ_TICKS: u64 = 10_000;
/// Spurious boxes per frame beyond which the attack is built but not applied (cost only).
const MAX_APPLIED_SPURIOUS: u32 = 1_000;

/// The oracle's boxes as the estimator reads them.
fn observations(boxes: &[Detection]) -> Vec<BoxObservation> {
    boxes
        .iter()
        .map(|d| BoxObservation { class: i64::from(d.class), conf: d.conf, xywh: d.xywh })
        .collect()
}

/// A world of two drones, stepped and sensed; robot 0 flown by a pipeline on its own boxes,
/// through the attack when there is one.
fn fly(world: &WorldConfig, mut pipeline: Pipeline, mut attack: Option<&mut Tamper>) {
    let drones = [
        DroneSpec { name: "r1".into(), position: [-2.2, 0.0, 0.8], yaw: 0.0 },
        DroneSpec { name: "r2".into(), position: [-2.2, 1.0, 0.8], yaw: 0.1 },
    ];
    let Ok(mut world) = World::new(world, &drones, 1) else { panic!("a validated world builds") };
    for k in 0..4u64 {
        let Some(sensed) = world.sense(0) else { panic!("robot 0 exists") };
        let _ = world.sense(1);
        let _ = world.truth(0);
        let boxes = match attack.as_deref_mut() {
            Some(t) => {
                t.apply(k, &sensed.detections, sensed.image_width, sensed.image_height).boxes
            }
            None => sensed.detections.clone(),
        };
        let odometry = Odometry {
            attitude: attitude_from_wxyz(&sensed.attitude),
            velocity: Vector3::from(sensed.velocity),
            height: Some(sensed.height),
        };
        let boxes = observations(&boxes);
        let t = k as f64 * pipeline_dt();
        let input = TickInput { k, t, boxes: &boxes, odometry: &odometry, neighbours: &[] };
        let rc = match pipeline.tick(&input) {
            Ok(report) => [report.rc.roll, report.rc.pitch, report.rc.throttle, report.rc.yaw],
            Err(_) => [0; 4],
        };
        if let Err(e) = world.step(pipeline_dt(), &[rc, [0; 4]]) {
            // A world that validated steps at the run's tick, unless the sub-steps are too many.
            assert!(matches!(e, advswarm_sim::WorldError::TooManySubsteps { .. }), "{e}");
            return;
        }
    }
}

/// The tick the harness flies at, s (the paper's 35 ms).
fn pipeline_dt() -> f64 {
    0.035
}

/// The entry: never panics, whatever `data` is.
pub fn run(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    // The whole experiment file, as every process of a run loads it.
    if let Ok(cfg) = parse_toml::<ExperimentConfig>(text) {
        let _ = Experiment::from_config(cfg);
    }
    // `advswarm replay --config`.
    if let Ok(cfg) = parse_toml::<EstimatorConfig>(text) {
        let _ = Estimator::new(&cfg);
    }
    let Some(s) = parse_toml::<Sections>(text).ok() else { return };
    let estimator = s.estimator.unwrap_or_default();
    let estimator_ok = Estimator::new(&estimator).is_ok();
    let coordination = s.coordination.unwrap_or_default();
    let coordination_ok = coordination.validate().is_ok();
    if let Some(d) = &s.perception.detector {
        let _ = d.validate();
    }
    let world = s.world.unwrap_or_default();
    let world_ok = world.validate().is_ok();
    if let Some(r) = s.perception.render {
        let o = &world.oracle;
        if let Ok(camera) = PinholeCamera::new(&world.camera) {
            let _ = Renderer::new(camera, r, o.landmark_size, o.drone_size);
        }
    }
    let ticks = s.experiment.ticks.unwrap_or(1_000).clamp(1, MAX_FUZZ_TICKS);
    let mut tamper = match &s.attack {
        Some(a) => match Tamper::new(a, ticks, s.experiment.seed.unwrap_or(1), 0) {
            Ok(t) => Some(t),
            Err(_) => return,
        },
        None => None,
    };
    let spurious = s.attack.as_ref().and_then(|a| a.spurious.as_ref()).map_or(0, |sp| sp.b);
    if spurious > MAX_APPLIED_SPURIOUS {
        tamper = None;
    }
    if !(estimator_ok && coordination_ok && world_ok) {
        return;
    }
    let pipeline = PipelineConfig {
        estimator,
        coordination,
        start: Default::default(),
        nominal_dt: pipeline_dt(),
        offsets: vec![Vector2::zeros(), Vector2::new(0.0, 1.0)],
        index: 0,
    };
    let Ok(pipeline) = Pipeline::new(&pipeline) else {
        panic!("validated sections build a pipeline")
    };
    fly(&world, pipeline, tamper.as_mut());
}
