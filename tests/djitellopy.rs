//! A third-party Tello SDK client flies the virtual Tello: the unmodified `djitellopy` package
//! from PyPI (2.5.0, installed into `.venv` by `scripts/python-env`) runs
//! `tests/djitellopy_client.py` against `advswarm virtual-tello`.
//!
//! The arrangement is the one djitellopy expects of a real drone: the virtual Tello lives in a
//! network namespace of its own at 192.168.10.1 (djitellopy's default host) with the client in
//! another at 192.168.10.2, a veth pair between them. djitellopy binds 0.0.0.0:8889 and
//! 0.0.0.0:8890, and the drone sends its state to the controller's port 8890 from its command
//! socket: in namespaces of their own neither can collide with anything on the machine.
//!
//! Needs root, iproute2 and the `.venv`; without them the test fails and says what is missing.
//! The namespaces are `advdji-drone-<pid>` and `advdji-host-<pid>`, removed on every path (a
//! drop guard), and stale ones whose test process is gone are removed first.

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use serde_json::Value;
use std::io::{BufRead, BufReader, Read};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// One lab at a time in this test binary (cargo runs test binaries one after another).
static SERIAL: Mutex<()> = Mutex::new(());

const PREFIX: &str = "advdji-";
const DRONE_IP: &str = "192.168.10.1";
const HOST_IP: &str = "192.168.10.2";
/// The whole flight takes about 10 s; a debug build on a busy 2-core machine gets plenty more.
const CLIENT_TIMEOUT: Duration = Duration::from_secs(90);
const BATTERY: u32 = 87;
/// Datagrams the client sends besides rc, each answered once: command, battery?, sdk?, sn?,
/// height?, tof?, speed?, time?, attitude?, takeoff, land.
const QUERIES_AND_COMMANDS: u64 = 11;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn venv_python() -> PathBuf {
    root().join(".venv/bin/python")
}

/// Runs `ip ARGS`; the error quotes the command and what it printed.
fn ip(args: &[&str]) -> Result<String, String> {
    let what = format!("ip {}", args.join(" "));
    let out = Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run `{what}`: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "`{what}` failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

fn list_netns() -> Vec<String> {
    ip(&["netns", "list"])
        .unwrap_or_default()
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
        .collect()
}

/// What this test needs, or a message that says what is missing.
fn preflight() -> Result<(), String> {
    // SAFETY: geteuid has no preconditions.
    let euid = unsafe { libc::geteuid() };
    if euid != 0 {
        return Err(format!(
            "network namespaces unavailable: effective uid is {euid}, not 0; run as root with iproute2"
        ));
    }
    ip(&["-V"]).map_err(|e| format!("iproute2's `ip` is needed: {e}"))?;
    let probe = format!("{PREFIX}probe-{}", std::process::id());
    ip(&["netns", "add", &probe])
        .map_err(|e| format!("network namespaces unavailable: {e}; run as root with iproute2"))?;
    ip(&["netns", "delete", &probe]).map_err(|e| format!("cannot delete probe namespace: {e}"))?;
    let py = venv_python();
    let check = Command::new(&py)
        .args(["-c", "import importlib.metadata as m, djitellopy; print(m.version('djitellopy'))"])
        .output();
    match check {
        Ok(out) if out.status.success() => Ok(()),
        Ok(out) => Err(format!(
            "{} cannot import djitellopy (run scripts/python-env): {}",
            py.display(),
            String::from_utf8_lossy(&out.stderr).trim()
        )),
        Err(e) => Err(format!("{} is missing ({e}): run scripts/python-env", py.display())),
    }
}

/// Deletes `advdji-*` namespaces left by a test process that no longer runs.
fn remove_stale() {
    for ns in list_netns() {
        let Some(rest) = ns.strip_prefix(PREFIX) else { continue };
        let Some(pid) = rest.rsplit('-').next().and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        // Alive and still a test binary of this file (comm is cut to 15 characters).
        let owner_alive = std::fs::read_to_string(format!("/proc/{pid}/comm"))
            .is_ok_and(|comm| comm.starts_with("djitellopy"));
        if !owner_alive {
            eprintln!("removing stale namespace {ns}");
            let _ = ip(&["netns", "delete", &ns]);
        }
    }
}

/// The two namespaces and the veth pair between them; deleted on drop (the veth goes with them).
struct Lab {
    drone: String,
    host: String,
}

impl Lab {
    fn create() -> Result<Self, String> {
        let pid = std::process::id();
        let lab =
            Lab { drone: format!("{PREFIX}drone-{pid}"), host: format!("{PREFIX}host-{pid}") };
        // From here on, drop removes whatever part was made.
        for ns in [&lab.drone, &lab.host] {
            ip(&["netns", "add", ns])?;
            ip(&["-n", ns, "link", "set", "lo", "up"])?;
        }
        // The interface names live inside the fresh namespaces: no collision with the machine's.
        ip(&[
            "-n", &lab.drone, "link", "add", "tello0", "type", "veth", "peer", "name", "host0",
            "netns", &lab.host,
        ])?;
        ip(&["-n", &lab.drone, "addr", "add", &format!("{DRONE_IP}/24"), "dev", "tello0"])?;
        ip(&["-n", &lab.host, "addr", "add", &format!("{HOST_IP}/24"), "dev", "host0"])?;
        ip(&["-n", &lab.drone, "link", "set", "tello0", "up"])?;
        ip(&["-n", &lab.host, "link", "set", "host0", "up"])?;
        Ok(lab)
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        for ns in [&self.drone, &self.host] {
            if list_netns().contains(ns)
                && let Err(e) = ip(&["netns", "delete", ns])
            {
                eprintln!("cleanup: {e}");
            }
        }
    }
}

/// A child process killed (and reaped) on drop unless it has exited.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            let _ = self.0.kill();
        }
        let _ = self.0.wait();
    }
}

/// Waits up to `timeout` for the child to exit; kills it if it does not.
fn wait_bounded(child: &mut Child, timeout: Duration, what: &str) -> Result<(), String> {
    let deadline = Instant::now() + timeout;
    loop {
        match child.try_wait() {
            Ok(Some(_)) => return Ok(()),
            Ok(None) if Instant::now() >= deadline => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(format!("{what} did not finish within {timeout:?}; killed"));
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(20)),
            Err(e) => return Err(format!("waiting for {what}: {e}")),
        }
    }
}

/// Reads a pipe to its end on a thread; the text comes back through the handle.
fn drain(pipe: impl Read + Send + 'static) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let mut text = String::new();
        let _ = BufReader::new(pipe).read_to_string(&mut text);
        text
    })
}

fn int(v: &Value, key: &str) -> i64 {
    v[key].as_i64().unwrap_or_else(|| panic!("{key} is not an integer in {v}"))
}

#[test]
fn djitellopy_flies_the_virtual_tello() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    if let Err(why) = preflight() {
        panic!("djitellopy test cannot run: {why}");
    }
    remove_stale();
    let started = Instant::now();
    let lab = Lab::create().unwrap_or_else(|e| panic!("cannot make the namespaces: {e}"));

    // The virtual Tello, in the drone's namespace.
    let battery = BATTERY.to_string();
    let mut tello = Guard(
        Command::new("ip")
            .args(["netns", "exec", &lab.drone, env!("CARGO_BIN_EXE_advswarm"), "virtual-tello"])
            .args(["--drone", &format!("{DRONE_IP}:8889"), "--state-hz", "10", "--calm"])
            .args(["--duration-s", "120", "--battery", &battery])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn advswarm virtual-tello"),
    );
    let tello_err = drain(tello.0.stderr.take().unwrap());
    let (tx, bound) = mpsc::channel();
    let stdout = tello.0.stdout.take().unwrap();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    match bound.recv_timeout(Duration::from_secs(30)) {
        Ok(line) => assert_eq!(line, format!("virtual-tello 0 {DRONE_IP}:8889")),
        Err(_) => {
            drop(tello);
            panic!(
                "virtual-tello printed no address in 30 s; stderr:\n{}",
                tello_err.join().unwrap()
            );
        }
    }

    // djitellopy, in the host's namespace, with its default host 192.168.10.1.
    let mut client = Guard(
        Command::new("ip")
            .args(["netns", "exec", &lab.host])
            .arg(venv_python())
            .arg(root().join("tests/djitellopy_client.py"))
            .env("PYTHONDONTWRITEBYTECODE", "1")
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn the djitellopy client"),
    );
    let client_out = drain(client.0.stdout.take().unwrap());
    let client_err = drain(client.0.stderr.take().unwrap());
    let waited = wait_bounded(&mut client.0, CLIENT_TIMEOUT, "the djitellopy client");
    let client_status = client.0.wait().expect("client status");
    let (out, err) = (client_out.join().unwrap(), client_err.join().unwrap());

    // Stop the virtual Tello: on SIGTERM it prints its stats and exits.
    let _ = kill(Pid::from_raw(tello.0.id() as i32), Signal::SIGTERM);
    let tello_waited = wait_bounded(&mut tello.0, Duration::from_secs(10), "virtual-tello");
    let tello_stderr = tello_err.join().unwrap();
    drop(tello);
    drop(client);
    drop(lab);
    eprintln!("djitellopy client stderr:\n{err}\nvirtual-tello stderr:\n{tello_stderr}");
    eprintln!("djitellopy client stdout:\n{out}");
    eprintln!("test took {:.1} s", started.elapsed().as_secs_f64());
    waited.unwrap();
    tello_waited.unwrap();

    let seen: Value = out
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str(l).ok())
        .unwrap_or_else(|| panic!("no JSON line from the client:\n{out}"));
    assert!(
        client_status.success() && seen["error"].is_null(),
        "djitellopy failed: {}",
        seen["error"]
    );
    assert_eq!(seen["log"].as_array().map(Vec::len), Some(0), "djitellopy warned: {}", seen["log"]);

    // Battery from the state string and from `battery?`.
    assert_eq!(int(&seen, "battery"), i64::from(BATTERY), "{seen}");
    assert_eq!(int(&seen, "query_battery"), i64::from(BATTERY), "{seen}");
    assert_eq!(seen["sdk"], "30");
    // Every field of an SDK 3.0 state string parsed (djitellopy logs any it cannot).
    for key in ["mid", "mpry", "pitch", "vgx", "tof", "h", "bat", "baro", "time", "agz"] {
        assert!(seen["state_keys"].as_array().unwrap().iter().any(|k| k == key), "{key}: {seen}");
    }
    // djitellopy's own parsers of the read commands: height in dm, tof in cm, speed in cm/s,
    // motor time in s, attitude as a dict.
    let hq = int(&seen, "query_height_dm");
    assert!((7..=9).contains(&hq), "height? {hq} dm: {seen}");
    let tof = seen["query_tof_cm"].as_f64().unwrap();
    assert!((70.0..=90.0).contains(&tof), "tof? {tof} cm: {seen}");
    assert_eq!(int(&seen, "query_speed"), 100, "{seen}");
    assert!((1..=20).contains(&int(&seen, "query_flight_time")), "{seen}");
    assert!(seen["query_attitude"]["yaw"].is_number(), "{seen}");
    // Takeoff to about 80 cm, its `ok` once there (the real drone takes some seconds).
    assert_eq!(int(&seen, "height_before_takeoff"), 0, "{seen}");
    let h = int(&seen, "height_after_takeoff");
    assert!((72..=88).contains(&h), "height after takeoff {h} cm: {seen}");
    let takeoff_s = seen["takeoff_s"].as_f64().unwrap();
    assert!((1.5..15.0).contains(&takeoff_s), "takeoff took {takeoff_s} s");
    // rc forward 40 %: forward speed (dm/s), nose down, then braking to a hover after rc 0.
    let vmax = int(&seen, "rc_max_speed_x");
    assert!(vmax >= 3, "max forward speed {vmax} dm/s: {}", seen["rc_speed_x"]);
    assert!(int(&seen, "rc_min_pitch") < 0 || int(&seen, "rc_max_pitch") > 0, "{seen}");
    let after = int(&seen, "speed_x_after_stop");
    assert!(after.abs() <= 2, "still {after} dm/s 1.5 s after rc 0: {seen}");
    let hf = int(&seen, "height_during_flight");
    assert!((70..=90).contains(&hf), "height {hf} cm while hovering: {seen}");
    // Landed: height back to 0, motors ran for the flight.
    let hl = int(&seen, "height_after_land");
    assert!(hl.abs() <= 2, "height after land {hl} cm: {seen}");
    assert!(int(&seen, "flight_time_s") >= 4, "{seen}");
    // About 10 state datagrams a second reached djitellopy.
    let elapsed = seen["elapsed_s"].as_f64().unwrap();
    let states = int(&seen, "states_received");
    assert!(states as f64 >= 7.0 * elapsed, "{states} states in {elapsed} s");

    // The virtual Tello's own account: every datagram understood.
    let stats: Value = tello_stderr
        .lines()
        .find_map(|l| l.strip_prefix("virtual-tello: "))
        .and_then(|j| serde_json::from_str(j).ok())
        .unwrap_or_else(|| panic!("no stats line from virtual-tello:\n{tello_stderr}"));
    assert_eq!(stats["refused"], 0, "{stats}");
    assert_eq!(stats["oversized"], 0, "{stats}");
    assert_eq!(stats["auto_landings"], 0, "{stats}");
    // Every command and query and the rc: each sent once (djitellopy resends a command whose
    // reply does not say ok), each but rc answered once.
    let rc_sent = seen["rc_sent"].as_u64().unwrap();
    assert_eq!(stats["datagrams"].as_u64(), Some(QUERIES_AND_COMMANDS + rc_sent), "{stats}");
    assert_eq!(stats["replies"], QUERIES_AND_COMMANDS, "{stats}");
    assert_eq!(stats["send_errors"], 0, "{stats}");
    assert!(stats["states"].as_u64().unwrap() >= states as u64, "{stats}");
}
