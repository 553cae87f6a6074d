//! Fuzz entry `tello_command` (fuzz/fuzz_targets/tello_command.rs runs it under libFuzzer,
//! tests/fuzz_regressions.rs over the corpus on stable): the input is a sequence of datagrams to
//! a virtual Tello's command port, one per line (`\n` separates them), flown in a real world.
//!
//! Each datagram goes through the agent's `Command` parser (a command it parses prints back as
//! text that parses to the same command) and then to `VirtualTello::handle`; the world then
//! runs 0.1 s, or until a manoeuvre's deferred reply (25 s at most), as a driver waits for it.
//! Beyond "never panics": every reply to a command the driver could have sent is one its
//! `Reply::parse` accepts, of the kind the command expects, and every state string the drone
//! sends parses as the state listener reads it.

use advswarm_sim::{DroneSpec, World, WorldConfig};
use advswarm_tello::virtual_drone::{DroneView, Handled, VirtualTello, VirtualTelloConfig};
use advswarm_tello::{Answer, Command, Reply, TelloState};

/// World step, s.
const DT: f64 = 0.05;
/// Datagrams read from one input, at most.
const MAX_DATAGRAMS: usize = 64;

/// The drone, its world and the time.
struct Rig {
    world: World,
    tello: VirtualTello,
    t: f64,
}

impl Rig {
    fn view(&self) -> DroneView {
        let Some(s) = self.world.state(0) else { panic!("the rig has one drone") };
        DroneView { position: s.position, velocity: s.velocity, yaw: s.yaw, tilt: s.tilt }
    }

    /// Runs the world one step; the deferred reply of that step, if any.
    fn step(&mut self) -> Option<String> {
        let view = self.view();
        let c = self.tello.control(self.t, &view);
        self.world.set_motors(0, c.motors);
        if let Err(e) = self.world.step(DT, &[c.rc]) {
            panic!("the world refuses the virtual Tello's rc {:?}: {e}", c.rc);
        }
        self.t += DT;
        let Some(s) = self.world.state(0) else { panic!("the rig has one drone") };
        let text = self.tello.state_string(&self.view(), s.velocity, s.attitude());
        if let Err(e) = TelloState::parse(text.as_bytes()) {
            panic!("the virtual Tello's state {text:?} does not parse: {e}");
        }
        c.reply
    }
}

/// A reply the driver reads: it parses, and is of the kind `answer` (unless `None`).
fn check_reply(what: &str, text: &str, answer: Answer) {
    match Reply::parse(text.as_bytes()) {
        Ok(reply) => assert!(
            answer == Answer::None || reply.fits(answer),
            "{what}: the reply {text:?} is not the kind {answer:?}"
        ),
        Err(why) => panic!("{what}: the reply {text:?} does not parse ({why})"),
    }
}

/// The entry: never panics, whatever `data` is.
pub fn run(data: &[u8]) {
    let spec = DroneSpec { name: "r1".into(), position: [1.0, 2.0, 0.0], yaw: 0.3 };
    let world = match World::new(&WorldConfig::default().calm(), &[spec], 7) {
        Ok(w) => w,
        Err(e) => panic!("the default world is valid: {e}"),
    };
    let tello = VirtualTello::new(VirtualTelloConfig::default(), "0TQDVIRTUAL1", 0.3);
    let mut rig = Rig { world, tello, t: 0.0 };
    for datagram in data.split(|&b| b == b'\n').take(MAX_DATAGRAMS) {
        let command = std::str::from_utf8(datagram).ok().and_then(|t| t.parse::<Command>().ok());
        if let Some(c) = &command {
            assert_eq!(c.validate(), Ok(()), "{c}: parsed but invalid");
            assert_eq!(c.to_string().parse::<Command>().as_ref(), Ok(c), "{c}: no round trip");
        }
        let view = rig.view();
        let handled = rig.tello.handle(datagram, rig.t, &view);
        match (&handled, &command) {
            (Handled::Reply(text), Some(c)) => check_reply(&c.to_string(), text, c.answer()),
            (Handled::Later | Handled::Silent, None) => {
                panic!("{datagram:02x?}: not a command, yet answered {handled:?}")
            }
            _ => {}
        }
        let steps = if handled == Handled::Later { (25.0 / DT) as usize } else { 2 };
        for _ in 0..steps {
            if let Some(text) = rig.step() {
                // Only manoeuvres answer later: takeoff, land, moves, rotations, flips, go.
                check_reply("a manoeuvre", &text, Answer::OkOrError);
                if handled == Handled::Later {
                    break;
                }
            }
        }
    }
}
