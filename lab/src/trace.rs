//! A recording as the estimator's trace: one robot's ticks, each with what its agent's
//! estimator was given — the boxes it read (`detections`, or the attacker's
//! `detections_attacked` for a target: an agent on the learned detector publishes its own
//! detections, so a detector run's boxes are recorded too), its VIO's velocity minus v_ref(k)
//! and camera rotation, the tick's time from the boxes' stamp — and the recorded truth
//! (`advswarm replay --mcap`).

use advswarm_agent::camera::PinholeCamera;
use advswarm_agent::localization::BoxObservation;
use advswarm_agent::pipeline::attitude_from_wxyz;
use advswarm_agent::trace::TraceLine;
use advswarm_bus::record::read::Reading;
use advswarm_experiment::Experiment;
use advswarm_protocol::{Detections, Key, RobotId, Topic, Truth, Vio, decode, decode_header};
use anyhow::Context;
use nalgebra::{Rotation3, Vector3};
use std::collections::BTreeMap;
use std::path::Path;

/// One tick of the trace: its number, the line and the camera rotation it carries.
pub struct Tick {
    /// Tick k.
    pub k: u64,
    /// Its line, as `advswarm replay` reads one.
    pub line: TraceLine,
    /// The camera's rotation world-from-camera at the tick.
    pub r_wc: Rotation3<f64>,
}

/// What a recording holds of one robot, and what it lacks.
pub struct RobotTrace {
    /// The ticks with both boxes and VIO, in order.
    pub ticks: Vec<Tick>,
    /// Ticks with boxes but no VIO, or VIO but no boxes: the agent ran no tick there either.
    pub incomplete: u64,
    /// Payloads on the robot's keys that did not decode.
    pub undecodable: u64,
    /// Messages on its keys of another run, or naming another robot: left out.
    pub refused: u64,
    /// The key the boxes came from.
    pub boxes_key: String,
    /// Why the recording ended before its end (damaged: cut, or a chunk that does not read),
    /// when it did; what came before is in `ticks`.
    pub ended_early: Option<String>,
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
    let run = advswarm_bus::record::read::run_of(file)?;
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
    let ended_early = reading.ended_early.clone();
    let mut ticks = Vec::new();
    let mut incomplete = 0;
    for (k, parts) in by_tick {
        let (Some(d), Some(v)) = (parts.detections, parts.vio) else {
            incomplete += 1;
            continue;
        };
        // As the agent: boxes in the calibrated camera's pixels, v − v_ref(k), the tick's
        // time from its boxes' stamp.
        let boxes = match advswarm_agent::camera::to_calibration(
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
    Ok(RobotTrace { ticks, incomplete, undecodable, refused, boxes_key, ended_early })
}

#[cfg(test)]
mod tests {
    use advswarm_bus::record::{Recorder, RecorderOptions};
    use advswarm_protocol::{Header, RobotId, encode};
    use zenoh::bytes::{Encoding, ZBytes};
    use zenoh::key_expr::KeyExpr;

    fn key(k: &'static str) -> KeyExpr<'static> {
        KeyExpr::new(k).unwrap()
    }

    fn bytes() -> Encoding {
        Encoding::ZENOH_BYTES
    }

    #[test]
    fn a_trace_takes_only_its_runs_messages_that_name_its_robot() {
        use advswarm_protocol::{Detection, Detections, Vio};
        let config = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
            .join("configs/paper/exp01.toml");
        let exp = advswarm_experiment::Experiment::load(&config).unwrap();
        let swarm = exp.swarm().clone();
        let header = |robot: &str, k: u64, run: u64| {
            Header::new(swarm.clone(), RobotId::new(robot).unwrap(), k, k * 35_000_000).in_run(run)
        };
        let boxes = |robot: &str, k: u64, run: u64, conf: f64| {
            encode(&Detections {
                header: header(robot, k, run),
                image_width: 640,
                image_height: 480,
                boxes: vec![Detection { class: 81, conf, xywh: [320.0, 240.0, 60.0, 40.0] }],
            })
        };
        let vio = |k: u64, run: u64| {
            encode(&Vio {
                header: header("r1", k, run),
                velocity: [0.0; 3],
                attitude: [1.0, 0.0, 0.0, 0.0],
                velocity_var: None,
                height: None,
            })
        };
        let dir = tempfile::TempDir::new().unwrap();
        let path = dir.path().join("two-runs.mcap");
        let recorder = Recorder::create(&path, RecorderOptions::default()).unwrap();
        let sink = recorder.sink();
        let put =
            |k: &'static str, data: Vec<u8>| sink.put_raw(key(k), bytes(), ZBytes::from(data), 1);
        let (det, v) = ("advswarm/paper/r1/detections", "advswarm/paper/r1/vio");
        for k in 0..5 {
            // Before run 7's own: another run's boxes of the same tick (a recorder on a shared
            // router), and r2's boxes on r1's key.
            if k > 0 {
                put(det, boxes("r1", k, 9, 0.11));
                put(det, boxes("r2", k, 7, 0.22));
            }
            put(det, boxes("r1", k, 7, 0.9));
            put(v, vio(k, 7));
        }
        drop(sink);
        recorder.finish().unwrap();
        let trace = super::robot_trace(&path, &exp, "r1").unwrap();
        assert_eq!((trace.ticks.len(), trace.refused, trace.undecodable), (5, 8, 0));
        for t in &trace.ticks {
            assert_eq!(t.line.boxes.len(), 1);
            assert_eq!(t.line.boxes[0].conf, 0.9, "tick {}: run 7's own boxes", t.k);
        }
    }
}
