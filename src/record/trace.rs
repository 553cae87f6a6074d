//! A recording as the estimator's trace: one robot's ticks, each with what its agent's
//! estimator was given — the boxes it read (`detections`, or the attacker's
//! `detections_attacked` for a target: an agent on the learned detector publishes its own
//! detections, so a detector run's boxes are recorded too), its VIO's velocity minus v_ref(k)
//! and camera rotation, the tick's time from the boxes' stamp — and the recorded truth
//! (`advswarm replay --mcap`).

use super::read::Reading;
use advswarm_agent::camera::PinholeCamera;
use advswarm_agent::localization::BoxObservation;
use advswarm_agent::pipeline::attitude_from_wxyz;
use advswarm_agent::trace::TraceLine;
use advswarm_experiment::Experiment;
use advswarm_protocol::{Detections, Key, RobotId, Topic, Truth, Vio, decode, decode_header};
use anyhow::Context;
use nalgebra::{Rotation3, Vector3};
use std::collections::BTreeMap;
use std::path::Path;

/// One tick of the trace: its number, the line and the camera rotation it carries.
pub struct Tick {
    pub k: u64,
    pub line: TraceLine,
    pub r_wc: Rotation3<f64>,
}

/// What a recording holds of one robot, and what it lacks.
pub struct RobotTrace {
    pub ticks: Vec<Tick>,
    /// Ticks with boxes but no VIO, or VIO but no boxes: the agent ran no tick there either.
    pub incomplete: u64,
    /// Payloads on the robot's keys that did not decode.
    pub undecodable: u64,
    /// Messages on its keys of another run, or naming another robot: left out.
    pub refused: u64,
    /// The key the boxes came from.
    pub boxes_key: String,
}

#[derive(Default)]
struct Parts {
    detections: Option<Detections>,
    vio: Option<Vio>,
    truth: Option<[f64; 3]>,
}

/// Robot `robot`'s trace in recording `file` of experiment `exp`.
pub fn robot_trace(file: &Path, exp: &Experiment, robot: &str) -> anyhow::Result<RobotTrace> {
    let index = exp.robot_index(robot).with_context(|| {
        let names: Vec<&str> = exp.robot_ids().iter().map(|r| r.as_str()).collect();
        format!("--robot {robot}: not a robot of the experiment ({})", names.join(", "))
    })?;
    let id = RobotId::new(robot).context("--robot")?;
    let boxes_topic = exp.detections_topic(index);
    let key_of =
        |topic| Key::per_robot(exp.swarm().clone(), id.clone(), topic).map(|k| k.to_string());
    let (boxes_key, vio_key, truth_key) =
        (key_of(boxes_topic)?, key_of(Topic::Vio)?, key_of(Topic::Truth)?);
    let camera = PinholeCamera::new(&exp.estimator.camera).context("[estimator.camera]")?;
    let calibration = (exp.estimator.camera.width, exp.estimator.camera.height);
    let reference = exp.coordination.reference;

    // The run of the recording's first message (a recorder on a shared router may have heard
    // others), and only what names this robot: as its agent refused the rest.
    let run = super::play::run_of(file)?;
    let mut by_tick: BTreeMap<u64, Parts> = BTreeMap::new();
    let (mut undecodable, mut refused) = (0, 0);
    let mut reading = Reading::open(file)?;
    for m in reading.by_ref() {
        if m.key != boxes_key && m.key != vio_key && m.key != truth_key {
            continue;
        }
        let Ok(header) = decode_header(&m.data) else {
            undecodable += 1;
            continue;
        };
        if header.run != run || header.robot != id {
            refused += 1;
            continue;
        }
        // The first of a tick, as the agent takes it (a resent tick's copy is dropped).
        let k = header.tick;
        let decoded = if m.key == boxes_key {
            decode::<Detections>(&m.data).map(|d| {
                by_tick.entry(k).or_default().detections.get_or_insert(d);
            })
        } else if m.key == vio_key {
            decode::<Vio>(&m.data).map(|v| {
                by_tick.entry(k).or_default().vio.get_or_insert(v);
            })
        } else {
            decode::<Truth>(&m.data).map(|t| {
                by_tick.entry(k).or_default().truth.get_or_insert(t.position);
            })
        };
        if decoded.is_err() {
            undecodable += 1;
        }
    }
    if let Some(why) = &reading.ended_early {
        eprintln!("replay: {} ends early ({why}): replaying what came before", file.display());
    }
    let mut ticks = Vec::new();
    let mut incomplete = 0;
    for (k, parts) in by_tick {
        let (Some(d), Some(v)) = (parts.detections, parts.vio) else {
            incomplete += 1;
            continue;
        };
        // As the agent: boxes in the calibrated camera's pixels, v − v_ref(k), the tick's
        // time from its boxes' stamp.
        let boxes = match crate::node::agent::to_calibration(
            (d.image_width, d.image_height),
            calibration,
        ) {
            Some([sx, sy]) => d
                .boxes
                .iter()
                .map(|b| BoxObservation {
                    class: i64::from(b.class),
                    conf: b.conf,
                    xywh: [b.xywh[0] * sx, b.xywh[1] * sy, b.xywh[2] * sx, b.xywh[3] * sy],
                })
                .collect(),
            None => Vec::new(),
        };
        let v_ref = reference.velocity(k);
        let velocity = Vector3::from(v.velocity) - Vector3::new(v_ref.x, v_ref.y, 0.0);
        let r_wc = camera.r_wc(&attitude_from_wxyz(&v.attitude));
        let mut row_major = [0.0; 9];
        for (i, x) in row_major.iter_mut().enumerate() {
            *x = r_wc.matrix()[(i / 3, i % 3)];
        }
        let line = TraceLine {
            t: d.header.stamp_ns as f64 * 1e-9,
            r_wc: row_major,
            y_vel: Some(velocity.into()),
            boxes,
            p_true: parts.truth,
        };
        ticks.push(Tick { k, line, r_wc });
    }
    Ok(RobotTrace { ticks, incomplete, undecodable, refused, boxes_key })
}
