//! `advswarm attacker`: the tamper node. Sits between the simulator and each target robot's
//! agent: subscribes to the target's raw `detections`, applies the configured attack models
//! ([`Tamper`]), republishes on `<robot>/detections_attacked` (the key that agent reads) and
//! logs what it did on `attack/<robot>/log` and in `attack-<robot>.csv`.
//!
//! Rules, per input message:
//! - undecodable, another schema, or a header naming another robot than the key: dropped and
//!   counted (the simulator's resend brings the real frame again);
//! - lockstep: exactly one output per input tick. A tick seen again (the simulator resends when
//!   a command is late) gets the same output bytes again, not a new draw, so the run stays
//!   deterministic; an older tick is dropped and counted. A lost message is sent as an empty
//!   frame (lockstep needs one message per tick) and a delay is logged, not waited for;
//! - realtime: a lost message is not sent; a delayed one is sent after its delay.
//!
//! Camera path, when `[attack.image]` has a model ([`ImageTamper`]): the attacker also
//! subscribes to each target's `camera`, decodes the image (raw RGB8, or JPEG through the image
//! crate), applies the image models of the frame's tick with the frame's oracle boxes as the
//! target's location, re-encodes in the input's encoding (JPEG at quality 90) and publishes on
//! `<robot>/camera_attacked`, logging each tick in `image-attack-<robot>.csv` ([`ImageAttackRow`]).
//! The lockstep rules are the detections path's (one output per input tick, a resent tick gets
//! the same bytes, an older tick is dropped and counted). A frame the models leave unchanged
//! (none active, no target found), a frame without an image, and a frame whose image cannot be
//! decoded (or re-encoded) are passed on as they came, byte for byte: lockstep needs a frame
//! per tick, and the agent waits for it. Rejections are counted in `attacker.stats.json` and
//! logged in the CSV. A perturbation file of another size than the frames ends the run with an
//! error naming the file: the experiment would otherwise not be the one configured. The
//! latency and loss models act on detections only; camera frames are answered at once.

use crate::bus::BusContext;
use super::{NodeArgs, shutdown_signal};
use crate::bus::{self, DropCounts, DropReason, Inbound, Outlet, decode_counted};
use crate::experiment::{ATTACKER_NAME, ClockKind, Experiment};
use crate::rundir::{self, RunDir};
use crate::runlog::{AttackRow, RowWriter};
use crate::stats::{AttackerCameraStats, AttackerStats, Percentiles};
use advswarm_attacker::image::{RgbFrame, decode_rgb, encode_rgb};
use advswarm_attacker::{ImageOutcome, ImageTamper, Tamper};
use advswarm_protocol::{CameraFrame, Detections, Header, Key, RobotId, Topic, encode};
use zenoh::key_expr::KeyExpr;
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Duration;
use tokio::sync::mpsc;

struct Target {
    robot: RobotId,
    tamper: Tamper,
    out: Outlet,
    out_key: KeyExpr<'static>,
    log: Outlet,
    rows: RowWriter,
    /// Lockstep: the last tick answered and its output bytes.
    last: Option<(u64, Vec<u8>)>,
    /// The camera path, when the attack has image models.
    camera: Option<CameraPath>,
}

/// One target's camera path: its image models, publisher and log.
struct CameraPath {
    tamper: ImageTamper,
    out: Outlet,
    out_key: KeyExpr<'static>,
    rows: RowWriter,
    /// Lockstep: the last tick answered and its output bytes.
    last: Option<(u64, Vec<u8>)>,
}

/// Which subscription a sample came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Input {
    Detections,
    Camera,
}

/// What the image models did to one target's camera frame at one tick
/// (`image-attack-<robot>.csv`, one row per frame answered, resends excluded).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageAttackRow {
    /// The attacked robot.
    pub robot: String,
    /// Tick k of the frame.
    pub tick: u64,
    /// What became of the frame (all but `attacked` pass it on byte for byte).
    pub status: ImageAttackStatus,
    /// The image models active this tick, in application order, joined by `+`
    /// (`perturbation+paste+occlusion+noise`); empty when none.
    pub models: String,
    /// Pixels with at least one channel changed, input to output (before re-encoding).
    pub pixels_changed: u64,
    /// L∞ of the change, 0–255 units.
    pub linf: u8,
    /// L2 of the change over every channel of every pixel, 0–255 units.
    pub l2: f64,
    /// Copies of the target pasted.
    pub pasted: u32,
    /// Pasted copies skipped as degenerate.
    pub paste_skipped: u32,
    /// Fraction of the target's box the occlusion covered (0 when none).
    pub occluded_fraction: f64,
    /// Occlusion or paste was active but the oracle boxes had no usable target box.
    pub no_target: bool,
    /// Why the image was rejected (empty otherwise).
    pub reason: String,
}

/// What the image models did with one frame (the `status` column of `image-attack-<robot>.csv`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImageAttackStatus {
    /// Pixels changed, the image re-encoded.
    Attacked,
    /// No model changed a pixel: none active, or no target for occlusion or paste.
    Unchanged,
    /// The frame carried no image.
    NoImage,
    /// The image could not be decoded or re-encoded (see the row's `reason`).
    Rejected,
}

impl ImageAttackRow {
    fn new(robot: &RobotId, tick: u64, status: ImageAttackStatus) -> Self {
        Self {
            robot: robot.as_str().to_owned(),
            tick,
            status,
            models: String::new(),
            pixels_changed: 0,
            linf: 0,
            l2: 0.0,
            pasted: 0,
            paste_skipped: 0,
            occluded_fraction: 0.0,
            no_target: false,
            reason: String::new(),
        }
    }

    fn with_outcome(mut self, o: &ImageOutcome) -> Self {
        self.models = o.active.names();
        self.pixels_changed = o.total.pixels_changed;
        self.linf = o.total.linf;
        self.l2 = o.total.l2();
        self.pasted = o.pasted();
        self.paste_skipped = o.paste.as_ref().map_or(0, |p| p.skipped);
        self.occluded_fraction = o.occlusion.as_ref().map_or(0.0, |r| r.covered_fraction);
        self.no_target = o.no_target();
        self
    }
}

/// Counts of the camera path, for `attacker.stats.json` ([`AttackerCameraStats`]).
#[derive(Debug, Default)]
struct CameraStats {
    /// Frames answered (resends excluded), by [`ImageAttackRow::status`].
    frames: BTreeMap<ImageAttackStatus, u64>,
    /// Rejected images, by reason kind.
    rejected: BTreeMap<String, u64>,
    /// Frames where occlusion or paste found no target.
    no_target: u64,
    /// Decode → attack → encode → publish, per frame, µs.
    cost_us: Vec<f64>,
}

/// Runs the attacker until the simulator's stop tick or a signal.
pub async fn run(args: &NodeArgs) -> anyhow::Result<()> {
    let exp = Experiment::load(&args.config)?;
    let cfg = exp.attack.clone().context("the experiment has no [attack] section")?;
    let swarm = exp.swarm().clone();
    let seed = args.seed(&exp);
    let lockstep = exp.experiment.clock == ClockKind::Lockstep;
    let session = bus::open(&args.session_spec(&exp)).await?;
    let me = RobotId::new(ATTACKER_NAME).map_err(anyhow::Error::from)?;
    let run_dir = RunDir::new(&args.out);

    let (tx, mut rx) = mpsc::unbounded_channel::<Inbound<(usize, Input)>>();
    let mut targets = Vec::new();
    let mut subs = Vec::new();
    for (slot, i) in exp.attack_targets().into_iter().enumerate() {
        let robot = exp.robot_id(i).clone();
        let tamper = Tamper::new(&cfg, exp.experiment.ticks, seed, i as u64)
            .context("attack")?;
        let key = |topic| Key::per_robot(swarm.clone(), robot.clone(), topic).map(|k| k.to_key_expr());
        subs.push(bus::subscribe(&session, key(Topic::Detections)?, (slot, Input::Detections), tx.clone()).await?);
        let camera = if cfg.has_image_models() {
            let tamper = ImageTamper::new(&cfg, exp.experiment.ticks, seed, i as u64)
                .with_context(|| format!("attack on {robot}'s camera"))?;
            subs.push(bus::subscribe(&session, key(Topic::Camera)?, (slot, Input::Camera), tx.clone()).await?);
            // The topic the target's agent reads (`camera_attacked` for an image attack's target).
            let out_key = key(exp.camera_topic(i))?;
            Some(CameraPath {
                tamper,
                out: Outlet::declare(&session, out_key.clone()).await?,
                out_key,
                rows: RowWriter::create(&run_dir.image_attack_csv(robot.as_str()))?,
                last: None,
            })
        } else {
            None
        };
        let out_key = key(Topic::DetectionsAttacked)?;
        targets.push(Target {
            camera,
            out: Outlet::declare(&session, out_key.clone()).await?,
            out_key,
            log: Outlet::declare(
                &session,
                Key::attack_log(swarm.clone(), robot.clone()).to_key_expr(),
            )
            .await?,
            rows: RowWriter::create(&run_dir.attack_csv(robot.as_str()))?,
            last: None,
            tamper,
            robot,
        });
    }
    let clock_key = Key::clock(swarm.clone()).to_key_expr();
    let (ctx, mut clock_rx) = mpsc::unbounded_channel::<Inbound<()>>();
    let _clock = bus::subscribe(&session, clock_key, (), ctx).await?;
    drop(tx);
    let token = session
        .liveliness()
        .declare_token(Key::alive(swarm.clone(), me.clone()).to_key_expr())
        .await
        .bus_context(|| "liveliness token")?;

    let mut drops = DropCounts::default();
    let mut camera_stats = CameraStats::default();
    // Decode → tamper → encode → publish, per message, µs (the pass-through cost).
    let mut cost_us: Vec<f64> = Vec::new();
    let mut signal = std::pin::pin!(shutdown_signal());
    let result: anyhow::Result<()> = loop {
        tokio::select! {
            msg = rx.recv() => {
                let Some(Inbound { tag: (slot, input), key, payload, .. }) = msg else { break Ok(()) };
                let started = std::time::Instant::now();
                if input == Input::Camera {
                    let Some(f) = decode_counted::<CameraFrame>(&payload, &key, &mut drops) else { continue };
                    let target = &mut targets[slot];
                    if f.header.robot != target.robot {
                        drops.count(DropReason::WrongRobot, &key);
                        continue;
                    }
                    let robot = target.robot.clone();
                    let Some(cam) = target.camera.as_mut() else { continue };
                    if let Err(e) = camera_one(cam, &robot, f, payload, lockstep, &mut drops, &mut camera_stats).await {
                        break Err(e);
                    }
                    if camera_stats.cost_us.len() < 1_000_000 {
                        camera_stats.cost_us.push(started.elapsed().as_secs_f64() * 1e6);
                    }
                    continue;
                }
                let Some(d) = decode_counted::<Detections>(&payload, &key, &mut drops) else { continue };
                let target = &mut targets[slot];
                if d.header.robot != target.robot {
                    drops.count(DropReason::WrongRobot, &key);
                    continue;
                }
                if let Err(e) = tamper_one(target, d, lockstep, &session, &me, &mut drops).await {
                    break Err(e);
                }
                if cost_us.len() < 1_000_000 {
                    cost_us.push(started.elapsed().as_secs_f64() * 1e6);
                }
            }
            msg = clock_rx.recv() => {
                if let Some(m) = msg
                    && let Ok(c) = advswarm_protocol::decode::<advswarm_protocol::Clock>(&m.payload)
                    && c.stop
                {
                    break Ok(());
                }
            }
            _ = &mut signal => break Ok(()),
        }
    };
    drop(token);
    let camera = cfg.has_image_models().then(|| AttackerCameraStats {
        per_frame_us: Percentiles::of(&mut camera_stats.cost_us),
        frames: std::mem::take(&mut camera_stats.frames),
        rejected: std::mem::take(&mut camera_stats.rejected),
        no_target: camera_stats.no_target,
    });
    let stats = AttackerStats {
        dropped: drops,
        messages: cost_us.len() as u64,
        per_message_us: Percentiles::of(&mut cost_us),
        peak_rss_mib: super::peak_rss_mib(),
        camera,
    };
    rundir::write_json(&run_dir.attacker_stats(), &stats)?;
    drop(subs);
    if let Err(e) = session.close().await {
        tracing::warn!("closing the Zenoh session: {e}");
    }
    result
}

/// Tampers with one frame of one target and publishes the result and the log.
async fn tamper_one(
    t: &mut Target,
    d: Detections,
    lockstep: bool,
    session: &zenoh::Session,
    me: &RobotId,
    drops: &mut DropCounts,
) -> anyhow::Result<()> {
    let k = d.header.tick;
    if lockstep && let Some((last, bytes)) = &t.last {
        if k == *last {
            return t.out.send_bytes(bytes.clone()).await;
        }
        if k < *last {
            drops.count(DropReason::StaleTick, t.out_key.as_str());
            return Ok(());
        }
    }
    let o = t.tamper.apply(k, &d.boxes, d.image_width, d.image_height);
    let boxes_in = d.boxes.len();
    let log = o.to_log(
        Header::new(d.header.swarm.clone(), me.clone(), k, d.header.stamp_ns),
        t.robot.clone(),
    );
    let row = AttackRow {
        robot: t.robot.as_str().to_owned(),
        tick: k,
        misclassification_active: o.misclassification_active,
        relabelled: o.relabelled,
        removed: o.removed,
        spurious_added: o.spurious_added,
        boxes_in: u32::try_from(boxes_in).unwrap_or(u32::MAX),
        boxes_out: if o.lost { 0 } else { u32::try_from(o.boxes.len()).unwrap_or(u32::MAX) },
        lost: o.lost,
        delay_s: o.delay_s,
    };
    let out = Detections {
        header: d.header.clone(),
        image_width: d.image_width,
        image_height: d.image_height,
        boxes: if o.lost { Vec::new() } else { o.boxes },
    };
    let bytes = encode(&out);
    if lockstep {
        t.out.send_bytes(bytes.clone()).await?;
        t.last = Some((k, bytes));
    } else if !o.lost {
        if o.delay_s > 0.0 {
            let session = session.clone();
            let key = t.out_key.clone();
            let delay = Duration::from_secs_f64(o.delay_s);
            tokio::spawn(async move {
                tokio::time::sleep(delay).await;
                if let Err(e) = session.put(key, bytes).await {
                    tracing::warn!("delayed publish: {e}");
                }
            });
        } else {
            t.out.send_bytes(bytes).await?;
        }
    }
    t.log.send(&log).await?;
    t.rows.append(&row)
}

/// What to send for one camera frame, and its log row.
struct CameraAnswer {
    bytes: Vec<u8>,
    row: ImageAttackRow,
}

/// Runs the image models on one frame. The input bytes go on unchanged unless a pixel changed;
/// an image that cannot be decoded or re-encoded is passed on and logged as rejected. The only
/// error is a perturbation of another size than the frame (a configuration error).
fn attack_frame(
    tamper: &mut ImageTamper,
    robot: &RobotId,
    f: CameraFrame,
    payload: Vec<u8>,
) -> anyhow::Result<CameraAnswer> {
    let k = f.header.tick;
    let Some(image) = &f.image else {
        return Ok(CameraAnswer { bytes: payload, row: ImageAttackRow::new(robot, k, ImageAttackStatus::NoImage) });
    };
    let rejected = |reason: String, payload: Vec<u8>| CameraAnswer {
        bytes: payload,
        row: ImageAttackRow { reason, ..ImageAttackRow::new(robot, k, ImageAttackStatus::Rejected) },
    };
    let mut rgb = match decode_rgb(image, f.width, f.height) {
        Ok(rgb) => rgb,
        Err(e) => return Ok(rejected(e.to_string(), payload)),
    };
    let mut frame = match RgbFrame::new(&mut rgb, f.width, f.height) {
        Ok(frame) => frame,
        Err(e) => return Ok(rejected(e.to_string(), payload)),
    };
    let outcome = tamper
        .apply(k, &mut frame, &f.oracle_boxes)
        .with_context(|| format!("attack on {robot}'s camera at tick {k}"))?;
    if outcome.total.pixels_changed == 0 {
        let row = ImageAttackRow::new(robot, k, ImageAttackStatus::Unchanged).with_outcome(&outcome);
        return Ok(CameraAnswer { bytes: payload, row });
    }
    let attacked = match encode_rgb(&rgb, f.width, f.height, image.encoding) {
        Ok(img) => img,
        Err(e) => return Ok(rejected(e.to_string(), payload)),
    };
    let row = ImageAttackRow::new(robot, k, ImageAttackStatus::Attacked).with_outcome(&outcome);
    let out = CameraFrame { image: Some(attacked), ..f };
    Ok(CameraAnswer { bytes: encode(&out), row })
}

/// Attacks one camera frame of one target and publishes the result, under the detections
/// path's lockstep rules.
async fn camera_one(
    cam: &mut CameraPath,
    robot: &RobotId,
    f: CameraFrame,
    payload: Vec<u8>,
    lockstep: bool,
    drops: &mut DropCounts,
    stats: &mut CameraStats,
) -> anyhow::Result<()> {
    let k = f.header.tick;
    if lockstep && let Some((last, bytes)) = &cam.last {
        if k == *last {
            return cam.out.send_bytes(bytes.clone()).await;
        }
        if k < *last {
            drops.count(DropReason::StaleCameraTick, cam.out_key.as_str());
            return Ok(());
        }
    }
    let CameraAnswer { bytes, row } = attack_frame(&mut cam.tamper, robot, f, payload)?;
    *stats.frames.entry(row.status).or_default() += 1;
    stats.no_target += u64::from(row.no_target);
    if row.status == ImageAttackStatus::Rejected {
        // The reason's first words name its kind ("undecodable jpeg image: ...").
        let kind = row.reason.split(':').next().unwrap_or("").to_owned();
        *stats.rejected.entry(kind).or_default() += 1;
        tracing::debug!(robot = robot.as_str(), tick = k, reason = %row.reason, "image passed on unattacked");
    }
    if lockstep {
        cam.out.send_bytes(bytes.clone()).await?;
        cam.last = Some((k, bytes));
    } else {
        cam.out.send_bytes(bytes).await?;
    }
    cam.rows.append(&row)
}

#[cfg(test)]
mod tests {
    use super::*;
    use advswarm_attacker::AttackConfig;
    use advswarm_attacker::image::decode_rgb;
    use advswarm_protocol::{Detection, Image, ImageEncoding, SwarmName, decode};

    const W: u32 = 40;
    const H: u32 = 30;

    fn tamper(text: &str) -> ImageTamper {
        let cfg: AttackConfig = toml::from_str(text).expect("config");
        ImageTamper::new(&cfg, 100, 5, 1).expect("tamper")
    }

    fn robot() -> RobotId {
        RobotId::new("r2").expect("name")
    }

    fn frame(tick: u64, image: Option<Image>, boxes: Vec<Detection>) -> (CameraFrame, Vec<u8>) {
        let swarm = SwarmName::new("test").expect("swarm");
        let f = CameraFrame {
            header: Header::new(swarm, robot(), tick, 7),
            width: W,
            height: H,
            image,
            oracle_boxes: boxes,
        };
        let bytes = encode(&f);
        (f, bytes)
    }

    fn rgb() -> Vec<u8> {
        (0..W * H * 3).map(|i| (i * 11 % 200 + 20) as u8).collect()
    }

    fn target() -> Vec<Detection> {
        vec![Detection { class: 81, conf: 0.9, xywh: [20.0, 15.0, 12.0, 10.0] }]
    }

    fn run(t: &mut ImageTamper, f: (CameraFrame, Vec<u8>)) -> CameraAnswer {
        attack_frame(t, &robot(), f.0, f.1).expect("no configuration error")
    }

    #[test]
    fn attacked_rgb8_keeps_header_size_and_boxes() {
        let mut t = tamper("[image.noise]\neps = 5.0\n");
        let img = Image { encoding: ImageEncoding::Rgb8, data: rgb() };
        let (f, bytes) = frame(3, Some(img), target());
        let a = run(&mut t, (f.clone(), bytes.clone()));
        assert_eq!(a.row.status, ImageAttackStatus::Attacked);
        assert_eq!(a.row.models, "noise");
        assert!(a.row.linf > 0 && a.row.linf <= 5 && a.row.pixels_changed > 0);
        let out: CameraFrame = decode(&a.bytes).expect("a camera frame");
        assert_eq!((&out.header, out.width, out.height), (&f.header, W, H));
        assert_eq!(out.oracle_boxes, f.oracle_boxes);
        let got = out.image.expect("image");
        assert_eq!(got.encoding, ImageEncoding::Rgb8);
        assert_ne!(got.data, rgb());
        // The same tick again, from a fresh tamper: the same bytes.
        let again = run(&mut tamper("[image.noise]\neps = 5.0\n"), (f, bytes));
        assert_eq!(again.bytes, a.bytes);
    }

    #[test]
    fn jpeg_in_jpeg_out() {
        let mut t = tamper("[image.occlusion]\nfraction = 1.0\ngrey = 0\n");
        let img = encode_rgb(&rgb(), W, H, ImageEncoding::Jpeg).expect("jpeg");
        let a = run(&mut t, frame(4, Some(img), target()));
        assert_eq!(a.row.status, ImageAttackStatus::Attacked);
        assert!((a.row.occluded_fraction - 1.0).abs() < 1e-12);
        let out: CameraFrame = decode(&a.bytes).expect("a camera frame");
        let got = out.image.expect("image");
        assert_eq!(got.encoding, ImageEncoding::Jpeg);
        let px = decode_rgb(&got, W, H).expect("decodes");
        // The box centre is black (up to JPEG's loss).
        let i = ((15 * W + 20) * 3) as usize;
        assert!(px[i..i + 3].iter().all(|&v| v < 20), "{:?}", &px[i..i + 3]);
    }

    #[test]
    fn frames_left_alone_pass_byte_for_byte() {
        let mut t = tamper("[image.occlusion]\nfraction = 0.5\n[image.paste]\nb = 2\nq = 0.5\n");
        // No image.
        let f = frame(1, None, target());
        let bytes = f.1.clone();
        let a = run(&mut t, f);
        assert_eq!((a.row.status, &a.bytes), (ImageAttackStatus::NoImage, &bytes));
        // No target: nothing changed, nothing re-encoded.
        let img = Image { encoding: ImageEncoding::Rgb8, data: rgb() };
        let f = frame(2, Some(img), vec![]);
        let bytes = f.1.clone();
        let a = run(&mut t, f);
        assert_eq!((a.row.status, &a.bytes), (ImageAttackStatus::Unchanged, &bytes));
        assert!(a.row.no_target);
        // Undecodable images: rejected, passed on, the reason logged.
        for img in [
            Image { encoding: ImageEncoding::Rgb8, data: vec![1, 2, 3] },
            Image { encoding: ImageEncoding::Jpeg, data: b"garbage".to_vec() },
        ] {
            let f = frame(3, Some(img), target());
            let bytes = f.1.clone();
            let a = run(&mut t, f);
            assert_eq!((a.row.status, &a.bytes), (ImageAttackStatus::Rejected, &bytes));
            assert!(a.row.reason.starts_with("undecodable"), "{}", a.row.reason);
        }
    }
}
