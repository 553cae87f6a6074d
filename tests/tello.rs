//! Flying through the Tello SDK end to end: `advswarm run` with virtual Tellos (real UDP for the
//! commands and the state, the same driver a real Tello gets), the watchdog, and the standalone
//! `advswarm virtual-tello` under bad input.

mod common;

use common::{Run, exp01_with, pid_of, root, wait_rows};
use nix::sys::signal::Signal;
use serde_json::Value;
use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Realtime runs one at a time: several at once on a 2-core machine would measure the machine.
static REALTIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn realtime_slot() -> std::sync::MutexGuard<'static, ()> {
    REALTIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn tello_config(replacements: &[(&str, &str)]) -> String {
    let mut text =
        std::fs::read_to_string(root().join("configs/scenarios/tello-virtual.toml")).unwrap();
    for (from, to) in replacements {
        assert_eq!(text.matches(from).count(), 1, "{from:?} must occur once in tello-virtual.toml");
        text = text.replace(from, to);
    }
    text
}

fn json(path: &std::path::Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

fn pair_truth_rms(s: &Value) -> f64 {
    s["formation"]["pairs"]["r2-r1"]["truth"]["rms_m"].as_f64().unwrap_or(f64::NAN)
}

#[test]
fn virtual_tellos_fly_exp01_in_realtime_and_converge_as_in_lockstep() {
    let _slot = realtime_slot();
    let lockstep = Run::new(&exp01_with(&[])).finish();
    assert!(lockstep.status.success(), "{}", lockstep.stderr);
    let reference = pair_truth_rms(&common::summary(&lockstep));

    let run = Run::new(&tello_config(&[])).finish();
    let logs = std::fs::read_dir(run.out.join("logs"))
        .map(|d| {
            d.flatten()
                .map(|e| {
                    format!(
                        "{}:\n{}",
                        e.path().display(),
                        std::fs::read_to_string(e.path()).unwrap_or_default()
                    )
                })
                .collect::<Vec<_>>()
                .join("\n")
        })
        .unwrap_or_default();
    assert!(run.status.success(), "{}\n{logs}", run.stderr);
    let s = common::summary(&run);
    let rms = pair_truth_rms(&s);
    eprintln!(
        "formation RMS on truth, t >= 10 s: lockstep {reference:.4} m, virtual Tellos {rms:.4} m"
    );
    assert!(
        rms.is_finite() && rms <= (2.0 * reference).max(reference + 0.05),
        "{rms} vs {reference}"
    );

    // The command path was UDP: the virtual Tellos flew what the drivers sent.
    let sim = json(&run.out.join("sim.stats.json"));
    let fleet = &sim["virtual_tellos"];
    assert_eq!(fleet["grounded_at_exit"], true, "both drones landed: {fleet}");
    assert_eq!(fleet["stats"]["refused"], 0, "{fleet}");
    assert_eq!(fleet["stats"]["auto_landings"], 0, "{fleet}");
    let ticks = s["ticks"].as_u64().unwrap();
    for r in ["r1", "r2"] {
        let a = json(&run.out.join(format!("agent-{r}.stats.json")));
        let t = &a["tello"];
        assert_eq!(t["landed"], true, "{r}: {t}");
        let driver = &t["driver"];
        // 1000 ticks at 50 Hz is 20 s of rc at up to 20 Hz.
        let rc = driver["rc_sent"].as_u64().unwrap();
        assert!(rc > 200, "{r}: {rc} rc datagrams for {ticks} ticks: {driver}");
        assert_eq!(driver["timeouts"], 0, "{r}: {driver}");
        // command, port, battery?, takeoff, land: all acknowledged.
        assert!(driver["acked"].as_u64().unwrap() >= 5, "{r}: {driver}");
        // VIO came from the state strings: about 20 Hz for 20 s.
        assert!(a["ticks"].as_u64().unwrap() > ticks / 2, "{r}: {a}");
        let events = t["events"].to_string();
        assert!(events.contains("landing: the run is over"), "{r}: {events}");
    }
    assert!(fleet["stats"]["datagrams"].as_u64().unwrap() > 400, "{fleet}");
}

#[test]
fn a_signal_lands_the_drone_and_a_second_one_cuts_the_motors() {
    let _slot = realtime_slot();
    let run = Run::new(&tello_config(&[("ticks = 1000 ", "ticks = 1500 ")]));
    let mut child = common::spawn_run(&run);
    // Wait until the drones are flying the run, then interrupt r2's agent once: it lands.
    assert!(
        wait_rows(&run.out().join("agent-r2.csv"), 100, Duration::from_secs(120)),
        "r2 never ran"
    );
    kill_one(pid_of(&run, "agent-r2"), Signal::SIGINT);
    assert!(wait_rows(&run.out().join("agent-r1.csv"), 400, Duration::from_secs(60)), "r1 stopped");
    // r1: two interrupts in a row, the second while it is landing.
    let r1 = pid_of(&run, "agent-r1");
    kill_one(r1, Signal::SIGINT);
    std::thread::sleep(Duration::from_millis(300));
    kill_one(r1, Signal::SIGINT);
    let finished = run.wait(&mut child);
    let r2 = json(&finished.out.join("agent-r2.stats.json"));
    assert_eq!(r2["tello"]["landed"], true, "{r2}");
    let r2_events = r2["tello"]["events"].to_string();
    assert!(r2_events.contains("landing") && !r2_events.contains("emergency"), "{r2_events}");
    let r1 = json(&finished.out.join("agent-r1.stats.json"));
    let r1_events = r1["tello"]["events"].to_string();
    assert!(r1_events.contains("second interrupt: emergency"), "{r1_events}");
    assert!(r1["tello"]["driver"]["urgent_sent"].as_u64().unwrap() >= 1, "{r1}");
}

fn kill_one(pid: u32, signal: Signal) {
    common::kill_pid(pid, signal);
}

/// A loopback UDP port where nothing listens.
fn dead_address() -> std::net::SocketAddr {
    UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap()
}

#[test]
fn a_drone_that_never_answers_is_a_clear_error() {
    let dead = dead_address();
    let started = Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .args(["tello", "--drone", &dead.to_string(), "--reply-timeout-s", "0.2", "battery?"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains(&dead.to_string()) && stderr.contains("no reply to \"command\""),
        "{stderr}"
    );
    assert!(started.elapsed() < Duration::from_secs(20), "{:?}", started.elapsed());

    // The agent says the same, naming its robot, and takes nothing off.
    let port = common::free_port();
    let mut router = Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .args(["router", "--listen", &format!("tcp/127.0.0.1:{port}")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let dir = tempfile::TempDir::new().unwrap();
    let config = dir.path().join("exp.toml");
    // An agent started by hand beside an open router: an open bus.
    let open =
        tello_config(&[("reply_timeout_s = 1.0 ", "reply_timeout_s = 0.2 "), common::OPEN_BUS]);
    std::fs::write(&config, open).unwrap();
    let agent = Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .args(["agent", "--robot", "r1", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(dir.path())
        .args(["--connect", &format!("tcp/127.0.0.1:{port}"), "--tello", &format!("r1={dead}")])
        .output()
        .unwrap();
    let _ = router.kill();
    let _ = router.wait();
    let stderr = String::from_utf8_lossy(&agent.stderr);
    assert!(!agent.status.success());
    assert!(
        stderr.contains("r1: Tello at") && stderr.contains("no reply to \"command\""),
        "{stderr}"
    );
}

#[test]
fn advswarm_run_refuses_to_fly_real_drones_on_the_oracle_camera() {
    let text = tello_config(&[
        ("virtual = true ", "virtual = false "),
        ("offset = [0.0, 0.0]", "offset = [0.0, 0.0]\ntello = \"192.168.10.11\""),
        ("offset = [-0.9, 0.0]", "offset = [-0.9, 0.0]\ntello = \"192.168.10.12\""),
    ]);
    let run = Run::new(&text).finish();
    assert!(!run.status.success());
    assert!(run.stderr.contains("virtual = false flies real drones"), "{}", run.stderr);
    // Without an address a real drone is a config error naming the field.
    let run = Run::new(&tello_config(&[("virtual = true ", "virtual = false ")])).finish();
    assert!(!run.status.success());
    assert!(run.stderr.contains("robots[0].tello"), "{}", run.stderr);
}

/// `advswarm virtual-tello` on a free loopback port; returns the child and the bound address.
fn virtual_tello(args: &[&str]) -> (std::process::Child, std::net::SocketAddr) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .args(["virtual-tello", "--drone", "127.0.0.1:0", "--calm"])
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(child.stdout.take().unwrap()),
        &mut line,
    )
    .unwrap();
    let addr =
        line.split_whitespace().nth(2).unwrap_or_else(|| panic!("{line:?}")).parse().unwrap();
    (child, addr)
}

struct Client {
    sock: UdpSocket,
    drone: std::net::SocketAddr,
}

impl Client {
    fn new(drone: std::net::SocketAddr) -> Self {
        let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
        sock.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        Client { sock, drone }
    }

    fn ask(&self, bytes: &[u8]) -> String {
        self.sock.send_to(bytes, self.drone).unwrap();
        let mut buf = [0u8; 512];
        let (n, _) = self.sock.recv_from(&mut buf).expect("a reply");
        String::from_utf8_lossy(&buf[..n]).into_owned()
    }
}

#[test]
fn the_virtual_tello_answers_garbage_with_errors_and_keeps_flying() {
    let (mut child, drone) = virtual_tello(&["--duration-s", "30"]);
    let c = Client::new(drone);
    assert_eq!(c.ask(b"command"), "ok");
    assert_eq!(c.ask(b"\xff\xfe\x00"), "error Not text");
    assert_eq!(c.ask(b"fly to the moon"), "unknown command: fly");
    assert!(c.ask(b"forward 9999").starts_with("error forward: distance"));
    assert!(c.ask(b"rc 1 2 3").starts_with("error rc: expected 4"));
    assert_eq!(c.ask(&[b'a'; 3000]), "error Command too long");
    assert_eq!(c.ask(b""), "error Empty command");
    // Still a drone: it answers, takes off and lands.
    assert_eq!(c.ask(b"battery?"), "100");
    assert_eq!(c.ask(b"takeoff"), "ok");
    assert_eq!(c.ask(b"land"), "ok");
    let _ = child.kill();
    let _ = child.wait();
}

#[test]
fn state_goes_to_the_controller_and_follows_port() {
    let (mut child, drone) = virtual_tello(&["--duration-s", "30", "--state-hz", "20"]);
    let c = Client::new(drone);
    let state = UdpSocket::bind("127.0.0.1:0").unwrap();
    state.set_read_timeout(Some(Duration::from_secs(3))).unwrap();
    assert_eq!(c.ask(b"command"), "ok");
    let port = state.local_addr().unwrap().port();
    assert_eq!(c.ask(format!("port {port} 11111").as_bytes()), "ok");
    let mut buf = [0u8; 1024];
    let (n, from) = state.recv_from(&mut buf).expect("state at the new port");
    assert_eq!(from, drone, "state comes from the drone's address");
    let (parsed, unknown) = advswarm_tello::TelloState::parse(&buf[..n]).expect("a state string");
    assert!(unknown.is_empty());
    assert_eq!(parsed.bat, 100.0);
    assert_eq!(parsed.h, 0.0, "on the ground");
    let _ = child.kill();
    let _ = child.wait();
}

#[test]
fn a_refusal_is_an_error_with_the_drones_reason() {
    // An empty battery: the virtual Tello answers "error No valid battery" to takeoff.
    let (mut child, drone) = virtual_tello(&["--duration-s", "30", "--battery", "5"]);
    let out = Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .args(["tello", "--drone", &drone.to_string(), "battery?", "takeoff"])
        .output()
        .unwrap();
    let _ = child.kill();
    let _ = child.wait();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stdout.contains("battery?: 5"), "{stdout}");
    assert!(stderr.contains("takeoff") && stderr.contains("No valid battery"), "{stderr}");
}

#[test]
fn video_flows_from_the_virtual_tello_through_the_decoder() {
    let _slot = realtime_slot();
    let run = Run::new(&tello_config(&[
        ("video = false ", "video = true  "),
        ("ticks = 1000 ", "ticks = 300  "),
    ]))
    .finish();
    assert!(run.status.success(), "{}", run.stderr);
    let sim = json(&run.out.join("sim.stats.json"));
    for (i, r) in ["r1", "r2"].iter().enumerate() {
        let sent = sim["virtual_tellos"]["video"][i]["frames"].as_u64().unwrap();
        let a = json(&run.out.join(format!("agent-{r}.stats.json")));
        let v = &a["tello"]["video"];
        let decoded = v["frames_decoded"].as_u64().unwrap();
        // 10 frames/s for 6 s and the takeoff. The agent's count is taken when it has landed,
        // while the last frames may still be in its decoder (it runs a frame behind anyway).
        assert!(sent >= 50 && decoded * 10 >= sent * 9, "{r}: sent {sent}, decoded {decoded}: {v}");
        assert_eq!(v["decode_errors"], 0, "{r}: {v}");
        assert_eq!(v["wrong_source"], 0, "{r}: {v}");
    }
}

/// The glass-to-rc path as a real flight runs it: each virtual Tello renders its camera, encodes
/// it to H.264 and streams it after `streamon`; each agent decodes, detects with the shipped
/// model, estimates and flies its rc back over UDP. Exp. 1 converges on that alone.
#[test]
fn exp01_converges_on_the_detector_through_rendered_h264_from_virtual_tellos() {
    let _slot = realtime_slot();
    let run = Run::new(&tello_config(&[
        ("source = \"oracle\" ", "source = \"detector\""),
        ("video = false ", "video = true  "),
        // 640x480 (setresolution low): two renders, encoders, decoders and detectors at 30 fps
        // fit two cores; the 960x720 default is measured in BENCHMARKS.md.
        ("video_resolution = \"high\"", "video_resolution = \"low\" "),
    ]))
    .finish();
    assert!(run.status.success(), "{}", run.stderr);
    let s = common::summary(&run);
    // Every robot flew the whole run: a few ticks between frames may be missing on a loaded
    // machine (a burst of late frames), not whole seconds.
    let missing: u64 =
        s["missing"].as_array().unwrap().iter().filter_map(|m| m["count"].as_u64()).sum();
    assert!(missing < 100, "{}", s["missing"]);
    let rms = pair_truth_rms(&s);
    eprintln!("formation RMS on truth, t >= 10 s, through H.264 and the detector: {rms:.4} m");
    assert!(rms.is_finite() && rms <= 0.15, "{rms}");
    let sim = json(&run.out.join("sim.stats.json"));
    for (i, r) in ["r1", "r2"].iter().enumerate() {
        let sent = &sim["virtual_tellos"]["video"][i];
        assert_eq!(sent["errors"], 0, "{r}: {sent}");
        let a = json(&run.out.join(format!("agent-{r}.stats.json")));
        let (tello, seen) = (&a["tello"], &a["perception"]);
        // 30 frames a second for 20 s, less what two cores drop under load.
        let frames = seen["frames"].as_u64().unwrap();
        assert!(frames >= 300, "{r}: {frames} frames detected: {seen}");
        // Every frame published on the run's clock reached the detector, but for those the
        // agent had no time for (latest wins) and those before its first tick.
        let published = tello["camera_frames"].as_u64().unwrap();
        assert!(
            frames <= published && frames * 10 >= published * 8,
            "{r}: {frames} of {published}"
        );
        let with_landmark = seen["frames_with_class"]["81"].as_u64().unwrap_or(0);
        assert!(
            with_landmark * 10 >= frames * 9,
            "{r}: the landmark in {with_landmark} of {frames}"
        );
        assert_eq!(tello["video"]["decode_errors"], 0, "{r}: {tello}");
    }
}

#[test]
fn a_drone_that_cannot_see_the_landmark_is_landed_by_the_watchdog() {
    let _slot = realtime_slot();
    // No boxes ever: the estimate stays on its prior and its covariance grows.
    let text = tello_config(&[
        ("p_detect = 1.0 ", "p_detect = 0.0 "),
        ("lost_land_s = 5.0 ", "lost_land_s = 1.0 "),
        ("ticks = 1000 ", "ticks = 400  "),
    ]);
    let run = Run::new(&text).finish();
    for r in ["r1", "r2"] {
        let a = json(&run.out.join(format!("agent-{r}.stats.json")));
        let why = a["landed_because"].as_str().unwrap_or_default();
        assert!(why.contains("estimate lost for 1 s"), "{r}: {a}");
        assert_eq!(a["tello"]["landed"], true, "{r}");
        let log = std::fs::read_to_string(run.out.join(format!("logs/agent-{r}.log")))
            .unwrap_or_default();
        assert!(log.contains("landed by the watchdog"), "{r}: {log}");
    }
    let sim = json(&run.out.join("sim.stats.json"));
    assert_eq!(sim["virtual_tellos"]["grounded_at_exit"], true, "{sim}");
}
