//! The virtual Tello flown in a real `advswarm_sim::World`: SDK answers, phases and timing.

use super::*;
use advswarm_sim::{DroneSpec, World, WorldConfig};

/// A world with one drone on the ground at (1, 2, 0) facing `yaw`, and its virtual Tello.
struct Rig {
    world: World,
    tello: VirtualTello,
    t: f64,
    replies: Vec<String>,
}

const DT: f64 = 0.02;

impl Rig {
    fn new(yaw: f64) -> Self {
        let cfg = WorldConfig::default().calm();
        let spec = DroneSpec { name: "r1".into(), position: [1.0, 2.0, 0.0], yaw };
        let world = World::new(&cfg, &[spec], 7).expect("world");
        let tello = VirtualTello::new(VirtualTelloConfig::default(), "0TQDVIRTUAL1", yaw);
        Rig { world, tello, t: 0.0, replies: Vec::new() }
    }

    fn view(&self) -> DroneView {
        let s = self.world.state(0).expect("drone");
        DroneView { position: s.position, velocity: s.velocity, yaw: s.yaw, tilt: s.tilt }
    }

    fn send(&mut self, text: &str) -> Handled {
        let view = self.view();
        self.tello.handle(text.as_bytes(), self.t, &view)
    }

    /// Steps the world for `seconds`, collecting deferred replies.
    fn run(&mut self, seconds: f64) {
        for _ in 0..(seconds / DT).round() as usize {
            let view = self.view();
            let c = self.tello.control(self.t, &view);
            self.world.set_motors(0, c.motors);
            self.world.step(DT, &[c.rc]).expect("step");
            self.t += DT;
            self.replies.extend(c.reply);
        }
    }

    fn z(&self) -> f64 {
        self.view().position.z
    }
}

fn reply(text: &str) -> Handled {
    Handled::Reply(text.to_owned())
}

#[test]
fn obeys_only_command_first_and_answers_reads() {
    let mut r = Rig::new(0.0);
    assert_eq!(r.send("takeoff"), reply("error Not in SDK mode"));
    assert_eq!(r.send("command"), reply("ok"));
    assert_eq!(r.send("battery?"), reply("100"));
    assert_eq!(r.send("sn?"), reply("0TQDVIRTUAL1"));
    assert_eq!(r.send("sdk?"), reply("30"));
    // The SDK 1.3 reads djitellopy's query_* use, as integers where the guide has integers.
    assert_eq!(r.send("speed?"), reply("100"));
    assert_eq!(r.send("time?"), reply("0"));
    assert_eq!(r.send("height?"), reply("0"));
    assert_eq!(r.send("tof?"), reply("100mm"), "10 cm on the ground, as a real Tello reads");
    assert_eq!(r.send("attitude?"), reply("pitch:0;roll:0;yaw:0;"));
    // 1 g of the world (9.81 m/s²) in thousandths of standard g, on the SDK's down axis.
    let Handled::Reply(acc) = r.send("acceleration?") else { panic!("no reply") };
    let agz: f64 =
        acc.split("agz:").nth(1).and_then(|v| v.trim_end_matches(';').parse().ok()).expect("agz");
    assert!(acc.starts_with("agx:") && (agz + 1000.0).abs() < 1.0, "{acc}");
    assert_eq!(r.send("jump"), reply("unknown command: jump"));
    assert!(
        matches!(r.send("rc 0 0 0 101"), Handled::Reply(e) if e.starts_with("error rc: channel"))
    );
    assert_eq!(r.send("port 9000 9001"), reply("ok"));
    assert_eq!(r.tello.ports(), (9000, 9001));
    assert_eq!(r.send("streamon"), reply("ok"));
    assert!(r.tello.streaming());
    assert_eq!(r.send("land"), reply("error Not flying"));
    assert_eq!(r.send("forward 50"), reply("error Not flying"));
    assert_eq!(r.tello.handle(&[0xff, 0x00], 0.0, &r.view()), reply("error Not text"));
}

#[test]
fn takeoff_climbs_then_answers_and_land_stops_the_motors() {
    let mut r = Rig::new(0.0);
    r.send("command");
    r.run(1.0);
    assert_eq!(r.z(), 0.0, "motors off: stays on the ground");
    assert_eq!(r.send("takeoff"), Handled::Later);
    assert_eq!(r.send("takeoff"), reply("error Already flying"));
    r.run(1.0);
    assert!(r.replies.is_empty(), "no ok before the minimum takeoff time");
    r.run(3.0);
    assert_eq!(r.replies, ["ok"]);
    assert!((r.z() - 0.8).abs() < 0.06, "hovers at the takeoff height: {}", r.z());
    assert_eq!(*r.tello.phase(), Phase::Flying);
    assert!(r.tello.battery() < 100.0, "the battery drains in flight");
    assert_eq!(r.send("land"), Handled::Later);
    r.run(4.0);
    assert_eq!(r.replies, ["ok", "ok"]);
    assert_eq!(r.z(), 0.0);
    assert_eq!(r.world.motors(0), Some(false));
}

#[test]
fn rc_flies_the_world_and_times_out_to_hover() {
    let mut r = Rig::new(0.0);
    r.send("command");
    r.send("takeoff");
    r.run(4.0);
    let x0 = r.view().position.x;
    // Pitch forward 30 % for 1 s, resent at 20 Hz as a driver does.
    for _ in 0..20 {
        assert_eq!(r.send("rc 0 30 0 0"), Handled::Silent);
        r.run(0.05);
    }
    let moved = r.view().position.x - x0;
    assert!(moved > 0.2, "pitch forward moves along +x at yaw 0: {moved}");
    // No more rc: after rc_timeout it hovers and slows down.
    r.run(3.0);
    assert!(r.view().velocity.norm() < 0.15, "{:?}", r.view().velocity);
}

#[test]
fn lands_by_itself_after_15_s_without_a_command() {
    let mut r = Rig::new(0.0);
    r.send("command");
    r.send("takeoff");
    r.run(4.0);
    r.run(10.0);
    assert_eq!(*r.tello.phase(), Phase::Flying, "still flying 14 s after takeoff was sent");
    r.run(6.0);
    assert_eq!(*r.tello.phase(), Phase::Grounded);
    assert_eq!(r.tello.auto_landings, 1);
    assert_eq!(r.z(), 0.0);
}

#[test]
fn emergency_cuts_the_motors_at_once() {
    let mut r = Rig::new(0.0);
    r.send("command");
    r.send("takeoff");
    r.run(4.0);
    assert_eq!(r.send("emergency"), reply("ok"));
    r.run(DT);
    assert_eq!(r.z(), 0.0);
    assert_eq!(r.world.motors(0), Some(false));
}

#[test]
fn moves_are_in_the_body_frame_and_answered_when_done() {
    // Facing +y (ψ = 90°): forward is +y in W.
    let mut r = Rig::new(std::f64::consts::FRAC_PI_2);
    r.send("command");
    r.send("takeoff");
    r.run(4.0);
    let p0 = r.view().position;
    assert_eq!(r.send("forward 50"), Handled::Later);
    assert!(matches!(r.send("forward 50"), Handled::Reply(e) if e == "error Not joystick"));
    r.run(8.0);
    assert_eq!(r.replies, ["ok", "ok"]);
    let d = r.view().position - p0;
    assert!((d.y - 0.5).abs() < 0.06 && d.x.abs() < 0.06, "{d:?}");
    assert_eq!(r.send("cw 90"), Handled::Later);
    r.run(4.0);
    assert_eq!(r.replies.len(), 3);
    assert!(r.view().yaw.abs() < 0.05, "90° clockwise from +y faces +x: {}", r.view().yaw);
}

#[test]
fn state_string_reads_back_as_the_drone() {
    let mut r = Rig::new(0.3);
    r.send("command");
    r.send("takeoff");
    r.run(4.0);
    let view = r.view();
    let s = r.world.state(0).expect("drone");
    let text = r.tello.state_string(&view, Vector3::new(0.31, -0.12, 0.0), s.attitude());
    let (state, unknown) = TelloState::parse(text.as_bytes()).expect("parses");
    assert!(unknown.is_empty());
    let si = state.to_si(0.3);
    assert!((si.velocity - Vector3::new(0.31, -0.12, 0.0)).norm() < 0.08);
    assert!((si.height() - view.position.z).abs() < 0.006);
    assert!(si.attitude.angle_to(&s.attitude()) < 1.5f64.to_radians());
    assert!(si.battery_pct <= 100.0 && si.battery_pct > 90.0);
}
