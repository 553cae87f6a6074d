//! The link in one process against a virtual Tello on loopback: driver, listener, fleet and the
//! virtual drone together, with the world stepped on the wall clock.

use super::*;
use crate::tello::fleet::VirtualFleet;
use crate::tello::video_out::Look;
use advswarm_bus::{self as bus, SessionSpec};
use advswarm_sim::render::RenderConfig;
use advswarm_sim::{DroneSpec, World, WorldConfig};
use advswarm_tello::virtual_drone::{Phase, VirtualTelloConfig};
use std::sync::{Arc, Mutex};

/// One virtual Tello flying in a calm world stepped at 50 Hz by a task of its own.
struct Sky {
    world: Arc<Mutex<World>>,
    fleet: Arc<Mutex<VirtualFleet>>,
    stepper: tokio::task::JoinHandle<()>,
    address: SocketAddr,
}

impl Sky {
    async fn new() -> Sky {
        let cfg = WorldConfig::default().calm();
        let spec = DroneSpec { name: "r1".into(), position: [0.0, 0.0, 0.0], yaw: 0.0 };
        let mut world = World::new(&cfg, &[spec], 1).unwrap();
        world.set_motors(0, false);
        let addr: SocketAddr = "127.0.0.1:0".parse().unwrap();
        let look = Look::of(&world, RenderConfig::default());
        let fleet =
            VirtualFleet::bind(&[addr], &[0.0], &VirtualTelloConfig::default(), 20.0, look, 1)
                .await
                .unwrap();
        let address = fleet.addresses()[0];
        let (world, fleet) = (Arc::new(Mutex::new(world)), Arc::new(Mutex::new(fleet)));
        let (w, f) = (world.clone(), fleet.clone());
        let stepper = tokio::spawn(async move {
            let mut ticker = tokio::time::interval(Duration::from_millis(20));
            loop {
                ticker.tick().await;
                let (mut w, mut f) = (w.lock().unwrap(), f.lock().unwrap());
                let rc = f.control(&mut w);
                w.step(0.02, &rc).unwrap();
                f.send_states_sensed(&mut w);
            }
        });
        Sky { world, fleet, stepper, address }
    }

    /// The drone, as a link reaches it.
    fn at(&self) -> DroneAt {
        DroneAt { address: self.address, index: 0, start_yaw: 0.0, interface: None }
    }

    fn speed_and_height(&self) -> (f64, f64) {
        let w = self.world.lock().unwrap();
        let s = w.state(0).unwrap();
        (s.velocity.xy().norm(), s.position.z)
    }

    fn phase(&self) -> Phase {
        self.fleet.lock().unwrap().tellos()[0].phase().clone()
    }
}

impl Drop for Sky {
    fn drop(&mut self) {
        self.stepper.abort();
    }
}

async fn outlets() -> (zenoh::Session, LinkOutlets) {
    let spec = SessionSpec { mode: Some(advswarm_bus::SessionMode::Peer), ..Default::default() };
    let session = bus::open(&spec).await.unwrap();
    let key = |topic| {
        let (swarm, robot) = (SwarmName::new("t").unwrap(), RobotId::new("r1").unwrap());
        advswarm_protocol::Key::per_robot(swarm, robot, topic).unwrap().to_key_expr()
    };
    let vio = Outlet::declare(&session, key(advswarm_protocol::Topic::Vio)).await.unwrap();
    let camera = Outlet::declare(&session, key(advswarm_protocol::Topic::Camera)).await.unwrap();
    (session, LinkOutlets { vio, camera, run: 0 })
}

/// A virtual Tello in the air through a link configured by `cfg` (and the session its outlets
/// publish on, kept open).
async fn airborne(cfg: TelloSection) -> (Sky, zenoh::Session, TelloLink) {
    let sky = Sky::new().await;
    let (session, outlets) = outlets().await;
    let swarm = SwarmName::new("t").unwrap();
    let robot = RobotId::new("r1").unwrap();
    let mut link = TelloLink::connect(&cfg, &sky.at(), swarm, robot, outlets).await.unwrap();
    // On the ground until told: the preflight of a healthy drone passes, then takeoff.
    assert_eq!(sky.phase(), Phase::Grounded);
    let checks = crate::tello::preflight::check(&link, &cfg, None).await;
    let names: Vec<&str> = checks.iter().map(|c| c.name.as_str()).collect();
    assert_eq!(names, ["link", "sdk", "battery", "state"], "no video, no landmark check");
    assert!(checks.iter().all(|c| c.passed), "{checks:?}");
    link.takeoff(&cfg).await.unwrap();
    (sky, session, link)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn takes_off_flies_hovers_when_control_stops_and_lands() {
    let (sky, _session, mut link) = airborne(TelloSection::default()).await;
    // Airborne once start returns.
    assert_eq!(sky.phase(), Phase::Flying);
    assert!((sky.speed_and_height().1 - 0.8).abs() < 0.06, "{:?}", sky.speed_and_height());
    // Fly forward for a second, as ticks would.
    for _ in 0..50 {
        link.set_rc([0, 40, 0, 0]);
        assert_eq!(link.idle(), None);
        link.check(0.1, true);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let (moving, _) = sky.speed_and_height();
    assert!(moving > 0.3, "flying forward: {moving} m/s");
    // The ticks stop: within CONTROL_STALE the link puts the drone in hover, which brakes it.
    let mut hovering_at = None;
    for i in 0..100 {
        if let Some(why) = link.idle() {
            panic!("landed: {why}");
        }
        if hovering_at.is_none() && link.events.iter().any(|e| e.contains("hovering")) {
            hovering_at = Some(i);
        }
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
    let at = hovering_at.expect("a hovering event") as f64 * 0.03;
    assert!(at <= CONTROL_STALE.as_secs_f64() + 0.1, "hover after {at} s");
    let (still, _) = sky.speed_and_height();
    assert!(still < 0.1, "braked to {still} m/s");
    let sent_before = link.tello().stats().rc_sent;
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert_eq!(link.tello().stats().rc_sent, sent_before, "no rc repeated while hovering");
    // Land: acknowledged, motors off on the ground.
    link.land("test over", std::future::pending()).await;
    assert_eq!(sky.phase(), Phase::Grounded);
    assert_eq!(sky.speed_and_height().1, 0.0);
    assert!(link.stats().landed);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_run_clock_that_falls_silent_lands_the_drone() {
    let (sky, _session, mut link) = airborne(TelloSection::default()).await;
    // Ticks on a clock, then the clock (the coordinator) is gone and the ticks with it.
    let started = Instant::now();
    for k in 0..25 {
        link.clock(k, k * 20_000_000, Duration::from_millis(20));
        link.set_rc([0; 4]);
        assert_eq!(link.check(0.1, true), None);
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let silent_from = Instant::now();
    let mut why = None;
    for _ in 0..200 {
        why = link.idle();
        if why.is_some() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let why = why.expect("the flight ends without its clock");
    let after = silent_from.elapsed();
    assert!(why.contains("clock"), "{why}");
    assert!(after >= CLOCK_LOST - Duration::from_millis(50), "{after:?}: hovered first");
    assert!(started.elapsed() < Duration::from_secs(10));
    link.land(&why, std::future::pending()).await;
    assert_eq!(sky.phase(), Phase::Grounded);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lost_estimate_between_ticks_lands() {
    let mut cfg = TelloSection::default();
    cfg.safety.lost_land_s = 0.5;
    let (_sky, _session, mut link) = airborne(cfg).await;
    // Before any tick, idling is not a lost estimate.
    for _ in 0..30 {
        assert_eq!(link.idle(), None);
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
    // One tick with a poor estimate, then nothing: the watchdog lands it from idle().
    link.set_rc([0; 4]);
    assert_eq!(link.check(2.0, false), None);
    let mut why = None;
    for _ in 0..100 {
        why = link.idle();
        if why.is_some() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let why = why.expect("landed by the watchdog");
    assert!(why.contains("estimate lost"), "{why}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn preflight_fails_a_low_battery_says_what_to_do_and_leaves_the_drone_down() {
    let sky = Sky::new().await;
    sky.fleet.lock().unwrap().set_battery(0, 25.0);
    let cfg = TelloSection::default(); // takeoff needs more than 30 %
    let (_session, outlets) = outlets().await;
    let swarm = SwarmName::new("t").unwrap();
    let robot = RobotId::new("r1").unwrap();
    let link = TelloLink::connect(&cfg, &sky.at(), swarm, robot, outlets).await.unwrap();
    let checks = crate::tello::preflight::check(&link, &cfg, None).await;
    let battery = checks.iter().find(|c| c.name == "battery").expect("a battery check");
    assert!(!battery.passed, "{battery:?}");
    assert!(battery.detail.starts_with("25 %"), "{battery:?}");
    assert!(battery.remedy.contains("battery_takeoff_pct"), "{battery:?}");
    assert!(checks.iter().filter(|c| c.name != "battery").all(|c| c.passed), "{checks:?}");
    drop(link);
    assert_eq!(sky.phase(), Phase::Grounded);
}
