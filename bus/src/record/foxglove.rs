//! Our messages in Foxglove's well-known schemas, for the Foxglove app: beside a recording's
//! verbatim CBOR channels (`advswarm record`, `run --record`) and on `advswarm view`'s live
//! WebSocket server. One [`Translator`] a stream; it keeps what a scene needs across messages
//! (the latest estimate of each robot, the graph in force).
//!
//! | our key | Foxglove topic | schema |
//! |---|---|---|
//! | `<robot>/camera`, `camera_attacked` (every Nth frame) | `/<robot>/image`, `/<robot>/image_attacked` | `foxglove.RawImage` (rgb8) |
//! | `<robot>/detections`, `detections_attacked` | `/<robot>/boxes`, `/<robot>/boxes_attacked` | `foxglove.ImageAnnotations` |
//! | `<robot>/state`, `<robot>/truth`, `topology`, `clock` | `/scene` | `foxglove.SceneUpdate` (each robot's estimate and truth, the landmark, the graph's edges) |
//! | `<robot>/telemetry` | `/<robot>/filter` | JSON: `p_norm2` (‖P_k‖₂), `nis`, `candidates`, `accepted` |
//! | `<robot>/state` | `/<robot>/observability` | JSON: `obs_ratio`, `position_measured` |
//! | `attack/<robot>/log` | `/<robot>/attack` | JSON: `active` (0/1), `relabelled`, `dropped`, `spurious_added`, `delay_s` |
//!
//! Timestamps are the messages' `header.stamp_ns` (the run's clock).

use advswarm_protocol::{
    AttackLog, CameraFrame, Clock, Detections, ImageEncoding, Key, State, Telemetry, Topic,
    Topology, Truth, decode, decode_header,
};
use foxglove::Encode;
use foxglove::messages::{
    Color, CubePrimitive, ImageAnnotations, LinePrimitive, Point2, Point3, PointsAnnotation, Pose,
    Quaternion, RawImage, SceneEntity, SceneUpdate, TextAnnotation, Timestamp, Vector3,
    line_primitive, points_annotation,
};
use std::borrow::Cow;
use std::collections::BTreeMap;

/// One translated message: its Foxglove topic, schema and encoded bytes.
pub struct Translated {
    /// The Foxglove topic (our key with a `/foxglove/…` suffix).
    pub topic: String,
    /// The well-known schema the bytes follow.
    pub schema: foxglove::Schema,
    /// The message encoding (`protobuf`).
    pub encoding: String,
    /// The encoded message.
    pub data: Vec<u8>,
}

/// The drone's drawn size (the renderer's: 0.175 m across, 0.041 m tall) and the landmark's.
const DRONE: [f64; 3] = [0.175, 0.175, 0.041];
const LANDMARK: [f64; 3] = [0.47, 0.32, 0.28];

/// Translates a stream of our messages.
pub struct Translator {
    /// A camera frame in this many goes out as an image (0: none).
    image_every: u64,
    estimates: BTreeMap<String, [f64; 3]>,
    graph: Option<Topology>,
    landmark_sent: bool,
}

fn timestamp(stamp_ns: u64) -> Option<Timestamp> {
    let sec = u32::try_from(stamp_ns / 1_000_000_000).unwrap_or(u32::MAX);
    Some(Timestamp::new(sec, (stamp_ns % 1_000_000_000) as u32))
}

fn encoded<T: Encode>(topic: String, msg: &T) -> Option<Translated> {
    let schema = T::get_schema()?;
    let mut data = Vec::with_capacity(msg.encoded_len().unwrap_or(256));
    msg.encode(&mut data).ok()?;
    Some(Translated { topic, schema, encoding: T::get_message_encoding(), data })
}

/// A JSON message with its JSON schema (every field a number: Foxglove's plot panel plots them).
fn json(topic: String, name: &str, fields: &[(&str, Option<f64>)], stamp_ns: u64) -> Translated {
    let mut props = serde_json::Map::new();
    let mut values = serde_json::Map::new();
    props.insert("stamp_ns".into(), serde_json::json!({"type": "integer"}));
    values.insert("stamp_ns".into(), stamp_ns.into());
    for (k, v) in fields {
        props.insert((*k).into(), serde_json::json!({"type": ["number", "null"]}));
        values.insert((*k).into(), v.filter(|x| x.is_finite()).into());
    }
    let schema = serde_json::json!({"type": "object", "properties": props});
    Translated {
        topic,
        schema: foxglove::Schema {
            name: name.into(),
            encoding: "jsonschema".into(),
            data: Cow::Owned(schema.to_string().into_bytes()),
        },
        encoding: "json".into(),
        data: serde_json::Value::Object(values).to_string().into_bytes(),
    }
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

fn cube(at: [f64; 3], size: [f64; 3], c: Option<Color>) -> CubePrimitive {
    CubePrimitive {
        pose: Some(Pose {
            position: Some(Vector3 { x: at[0], y: at[1], z: at[2] }),
            orientation: Some(Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }),
        }),
        size: Some(Vector3 { x: size[0], y: size[1], z: size[2] }),
        color: c,
    }
}

fn entity(
    id: String,
    stamp_ns: u64,
    cubes: Vec<CubePrimitive>,
    lines: Vec<LinePrimitive>,
) -> SceneEntity {
    SceneEntity {
        timestamp: timestamp(stamp_ns),
        frame_id: "world".into(),
        id,
        cubes,
        lines,
        ..Default::default()
    }
}

impl Translator {
    /// A translator that sends one camera frame in `image_every` as an image (0: none).
    pub fn new(image_every: u64) -> Self {
        Self { image_every, estimates: BTreeMap::new(), graph: None, landmark_sent: false }
    }

    /// The Foxglove messages for one of ours on `key` (none for what has no Foxglove view).
    pub fn translate(&mut self, key: &str, data: &[u8]) -> Vec<Translated> {
        let Ok(parsed) = Key::parse(key) else { return Vec::new() };
        let robot = parsed.robot().map(|r| r.as_str().to_owned()).unwrap_or_default();
        let mut out = Vec::new();
        match parsed.topic() {
            t @ (Topic::Camera | Topic::CameraAttacked) => {
                let suffix = if t == Topic::Camera { "image" } else { "image_attacked" };
                out.extend(self.image(&robot, suffix, data));
            }
            t @ (Topic::Detections | Topic::DetectionsAttacked) => {
                let suffix = if t == Topic::Detections { "boxes" } else { "boxes_attacked" };
                if let Ok(d) = decode::<Detections>(data) {
                    out.extend(encoded(format!("/{robot}/{suffix}"), &annotations(&d)));
                }
            }
            Topic::State => self.state(&robot, data, &mut out),
            Topic::Truth => {
                if let Ok(t) = decode::<Truth>(data) {
                    let stamp = t.header.stamp_ns;
                    let c = color(0.1, 0.8, 0.3, 0.5);
                    let e = entity(
                        format!("{robot}/truth"),
                        stamp,
                        vec![cube(t.position, DRONE, c)],
                        vec![],
                    );
                    out.extend(self.scene(vec![e], stamp));
                }
            }
            Topic::Topology => {
                if let Ok(t) = decode::<Topology>(data) {
                    self.graph = Some(t);
                }
            }
            Topic::Clock => {
                if let Ok(c) = decode::<Clock>(data)
                    && let Some(e) = self.edges(&c)
                {
                    out.extend(self.scene(vec![e], c.header.stamp_ns));
                }
            }
            Topic::Telemetry => out.extend(filter_json(&robot, data)),
            Topic::AttackLog => out.extend(attack_json(&robot, data)),
            _ => {}
        }
        out
    }

    /// A camera frame of `robot` as a raw image on `/<robot>/<suffix>`: only one frame in
    /// `image_every`, and only an RGB8 one.
    fn image(&self, robot: &str, suffix: &str, data: &[u8]) -> Option<Translated> {
        // The header first: nine frames in ten are not shown, and a frame's decoding
        // copies its 0.9 MB.
        let shown = |tick: u64| self.image_every > 0 && tick.is_multiple_of(self.image_every);
        if decode_header(data).is_ok_and(|h| shown(h.tick))
            && let Ok(frame) = decode::<CameraFrame>(data)
            && let Some(image) = frame.image.as_ref().filter(|i| i.encoding == ImageEncoding::Rgb8)
        {
            let msg = RawImage {
                timestamp: timestamp(frame.header.stamp_ns),
                frame_id: format!("{robot}/camera"),
                width: frame.width,
                height: frame.height,
                encoding: "rgb8".into(),
                step: frame.width * 3,
                data: image.data.clone(),
            };
            return encoded(format!("/{robot}/{suffix}"), &msg);
        }
        None
    }

    /// A state of `robot`: remembered for the graph's edges, drawn in the scene, and its
    /// observability on `/<robot>/observability`.
    fn state(&mut self, robot: &str, data: &[u8], out: &mut Vec<Translated>) {
        if let Ok(s) = decode::<State>(data) {
            self.estimates.insert(robot.to_owned(), s.position);
            let stamp = s.header.stamp_ns;
            let c = color(0.2, 0.45, 1.0, 0.9);
            let e = entity(
                format!("{robot}/estimate"),
                stamp,
                vec![cube(s.position, DRONE, c)],
                vec![],
            );
            out.extend(self.scene(vec![e], stamp));
            out.push(json(
                format!("/{robot}/observability"),
                "advswarm.Observability",
                &[
                    ("obs_ratio", Some(s.obs_ratio)),
                    ("position_measured", Some(f64::from(u8::from(s.position_measured)))),
                ],
                stamp,
            ));
        }
    }

    /// A scene update with `entities`, and the landmark the first time.
    fn scene(&mut self, mut entities: Vec<SceneEntity>, stamp_ns: u64) -> Option<Translated> {
        if !self.landmark_sent {
            self.landmark_sent = true;
            let yellow = color(0.85, 0.62, 0.05, 1.0);
            entities.push(entity(
                "landmark".into(),
                stamp_ns,
                vec![cube([0.0; 3], LANDMARK, yellow)],
                vec![],
            ));
        }
        encoded("/scene".into(), &SceneUpdate { deletions: vec![], entities })
    }

    /// The graph's edges between the latest estimates, at a clock tick.
    fn edges(&self, clock: &Clock) -> Option<SceneEntity> {
        let graph = self.graph.as_ref()?;
        let n = graph.robots.len();
        let mut points = Vec::new();
        for i in 0..n {
            for j in (i + 1)..n {
                let linked = graph.adjacency.get(i * n + j).is_some_and(|w| *w != 0.0)
                    || graph.adjacency.get(j * n + i).is_some_and(|w| *w != 0.0);
                let (Some(a), Some(b)) = (
                    self.estimates.get(graph.robots[i].as_str()),
                    self.estimates.get(graph.robots[j].as_str()),
                ) else {
                    continue;
                };
                if linked {
                    points.push(Point3 { x: a[0], y: a[1], z: a[2] });
                    points.push(Point3 { x: b[0], y: b[1], z: b[2] });
                }
            }
        }
        let line = LinePrimitive {
            r#type: line_primitive::Type::LineList as i32,
            thickness: 0.01,
            points,
            color: color(1.0, 1.0, 1.0, 0.6),
            ..Default::default()
        };
        Some(entity("graph".into(), clock.header.stamp_ns, vec![], vec![line]))
    }
}

/// A telemetry message of `robot` as the filter's numbers on `/<robot>/filter`.
fn filter_json(robot: &str, data: &[u8]) -> Option<Translated> {
    let t = decode::<Telemetry>(data).ok()?;
    Some(json(
        format!("/{robot}/filter"),
        "advswarm.Filter",
        &[
            ("p_norm2", Some(t.p_norm2)),
            ("nis", t.nis),
            ("candidates", Some(f64::from(t.candidates))),
            ("accepted", t.accepted.map(f64::from)),
        ],
        t.header.stamp_ns,
    ))
}

/// An attack log on `robot` as what the attacker did on `/<robot>/attack`.
fn attack_json(robot: &str, data: &[u8]) -> Option<Translated> {
    let a = decode::<AttackLog>(data).ok()?;
    Some(json(
        format!("/{robot}/attack"),
        "advswarm.Attack",
        &[
            ("active", Some(f64::from(u8::from(a.misclassification_active)))),
            ("relabelled", Some(f64::from(a.relabelled))),
            ("dropped", Some(f64::from(a.dropped))),
            ("spurious_added", Some(f64::from(a.spurious_added))),
            ("delay_s", Some(a.delay_s)),
        ],
        a.header.stamp_ns,
    ))
}

/// A detections message as image annotations: one outline a box (the landmark class yellow,
/// drones cyan, anything else red) and its class and confidence.
fn annotations(d: &Detections) -> ImageAnnotations {
    let stamp = timestamp(d.header.stamp_ns);
    let mut points = Vec::new();
    let mut texts = Vec::new();
    for b in &d.boxes {
        let [x, y, w, h] = b.xywh;
        let outline = match b.class {
            81 => color(1.0, 0.85, 0.0, 1.0),
            80 => color(0.0, 0.9, 1.0, 1.0),
            _ => color(1.0, 0.2, 0.2, 1.0),
        };
        let corner = |dx: f64, dy: f64| Point2 { x: x + dx * w / 2.0, y: y + dy * h / 2.0 };
        points.push(PointsAnnotation {
            timestamp: stamp,
            r#type: points_annotation::Type::LineLoop as i32,
            points: vec![
                corner(-1.0, -1.0),
                corner(1.0, -1.0),
                corner(1.0, 1.0),
                corner(-1.0, 1.0),
            ],
            outline_color: outline,
            thickness: 2.0,
            ..Default::default()
        });
        texts.push(TextAnnotation {
            timestamp: stamp,
            position: Some(Point2 { x: x - w / 2.0, y: y - h / 2.0 - 4.0 }),
            text: format!("{} {:.2}", b.class, b.conf),
            font_size: 12.0,
            text_color: outline,
            background_color: color(0.0, 0.0, 0.0, 0.5),
            metadata: vec![],
        });
    }
    ImageAnnotations { timestamp: stamp, circles: vec![], points, texts, metadata: vec![] }
}
