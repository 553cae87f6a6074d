//! The simulator's cameras: each robot its own rendered frame, published by the threads that
//! painted them.

use super::PerceptionSection;
use advswarm_sim::render::Renderer;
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
        use advswarm_bus::{self as bus, Outlet};
        use zenoh::key_expr::KeyExpr;
        let (a, b) = bus::loopback_pair(None).await.expect("sessions");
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
