//! The attacker's image-level path: one target's camera frames through its [`ImageTamper`]
//! models onto `<robot>/camera_attacked`, one [`ImageAttackRow`] per frame in
//! `image-attack-<robot>.csv`, under the detections path's lockstep rules.

use crate::window::Answer;
use advswarm_attacker::ImageTamper;
use advswarm_attacker::image::{RgbFrame, decode_rgb, encode_rgb};
use advswarm_bus::{Outlet, Payload};
use advswarm_experiment::runlog::ImageAttackRow;
use advswarm_experiment::runlog::RowWriter;
use advswarm_experiment::stats::DropCounts;
use advswarm_experiment::stats::DropReason;
use advswarm_experiment::stats::ImageAttackStatus;
use advswarm_protocol::{CameraFrame, RobotId, encode};
use anyhow::Context;
use std::collections::BTreeMap;
use zenoh::key_expr::KeyExpr;

/// One target's camera path: its image models, publisher and log.
pub(super) struct CameraPath {
    pub tamper: ImageTamper,
    pub out: Outlet,
    pub out_key: KeyExpr<'static>,
    pub rows: RowWriter,
    /// Lockstep: the ticks answered and their output bytes.
    pub answered: crate::window::Answered,
}

/// Counts of the camera path, for `attacker.stats.json` ([`AttackerCameraStats`]).
#[derive(Debug, Default)]
pub(super) struct CameraStats {
    /// Frames answered (resends excluded), by [`ImageAttackRow::status`].
    pub frames: BTreeMap<ImageAttackStatus, u64>,
    /// Rejected images, by reason kind.
    pub rejected: BTreeMap<String, u64>,
    /// Frames where occlusion or paste found no target.
    pub no_target: u64,
    /// Decode → attack → encode → publish, per frame, µs.
    pub cost_us: Vec<f64>,
}

/// What to send for one camera frame, and its log row.
struct CameraAnswer {
    bytes: Payload,
    row: ImageAttackRow,
}

/// Runs the image models on one frame. The input bytes go on unchanged unless a pixel changed;
/// an image that cannot be decoded or re-encoded is passed on and logged as rejected. The only
/// error is a perturbation of another size than the frame (a configuration error).
fn attack_frame(
    tamper: &mut ImageTamper,
    robot: &RobotId,
    f: CameraFrame,
    payload: Payload,
) -> anyhow::Result<CameraAnswer> {
    let k = f.header.tick;
    let Some(image) = &f.image else {
        return Ok(CameraAnswer {
            bytes: payload,
            row: ImageAttackRow::new(robot, k, ImageAttackStatus::NoImage),
        });
    };
    let rejected = |reason: String, payload: Payload| CameraAnswer {
        bytes: payload,
        row: ImageAttackRow {
            reason,
            ..ImageAttackRow::new(robot, k, ImageAttackStatus::Rejected)
        },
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
        let row =
            ImageAttackRow::new(robot, k, ImageAttackStatus::Unchanged).with_outcome(&outcome);
        return Ok(CameraAnswer { bytes: payload, row });
    }
    let attacked = match encode_rgb(&rgb, f.width, f.height, image.encoding) {
        Ok(img) => img,
        Err(e) => return Ok(rejected(e.to_string(), payload)),
    };
    let row = ImageAttackRow::new(robot, k, ImageAttackStatus::Attacked).with_outcome(&outcome);
    let out = CameraFrame { image: Some(attacked), ..f };
    Ok(CameraAnswer { bytes: Payload::from(encode(&out)), row })
}

/// Attacks one camera frame of one target and publishes the result, under the detections
/// path's lockstep rules.
pub(super) async fn camera_one(
    cam: &mut CameraPath,
    robot: &RobotId,
    f: CameraFrame,
    payload: Payload,
    lockstep: bool,
    drops: &mut DropCounts,
    stats: &mut CameraStats,
) -> anyhow::Result<()> {
    let k = f.header.tick;
    if lockstep {
        match cam.answered.check(k) {
            Answer::New => {}
            Answer::Again(bytes) => return cam.out.send_bytes(bytes.clone()).await,
            Answer::Refuse => {
                drops.count(DropReason::StaleCameraTick, cam.out_key.as_str());
                return Ok(());
            }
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
        // One buffer for the answer and its resends.
        cam.out.send_bytes(bytes.clone()).await?;
        cam.answered.insert(k, bytes);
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
    use advswarm_protocol::{Detection, Header, Image, ImageEncoding, SwarmName, decode};

    const W: u32 = 40;
    const H: u32 = 30;

    fn tamper(text: &str) -> ImageTamper {
        let cfg: AttackConfig = toml::from_str(text).expect("config");
        ImageTamper::new(&cfg, 100, 5, 1).expect("tamper")
    }

    fn robot() -> RobotId {
        RobotId::new("r2").expect("name")
    }

    fn frame(tick: u64, image: Option<Image>, boxes: Vec<Detection>) -> (CameraFrame, Payload) {
        let swarm = SwarmName::new("test").expect("swarm");
        let f = CameraFrame {
            header: Header::new(swarm, robot(), tick, 7),
            width: W,
            height: H,
            image,
            oracle_boxes: boxes,
        };
        let bytes = Payload::from(encode(&f));
        (f, bytes)
    }

    fn rgb() -> Vec<u8> {
        (0..W * H * 3).map(|i| (i * 11 % 200 + 20) as u8).collect()
    }

    fn target() -> Vec<Detection> {
        vec![Detection { class: 81, conf: 0.9, xywh: [20.0, 15.0, 12.0, 10.0] }]
    }

    fn run(t: &mut ImageTamper, f: (CameraFrame, Payload)) -> CameraAnswer {
        attack_frame(t, &robot(), f.0, f.1).expect("no configuration error")
    }

    #[test]
    fn attacked_rgb8_keeps_header_size_and_boxes() {
        let mut t = tamper("[image.noise]\neps = 5.0\n");
        let img = Image { encoding: ImageEncoding::Rgb8, data: rgb().into() };
        let (f, bytes) = frame(3, Some(img), target());
        let a = run(&mut t, (f.clone(), bytes.clone()));
        assert_eq!(a.row.status, ImageAttackStatus::Attacked);
        assert_eq!(a.row.models, "noise");
        assert!(a.row.linf > 0 && a.row.linf <= 5 && a.row.pixels_changed > 0);
        let out: CameraFrame = decode(&a.bytes.to_bytes()).expect("a camera frame");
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
        let out: CameraFrame = decode(&a.bytes.to_bytes()).expect("a camera frame");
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
        let img = Image { encoding: ImageEncoding::Rgb8, data: rgb().into() };
        let f = frame(2, Some(img), vec![]);
        let bytes = f.1.clone();
        let a = run(&mut t, f);
        assert_eq!((a.row.status, &a.bytes), (ImageAttackStatus::Unchanged, &bytes));
        assert!(a.row.no_target);
        // Undecodable images: rejected, passed on, the reason logged.
        for img in [
            Image { encoding: ImageEncoding::Rgb8, data: vec![1, 2, 3].into() },
            Image { encoding: ImageEncoding::Jpeg, data: b"garbage".to_vec().into() },
        ] {
            let f = frame(3, Some(img), target());
            let bytes = f.1.clone();
            let a = run(&mut t, f);
            assert_eq!((a.row.status, &a.bytes), (ImageAttackStatus::Rejected, &bytes));
            assert!(a.row.reason.starts_with("undecodable"), "{}", a.row.reason);
        }
    }
}
