//! The shipped model (models/landmark-detector.onnx) on frames the renderer makes: views and
//! looks it was not trained on (another seed than the training and held-out sets), and the
//! Exp. 1 view in the configured lab look. Needs ONNX Runtime (scripts/python-env puts it in
//! .venv; scripts/test runs that first).

use super::PerceptionSection;
use advswarm_agent::camera::PinholeCamera;
use advswarm_agent::perception::Detector;
use advswarm_agent::perception::classes::JACKAL_UGV;
use advswarm_sim::render::{DronePose, LANDMARK_CLASS, Label, Renderer, View, dataset};
use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;

fn shipped() -> (Detector, Renderer) {
    let section = PerceptionSection::default();
    let mut cfg = section.detector.clone();
    cfg.model = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(&cfg.model);
    let detector = Detector::load(&cfg).unwrap_or_else(|e| panic!("{e}"));
    let renderer =
        Renderer::new(PinholeCamera::reference(), section.render, [0.47, 0.28], [0.175, 0.041])
            .expect("renderer");
    (detector, renderer)
}

fn iou(a: [f64; 4], b: [f64; 4]) -> f64 {
    super::evaluate::iou(&super::evaluate::xyxy(&a), &super::evaluate::xyxy(&b))
}

/// The best landmark detection's IoU with the label and its relative width error.
fn matched(det: &mut Detector, rgb: &[u8], label: &Label) -> Option<(f64, f64)> {
    let out = det.detect(rgb, 640, 480).unwrap_or_else(|e| panic!("{e}"));
    out.detections
        .iter()
        .filter(|d| u32::from(d.class) == JACKAL_UGV)
        .map(|d| (iou(d.xywh, label.xywh), (d.xywh[2] - label.xywh[2]).abs() / label.xywh[2]))
        .max_by(|a, b| a.0.total_cmp(&b.0))
}

#[test]
fn the_shipped_model_finds_the_landmark_on_new_rendered_frames() {
    let (mut det, renderer) = shipped();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(20_261_218);
    let (mut seen, mut found, mut width_err) = (0, 0, Vec::new());
    let mut rgb = Vec::new();
    let mut tries = 0;
    while seen < 12 && tries < 200 {
        tries += 1;
        let s = dataset::sample(&renderer, &mut rng);
        let labels = renderer.render(&s.view, &s.drones, Some(&s.style), tries, &mut rgb);
        // A landmark fully in the frame, mostly unoccluded, and not tiny.
        let Some(l) = labels.iter().find(|l| {
            l.class == LANDMARK_CLASS
                && l.visible_fraction > 0.6
                && l.xywh[2] > 24.0
                && l.xywh[0] - l.xywh[2] / 2.0 > 0.0
                && l.xywh[0] + l.xywh[2] / 2.0 < 640.0
        }) else {
            continue;
        };
        seen += 1;
        if let Some((i, e)) = matched(&mut det, &rgb, l)
            && i >= 0.5
        {
            found += 1;
            width_err.push(e);
        }
    }
    assert_eq!(seen, 12, "the sampler should give 12 clear views in {tries} tries");
    assert!(found >= 11, "the landmark found in {found} of {seen} frames");
    width_err.sort_by(f64::total_cmp);
    let median = width_err[width_err.len() / 2];
    eprintln!("found in {found} of {seen} frames, median relative width error {median:.4}");
    assert!(median <= 0.05, "median relative width error {median:.3} (errors {width_err:?})");
}

#[test]
fn the_shipped_model_sees_exp1_from_near_and_far_and_nothing_when_looking_away() {
    let (mut det, renderer) = shipped();
    let facing = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
    let mut rgb = Vec::new();
    // Robot 2 along Exp. 1's sweep (y from -4.75 to -1.25 m), robot 1 beside it.
    for y in [-4.75, -3.3, -2.0, -1.25] {
        let view =
            View { position: Vector3::new(-0.45, y, 0.7), r_wc: renderer.camera().r_wc(&facing) };
        let other = [DronePose { position: Vector3::new(0.45, y, 0.7), attitude: facing }];
        let labels = renderer.render(&view, &other, None, 1, &mut rgb);
        let l = labels.iter().find(|l| l.class == LANDMARK_CLASS).expect("the landmark is in view");
        let (i, e) =
            matched(&mut det, &rgb, l).unwrap_or_else(|| panic!("no landmark box at y = {y}"));
        eprintln!("y = {y}: IoU {i:.3}, width error {e:.4}");
        assert!(i >= 0.5 && e <= 0.1, "y = {y}: IoU {i:.2}, width error {e:.3}");
    }
    let away = UnitQuaternion::from_euler_angles(0.0, 0.0, -std::f64::consts::FRAC_PI_2);
    let view =
        View { position: Vector3::new(-0.45, -3.0, 0.7), r_wc: renderer.camera().r_wc(&away) };
    assert!(renderer.render(&view, &[], None, 1, &mut rgb).is_empty());
    let out = det.detect(&rgb, 640, 480).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        out.detections.iter().all(|d| u32::from(d.class) != JACKAL_UGV),
        "a landmark box on a frame without it: {:?}",
        out.detections
    );
}

/// The simulator's cameras split a tick's frames between the caller and the render threads:
/// however they split, each robot's frame comes back in robot order, the one a direct render
/// of its shot with its noise seed gives, and the same when the tick is rendered again.
#[test]
fn sim_cameras_give_each_robot_its_own_frame_in_order() {
    use super::camera_out::{SimCameras, noise_seed, shot};
    use advswarm_protocol::{Header, RobotId, SwarmName};
    use advswarm_sim::{DroneSpec, World, WorldConfig};
    let spec = |name: &str, x: f64| DroneSpec {
        name: name.into(),
        position: [x, -3.0, 0.7],
        yaw: std::f64::consts::FRAC_PI_2,
    };
    let drones = [spec("r1", 0.45), spec("r2", -0.45), spec("r3", -1.35)];
    let world = World::new(&WorldConfig::default(), &drones, 1).expect("world");
    let section = PerceptionSection::default();
    let cameras = SimCameras::new(&section, &world, 9).expect("cameras");
    let headers = |tick: u64| -> Vec<Header> {
        drones
            .iter()
            .map(|d| {
                let robot = RobotId::new(d.name.clone()).unwrap();
                Header::new(SwarmName::new("test").unwrap(), robot, tick, 0)
            })
            .collect()
    };
    let frames = cameras.frames(&world, headers(4)).expect("frames");
    assert_eq!(frames.len(), 3);
    let renderer = Renderer::new(
        world.camera().clone(),
        section.render.clone(),
        world.config().oracle.landmark_size,
        world.config().oracle.drone_size,
    )
    .expect("renderer");
    for (i, frame) in frames.iter().enumerate() {
        assert_eq!(frame.header.robot.as_str(), drones[i].name);
        let (view, others) = shot(&world, renderer.camera(), i).expect("shot");
        let mut rgb = Vec::new();
        renderer.render(&view, &others, None, noise_seed(9, i, 4), &mut rgb);
        assert_eq!(
            frame.image.as_ref().expect("an image").data.as_ref(),
            rgb.as_slice(),
            "robot {i}"
        );
    }
    assert_ne!(frames[0].image, frames[1].image, "each robot its own view");
    let again = cameras.frames(&world, headers(4)).expect("frames again");
    assert_eq!(again, frames);

    // Published by the threads that painted them (lockstep's path): each robot's frame on its
    // own key, the bytes each thread returns being the ones that arrive and the encoding of
    // the frame handed back above.
    let rt = tokio::runtime::Runtime::new().expect("runtime");
    rt.block_on(async {
        use crate::bus::{self, Outlet};
        use zenoh::key_expr::KeyExpr;
        let (a, b) = bus::tests::loopback_pair().await;
        let (tx, mut rx) = tokio::sync::mpsc::unbounded_channel();
        let mut subs = Vec::new();
        let mut outlets = Vec::new();
        for (i, d) in drones.iter().enumerate() {
            let key = KeyExpr::new(format!("advswarm/test/{}/camera", d.name)).expect("key");
            subs.push(bus::subscribe(&b, key.clone(), i, tx.clone()).await.expect("subscribe"));
            outlets.push(Outlet::declare(&a, key).await.expect("outlet"));
        }
        let handles: Vec<_> = outlets.iter().map(Outlet::handle).collect();
        // Until the links are up (bounded): a put before it is lost.
        let mut got = vec![None; drones.len()];
        for _ in 0..50 {
            let sent = cameras.publish(&world, headers(4), &handles).expect("publish");
            assert_eq!(sent.len(), drones.len());
            let until = tokio::time::Instant::now() + std::time::Duration::from_millis(200);
            while let Ok(Some(inbound)) = tokio::time::timeout_at(until, rx.recv()).await {
                got[inbound.tag] = Some((inbound.payload.to_bytes().into_owned(), sent.clone()));
            }
            if got.iter().all(Option::is_some) {
                break;
            }
        }
        for (i, slot) in got.iter().enumerate() {
            let (bytes, sent) = slot.as_ref().expect("every robot's frame arrived");
            assert_eq!(bytes.as_slice(), &*sent[i].to_bytes(), "robot {i}: what was sent");
            assert_eq!(bytes, &advswarm_protocol::encode(&frames[i]), "robot {i}: its frame");
        }
        drop((subs, outlets, a, b));
    });
}
