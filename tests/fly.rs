//! `advswarm fly` end to end against `advswarm virtual-tello`: separate processes that speak the
//! Tello SDK over UDP and stream rendered H.264 — the flight software is the one that flies real
//! drones, and cannot tell these from real ones.

mod common;

use common::root;
use serde_json::Value;
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Flights one at a time: two at once on a 2-core machine would measure the machine.
static FLIGHT: std::sync::Mutex<()> = std::sync::Mutex::new(());

const CONFIG: &str = "configs/flight/two-tellos-loopback.toml";

/// Two virtual Tellos in the flight config's world, on free loopback ports; killed when dropped.
struct Tellos {
    child: Child,
    addresses: Vec<String>,
}

impl Tellos {
    /// The drones, with `faults` (`--battery-of`, `--broken-camera`) given to virtual-tello.
    fn start(truth: &Path, faults: &[&str]) -> Tellos {
        let mut child = Command::new(env!("CARGO_BIN_EXE_advswarm"))
            .args(["virtual-tello", "--config", CONFIG, "--duration-s", "120"])
            .args(["--drone", "127.0.0.2:0", "--drone", "127.0.0.3:0"])
            .args(faults)
            .arg("--truth")
            .arg(truth)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn advswarm virtual-tello");
        let mut lines = std::io::BufReader::new(child.stdout.take().expect("stdout")).lines();
        let addresses = (0..2)
            .map(|i| {
                let line = lines.next().expect("a line per drone").expect("text");
                let prefix = format!("virtual-tello {i} ");
                line.strip_prefix(&prefix).unwrap_or_else(|| panic!("{line:?}")).to_owned()
            })
            .collect();
        Tellos { child, addresses }
    }
}

impl Drop for Tellos {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The flight config with the drones' bound addresses and `edits` (each text once in it,
/// replaced).
fn flight_config(dir: &Path, tellos: &Tellos, edits: &[(&str, &str)]) -> PathBuf {
    let mut text = std::fs::read_to_string(root().join(CONFIG)).unwrap();
    for (from, to) in edits {
        assert_eq!(text.matches(from).count(), 1, "{from} once in {CONFIG}");
        text = text.replace(from, to);
    }
    for (from, to) in ["127.0.0.2:8889", "127.0.0.3:8889"].iter().zip(&tellos.addresses) {
        assert_eq!(text.matches(from).count(), 1, "{from} once in {CONFIG}");
        text = text.replace(from, to);
    }
    let path = dir.join("flight.toml");
    std::fs::write(&path, text).unwrap();
    path
}

/// A flight ready to go: virtual Tellos up, its config written, in a directory of its own.
struct Flight {
    dir: tempfile::TempDir,
    truth: PathBuf,
    config: PathBuf,
    _tellos: Tellos,
}

impl Flight {
    fn prepare() -> Flight {
        Self::prepare_with(&[], &[])
    }

    /// With drone faults for virtual-tello and edits of the flight's config.
    fn prepare_with(faults: &[&str], edits: &[(&str, &str)]) -> Flight {
        let dir = tempfile::tempdir().unwrap();
        let truth = dir.path().join("mocap.csv");
        let tellos = Tellos::start(&truth, faults);
        let config = flight_config(dir.path(), &tellos, edits);
        Flight { dir, truth, config, _tellos: tellos }
    }

    /// The highest any drone was, m (robot minus landmark: the landmark stands on the floor).
    fn highest(&self) -> f64 {
        let text = std::fs::read_to_string(&self.truth).unwrap();
        let mut rows = csv::Reader::from_reader(text.as_bytes());
        let z = rows.headers().unwrap().iter().position(|h| h == "z").expect("a z column");
        rows.records().map(|r| r.unwrap()[z].parse::<f64>().unwrap()).fold(f64::MIN, f64::max)
    }

    fn out(&self) -> PathBuf {
        self.dir.path().join("out")
    }

    /// `advswarm fly` on the config, scored against the drones' truth.
    fn fly(&self) -> Child {
        fly(&self.config, &self.out(), &self.truth, &[])
    }
}

fn fly(config: &Path, out: &Path, truth: &Path, extra: &[&str]) -> Child {
    let log = std::fs::File::create(out.with_extension("log")).unwrap();
    Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .arg("fly")
        .arg(config)
        .arg("--out")
        .arg(out)
        .arg("--truth")
        .arg(truth)
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .expect("spawn advswarm fly")
}

/// Waits (bounded) for a flight; kills it on timeout.
fn wait(child: &mut Child, out: &Path) -> (ExitStatus, String) {
    let started = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if started.elapsed() > Duration::from_secs(180) {
            let _ = child.kill();
            panic!("advswarm fly still running after 180 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    (status, std::fs::read_to_string(out.with_extension("log")).unwrap_or_default())
}

fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

#[test]
fn fly_flies_exp01_on_virtual_tellos_and_scores_it_against_their_truth() {
    let _slot = FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
    let f = Flight::prepare();
    let out = f.out();
    let (status, log) = wait(&mut f.fly(), &out);
    assert!(status.success(), "{log}");
    let s = json(&out.join("summary.json"));
    // The truth came from the drones' own file, mapped onto the coordinator's ticks.
    let pair = &s["formation"]["pairs"]["r2-r1"];
    let rms = pair["truth"]["rms_m"].as_f64().unwrap_or(f64::NAN);
    eprintln!("advswarm fly: formation RMS on the virtual Tellos' truth, t >= 10 s: {rms:.4} m");
    assert!(rms.is_finite() && rms <= 0.15, "{pair}");
    assert!(pair["truth_ticks"].as_u64().unwrap() >= 900, "{pair}");
    let coordinator = json(&out.join("coordinator.stats.json"));
    assert_eq!(coordinator["ended_by"], "ticks", "{coordinator}");
    assert!(!out.join("sim.stats.json").exists(), "a flight runs no simulator");
    let mut took_off = Vec::new();
    for r in ["r1", "r2"] {
        let a = json(&out.join(format!("agent-{r}.stats.json")));
        let t = &a["tello"];
        assert_eq!(t["landed"], true, "{r}: {t}");
        assert!(a["perception"]["frames"].as_u64().unwrap() >= 300, "{r}: {}", a["perception"]);
        // Each passed every check on the ground, the landmark in view included.
        let checks: Vec<&str> = t["preflight"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["name"].as_str().unwrap())
            .collect();
        assert_eq!(checks, ["link", "sdk", "battery", "state", "video", "landmark"], "{r}: {t}");
        assert!(t["preflight"].as_array().unwrap().iter().all(|c| c["passed"] == true), "{t}");
        took_off.push(t["took_off_unix_ns"].as_u64().expect("took off"));
    }
    // One word, one takeoff: the team leaves the ground together.
    let spread_s = took_off[0].abs_diff(took_off[1]) as f64 * 1e-9;
    assert!(spread_s < 0.5, "takeoffs {spread_s:.3} s apart");
}

#[test]
fn preflight_refuses_a_low_battery_and_a_dead_camera_and_nobody_takes_off() {
    let _slot = FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
    let f = Flight::prepare_with(&["--battery-of", "r1=15", "--broken-camera", "r2"], &[]);
    let out = f.out();
    let (status, log) = wait(&mut fly(&f.config, &out, &f.truth, &[]), &out);
    assert!(!status.success(), "a flight whose preflight failed is no success: {log}");
    // The operator reads per drone what failed and what to do.
    assert!(log.contains("nobody took off"), "{log}");
    assert!(log.contains("battery  FAILED  15 %") && log.contains("Charge or swap"), "{log}");
    assert!(log.contains("video    FAILED") && log.contains("firewall"), "{log}");
    let preflight = json(&out.join("preflight.json"));
    let failed = |robot: &str| -> Vec<String> {
        let p = preflight.as_array().unwrap().iter().find(|p| p["header"]["robot"] == robot);
        let checks = p.unwrap_or_else(|| panic!("{robot} in {preflight}"))["checks"].as_array();
        checks
            .unwrap()
            .iter()
            .filter(|c| c["passed"] == false)
            .map(|c| c["name"].as_str().unwrap().to_owned())
            .collect()
    };
    assert_eq!(failed("r1"), ["battery"], "{preflight}");
    assert_eq!(failed("r2"), ["video", "landmark"], "{preflight}");
    let coordinator = json(&out.join("coordinator.stats.json"));
    assert_eq!(coordinator["took_off"], false, "{coordinator}");
    assert_eq!(coordinator["ticks"], 0, "{coordinator}");
    // r2 was ready to go as far as its battery went, and stayed down with r1.
    let highest = f.highest();
    assert!(highest < 0.2, "a drone left the ground: {highest} m");
}

#[test]
fn preflight_only_checks_every_drone_and_leaves_them_on_the_ground() {
    let _slot = FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
    let f = Flight::prepare();
    let out = f.out();
    let (status, log) = wait(&mut fly(&f.config, &out, &f.truth, &["--preflight-only"]), &out);
    assert!(status.success(), "every drone ready: {log}");
    assert!(log.contains("every drone is ready"), "{log}");
    assert!(log.contains("landmark ok      found in"), "{log}");
    let preflight = json(&out.join("preflight.json"));
    assert_eq!(preflight.as_array().unwrap().len(), 2, "{preflight}");
    assert!(!out.join("summary.json").exists(), "no flight, no report");
    let highest = f.highest();
    assert!(highest < 0.2, "a drone left the ground: {highest} m");
}

/// Bounded: r2's agent has flown 100 ticks within 60 s.
fn wait_until_r2_flew_100_ticks(out: &Path) {
    let started = Instant::now();
    while std::fs::read_to_string(out.join("agent-r2.csv")).map_or(0, |t| t.lines().count()) < 100 {
        assert!(started.elapsed() < Duration::from_secs(60), "r2 never flew");
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Flies `f` until r2's agent has flown 100 ticks, then sends that agent SIGTERM; returns the
/// flight's end.
fn fly_and_stop_r2(f: &Flight) -> (ExitStatus, String) {
    let out = f.out();
    let mut flight = f.fly();
    wait_until_r2_flew_100_ticks(&out);
    let processes = json(&out.join("processes.json"));
    let pid = processes
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["process"] == "agent-r2")
        .and_then(|p| p["pid"].as_i64())
        .expect("agent-r2's pid");
    // The operator's Ctrl-C reaches one agent only (its terminal, a crash of its host's
    // session): it lands its own drone and leaves, and the coordinator stops the run.
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(pid as i32),
        nix::sys::signal::Signal::SIGTERM,
    )
    .unwrap();
    wait(&mut flight, &out)
}

#[test]
fn an_agent_that_leaves_mid_flight_lands_the_team() {
    let _slot = FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
    let f = Flight::prepare();
    let out = f.out();
    let (status, log) = fly_and_stop_r2(&f);
    assert!(!status.success(), "a flight that lost an agent is no success: {log}");
    let coordinator = json(&out.join("coordinator.stats.json"));
    assert_eq!(coordinator["ended_by"], "agent lost: r2", "{coordinator}");
    let ticks = coordinator["ticks"].as_u64().unwrap();
    assert!(ticks < 1000, "stopped early, at {ticks}");
    for r in ["r1", "r2"] {
        let t = &json(&out.join(format!("agent-{r}.stats.json")))["tello"];
        assert_eq!(t["landed"], true, "{r} landed: {t}");
    }
}

#[test]
fn a_second_ctrl_c_to_the_launcher_cuts_the_motors_of_every_drone() {
    let _slot = FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
    let f = Flight::prepare();
    let out = f.out();
    let mut flight = f.fly();
    wait_until_r2_flew_100_ticks(&out);
    let launcher = nix::unistd::Pid::from_raw(flight.id() as i32);
    let int = || nix::sys::signal::kill(launcher, nix::sys::signal::Signal::SIGINT).unwrap();
    // The first lands the team; the second, while they are coming down, is the emergency.
    int();
    std::thread::sleep(Duration::from_millis(300));
    int();
    let (status, log) = wait(&mut flight, &out);
    assert!(!status.success(), "an interrupted flight is no success: {log}");
    assert!(log.contains("SIGINT again"), "{log}");
    for r in ["r1", "r2"] {
        let t = &json(&out.join(format!("agent-{r}.stats.json")))["tello"];
        let events: Vec<&str> =
            t["events"].as_array().unwrap().iter().map(|e| e.as_str().unwrap()).collect();
        assert!(events.iter().any(|e| e.contains("landing")), "{r}: {events:?}");
        assert!(events.iter().any(|e| e.contains("emergency")), "{r}: {events:?}");
    }
}

#[test]
fn with_fly_on_the_rest_of_the_team_flies_on_when_an_agent_leaves() {
    let _slot = FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
    let f = Flight::prepare_with(
        &[],
        &[("on_agent_lost = \"land_all\"", "on_agent_lost = \"fly_on\"")],
    );
    let out = f.out();
    let (status, log) = fly_and_stop_r2(&f);
    // r2 left early, which the run records; r1 flew the whole run.
    assert!(!status.success(), "a flight that lost an agent is no success: {log}");
    let coordinator = json(&out.join("coordinator.stats.json"));
    assert_eq!(coordinator["ended_by"], "ticks", "{coordinator}");
    assert_eq!(coordinator["lost"], serde_json::json!(["r2"]), "{coordinator}");
    let r1 = std::fs::read_to_string(out.join("agent-r1.csv")).unwrap();
    let mut rows = csv::Reader::from_reader(r1.as_bytes());
    let tick = rows.headers().unwrap().iter().position(|h| h == "tick").expect("a tick column");
    let last = rows.records().map(|r| r.unwrap()[tick].parse::<u64>().unwrap()).max();
    assert!(last.is_some_and(|k| k >= 990), "r1 flew to tick {last:?}");
    for r in ["r1", "r2"] {
        let t = &json(&out.join(format!("agent-{r}.stats.json")))["tello"];
        assert_eq!(t["landed"], true, "{r} landed: {t}");
    }
}

/// The share of `robot`'s ticks in `ticks` on which its estimator took a landmark measurement.
fn seen_share(out: &Path, robot: &str, ticks: std::ops::Range<u64>) -> f64 {
    let text = std::fs::read_to_string(out.join(format!("agent-{robot}.csv"))).unwrap();
    let mut rows = csv::Reader::from_reader(text.as_bytes());
    let headers = rows.headers().unwrap().clone();
    let col = |name: &str| headers.iter().position(|h| h == name).expect(name);
    let (tick, accepted) = (col("tick"), col("accepted"));
    let (mut seen, mut all) = (0u32, 0u32);
    for r in rows.records() {
        let r = r.unwrap();
        if ticks.contains(&r[tick].parse::<u64>().unwrap()) {
            all += 1;
            seen += u32::from(&r[accepted] == "true");
        }
    }
    assert!(all >= 40, "{robot}: {all} ticks in {ticks:?}");
    f64::from(seen) / f64::from(all)
}

#[test]
fn an_image_level_attack_on_the_decoded_video_reaches_the_detector() {
    let _slot = FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
    // Pixel noise at full strength on r2's decoded frames for 3 s (ticks 300..450 at 50 Hz):
    // what the attacker perturbs is what r2's detector sees.
    let attack = "\n[attack]\ntargets = [\"r2\"]\ntarget_class = 81\n[attack.image.noise]\n\
                  eps = 255.0\nkind = \"sign\"\nwindow = { start_tick = 300, end_tick = 450 }\n\
                  \n[tello]\n";
    let f = Flight::prepare_with(&[], &[("\n[tello]\n", attack)]);
    let out = f.out();
    let (status, log) = wait(&mut f.fly(), &out);
    assert!(status.success(), "{log}");
    let attacker = json(&out.join("attacker.stats.json"));
    let attacked = attacker["camera"]["frames"]["attacked"].as_u64().unwrap_or(0);
    assert!(attacked >= 50, "{attacker}");
    let (r2_in, r2_after, r1_in) = (
        seen_share(&out, "r2", 310..450),
        seen_share(&out, "r2", 500..1000),
        seen_share(&out, "r1", 310..450),
    );
    eprintln!(
        "landmark seen: r2 under attack {r2_in:.2}, r2 after {r2_after:.2}, r1 meanwhile {r1_in:.2}"
    );
    assert!(r2_in < 0.2, "r2's detector saw through the noise: {r2_in}");
    assert!(r2_after > 0.7 && r1_in > 0.7, "r2 after {r2_after}, r1 meanwhile {r1_in}");
}

/// The network namespaces there are now.
fn namespaces() -> Vec<String> {
    let out = Command::new("ip").args(["netns", "list"]).output().expect("ip netns list");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
        .collect()
}

#[test]
fn fly_virtual_flies_two_drones_both_at_192_168_10_1_behind_an_interface_each() {
    let _slot = FLIGHT.lock().unwrap_or_else(|e| e.into_inner());
    let before = namespaces();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let log = std::fs::File::create(dir.path().join("fly-virtual.log")).unwrap();
    // Direct mode, as the paper flew: each drone on a network of its own at the same address.
    let mut child = Command::new(root().join("scripts/fly-virtual"))
        .arg("--out")
        .arg(&out)
        .env("ADVSWARM_BIN", env!("CARGO_BIN_EXE_advswarm"))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .expect("spawn scripts/fly-virtual");
    // wait() reads the log beside its path: fly-virtual.log.
    let (status, log) = wait(&mut child, &dir.path().join("fly-virtual"));
    assert!(status.success(), "{log}");
    let s = json(&out.join("summary.json"));
    let pair = &s["formation"]["pairs"]["r2-r1"];
    let rms = pair["truth"]["rms_m"].as_f64().unwrap_or(f64::NAN);
    eprintln!("scripts/fly-virtual: formation RMS on the virtual Tellos' truth: {rms:.4} m");
    assert!(rms.is_finite() && rms <= 0.15, "{pair}");
    // Two drones at one address, each reached through its own interface, each flown as itself.
    for r in ["r1", "r2"] {
        let t = &json(&out.join(format!("agent-{r}.stats.json")))["tello"];
        assert_eq!(t["drone"], "192.168.10.1:8889", "{r}: {t}");
        assert!(t["took_off_unix_ns"].as_u64().is_some(), "{r}: {t}");
        assert!(t["camera_frames"].as_u64().unwrap() >= 200, "{r}: {t}");
    }
    let left: Vec<String> = namespaces().into_iter().filter(|n| !before.contains(n)).collect();
    assert!(left.is_empty(), "fly-virtual left namespaces behind: {left:?}");
}

#[test]
fn fly_refuses_what_it_cannot_fly_and_run_refuses_real_drones() {
    let advswarm = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_advswarm")).args(args).output().unwrap();
        assert!(!out.status.success(), "{args:?}");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let e = advswarm(&["fly", "configs/scenarios/tello-virtual.toml", "--out", out]);
    assert!(e.contains("virtual = true"), "{e}");
    let e = advswarm(&["fly", "configs/paper/exp01.toml", "--out", out]);
    assert!(e.contains("[tello]"), "{e}");
    let e = advswarm(&["run", "configs/flight/two-tellos.toml", "--out", out]);
    assert!(e.contains("advswarm fly"), "{e}");
}
