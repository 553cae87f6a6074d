//! Helpers for the tests that spawn `advswarm run`: configs, processes, logs, signals.
// Each test binary that includes these helpers uses only some of them.
#![allow(dead_code)]

use advswarm_protocol::{Clock, Detections, Header, RobotId, State, SwarmName, Topology, encode};
use nix::sys::signal::Signal;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};
use tempfile::TempDir;

// Each test binary uses only some of them.
#[allow(unused_imports)]
pub use advswarm_testkit::faults::{CpuHog, TinyTmpfs};
#[allow(unused_imports)]
pub use advswarm_testkit::logs::wait_rows;
#[allow(unused_imports)]
pub use advswarm_testkit::processes::{Leftovers, alive, ours_alive, wait_all_dead};

/// Header and rows of a CSV file (split on commas; our logs have no quoted fields).
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    advswarm_testkit::logs::read_csv(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The pid of one of the run's processes ("sim", "agent-r1", …) from processes.json.
pub fn pid_of(run: &Run, process: &str) -> u32 {
    let dir = advswarm_experiment::rundir::RunDir::new(run.out());
    advswarm_testkit::processes::pid_of(&dir, process, Duration::from_secs(10))
        .unwrap_or_else(|e| panic!("{e:#}"))
}

/// Every pid in the run's processes.json (the launcher's children, the lab's too).
pub fn all_pids(run: &Run) -> Vec<u32> {
    let dir = advswarm_experiment::rundir::RunDir::new(run.out());
    let list = advswarm_testkit::processes::of_run(&dir).unwrap_or_else(|e| panic!("{e:#}"));
    list.iter().map(|p| p.pid).collect()
}

/// Sends `signal` to `pid`.
pub fn kill_pid(pid: u32, signal: Signal) {
    advswarm_testkit::processes::signal(pid, signal).unwrap_or_else(|e| panic!("{e:#}"));
}

/// A free TCP port on loopback.
pub fn free_port() -> u16 {
    advswarm_testkit::free_port().expect("a free port")
}

/// Longest any single run may take in these tests (debug build, busy CI machine).
const RUN_TIMEOUT: Duration = Duration::from_secs(240);

pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The `[perception]` line of the paper configs: the rendered camera and the ONNX detector.
pub const DETECTOR: &str = "source = \"detector\"";
/// The same line with the oracle camera, for the tests about other things (coordination,
/// networks, attacks at the detection level): they run at the oracle's speed.
pub const ORACLE: &str = "source = \"oracle\"";

/// The replacement that opens the bus (`[security] mode = "none"`): for the tests whose own
/// client, credential-less, reads or forges on the run's router, and for peer links.
#[allow(dead_code)]
pub const OPEN_BUS: (&str, &str) = ("mode = \"usrpwd\" ", "mode = \"none\"   ");

/// configs/paper/exp01.toml with textual replacements (each must match exactly once), on the
/// oracle camera.
pub fn exp01_with(replacements: &[(&str, &str)]) -> String {
    let mut all = vec![(DETECTOR, ORACLE)];
    all.extend_from_slice(replacements);
    exp01_detector_with(&all)
}

/// configs/paper/exp01.toml as shipped (rendered frames, the ONNX detector) with textual
/// replacements (each must match exactly once).
pub fn exp01_detector_with(replacements: &[(&str, &str)]) -> String {
    let mut text = std::fs::read_to_string(root().join("configs/paper/exp01.toml")).unwrap();
    for (from, to) in replacements {
        assert_eq!(text.matches(from).count(), 1, "{from:?} must occur once in exp01.toml");
        text = text.replace(from, to);
    }
    text
}

/// Five robots on the reference Laplacian L1 (adjacency A = D − L1) with the offsets
/// x* = [−1, −0.5, 0, 0.5, 1], y* = [1.4, 0.7, 0, 0.7, 1.4], facing the landmark along +y, each
/// started 0.2–0.35 m off its place; no reference sweep, so every drone keeps the landmark in view.
pub fn five_robot_config() -> String {
    let offsets = [(-1.0, 1.4), (-0.5, 0.7), (0.0, 0.0), (0.5, 0.7), (1.0, 1.4)];
    let start = [(0.25, -0.2), (-0.3, 0.1), (0.2, 0.25), (0.0, -0.3), (-0.2, 0.2)];
    let mut robots = String::new();
    for (i, ((x, y), (dx, dy))) in offsets.iter().zip(start).enumerate() {
        robots += &format!(
            "[[robots]]\nname = \"r{}\"\nposition = [{}, {}, 0.7]\nyaw = 1.5707963267948966\noffset = [{x}, {y}]\n\n",
            i + 1,
            x + dx,
            y - 4.5 + dy,
        );
    }
    let start = exp01_with(&[]).find("[[robots]]").unwrap();
    let topo = exp01_with(&[]).find("[topology]").unwrap();
    let text = exp01_with(&[
        ("name = \"exp01\"", "name = \"five-l1\""),
        (
            "adjacency = [[0, 1], [1, 0]]",
            "adjacency = [[0,0,1,1,1],[0,0,1,0,1],[1,1,0,0,1],[1,0,0,0,1],[1,1,1,1,0]]",
        ),
        ("reference = { frequency = 0.1,", "reference = { frequency = 0.0,"),
    ]);
    let base = exp01_with(&[]);
    let old_robots = &base[start..topo];
    text.replace(old_robots, &robots)
}

/// A run's temporary directory with its config.
pub struct Run {
    pub dir: TempDir,
    pub config: PathBuf,
    extra: Vec<String>,
}

/// What a finished run left (it owns the temporary directory when made by [`Run::finish`]).
pub struct Finished {
    pub status: ExitStatus,
    pub stderr: String,
    pub out: PathBuf,
    _dir: Option<TempDir>,
}

impl Run {
    pub fn new(config: &str) -> Self {
        let dir = TempDir::new().unwrap();
        let path = dir.path().join("experiment.toml");
        std::fs::write(&path, config).unwrap();
        Run { dir, config: path, extra: Vec::new() }
    }

    pub fn args(mut self, args: &[&str]) -> Self {
        self.extra.extend(args.iter().map(|s| s.to_string()));
        self
    }

    pub fn out(&self) -> PathBuf {
        self.dir.path().join("out")
    }

    /// Runs to completion.
    pub fn finish(self) -> Finished {
        let mut child = spawn_run(&self);
        let mut finished = self.wait(&mut child);
        finished._dir = Some(self.dir);
        finished
    }

    /// Waits for a spawned run (bounded), killing it on timeout.
    pub fn wait(&self, child: &mut Child) -> Finished {
        let started = Instant::now();
        let status = loop {
            if let Some(status) = child.try_wait().unwrap() {
                break status;
            }
            if started.elapsed() > RUN_TIMEOUT {
                let _ = child.kill();
                panic!("advswarm run did not finish in {RUN_TIMEOUT:?}");
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let stderr =
            std::fs::read_to_string(self.dir.path().join("launcher.log")).unwrap_or_default();
        Finished { status, stderr, out: self.out(), _dir: None }
    }

    pub fn wait_status(&self, mut child: Child) -> Finished {
        self.wait(&mut child)
    }
}

/// `advswarm run CONFIG --out DIR`, stderr to DIR/../launcher.log.
pub fn spawn_run(run: &Run) -> Child {
    let log = std::fs::File::create(run.dir.path().join("launcher.log")).unwrap();
    Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .arg("run")
        .arg(&run.config)
        .arg("--out")
        .arg(run.out())
        .args(&run.extra)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log)
        .spawn()
        .expect("spawn advswarm run")
}

pub trait HasOut {
    fn out_dir(&self) -> PathBuf;
}
impl HasOut for Run {
    fn out_dir(&self) -> PathBuf {
        self.out()
    }
}
impl HasOut for Finished {
    fn out_dir(&self) -> PathBuf {
        self.out.clone()
    }
}

/// The run's summary.json.
pub fn summary(run: &impl HasOut) -> Value {
    let path = run.out_dir().join("summary.json");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// A dotted path into a JSON value.
pub fn field<'a>(v: &'a Value, path: &str) -> &'a Value {
    path.split('.').fold(v, |v, k| &v[k])
}

/// Publishes garbage on every key robot r1's agent reads until the run exits; returns how many
/// messages went out. Undecodable bytes, another schema version, another robot's detections, a
/// state from a robot the config does not know, a state whose header names another robot than
/// its key, old ticks, and topologies that do not fit the experiment.
pub fn spam_garbage(run: &Run, port: u16, child: &mut Child) -> usize {
    let run_id = run_id_of(run);
    let rt =
        tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
    rt.block_on(async {
        let mut cfg = zenoh::Config::default();
        cfg.insert_json5("mode", "\"client\"").unwrap();
        cfg.insert_json5("scouting/multicast/enabled", "false").unwrap();
        cfg.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]")).unwrap();
        // The launcher's router may take a moment to listen.
        let started = Instant::now();
        let session = loop {
            match zenoh::open(cfg.clone()).await {
                Ok(s) => break s,
                Err(_) if started.elapsed() < Duration::from_secs(30) => {
                    tokio::time::sleep(Duration::from_millis(50)).await
                }
                Err(e) => panic!("cannot reach the run's router: {e}"),
            }
        };
        let swarm = SwarmName::new("paper").unwrap();
        let id = |s: &str| RobotId::new(s).unwrap();
        // This run's nonce and each tick's own stamp (exp01: T_s = 35 ms), so that every message
        // below reaches the check it is meant for; the last two fail exactly those.
        let header = |robot: &str, tick: u64| {
            Header::new(swarm.clone(), id(robot), tick, tick * 35_000_000).in_run(run_id)
        };
        let dets = |h: Header| Detections {
            header: h,
            image_width: 640,
            image_height: 480,
            boxes: vec![],
        };
        let mut wrong_schema = dets(header("r1", 1));
        wrong_schema.header.schema = 99;
        let state = |h: Header| State {
            header: h,
            position: [9.0, 9.0, 9.0],
            velocity: [0.0; 3],
            covariance: advswarm_protocol::Covariance6::ZERO,
            position_measured: true,
            obs_ratio: 1.0,
            localized: None,
            accuses: Vec::new(),
        };
        let topology = |robots: &[&str], a: Vec<f64>| {
            let ids = robots.iter().map(|r| id(r)).collect();
            Topology::new(header("r1", 30), ids, a).unwrap()
        };
        let clock = Clock {
            header: header("r1", 0),
            tick: 0,
            t_s: 0.0,
            dt_s: 0.035,
            mode: advswarm_protocol::ClockMode::Lockstep,
            stop: false,
            topology_tick: None,
        };
        let mut messages: Vec<(&str, Vec<u8>)> = vec![
            ("advswarm/paper/r1/detections", b"\xff\x00 not cbor".to_vec()),
            ("advswarm/paper/r1/detections", encode(&wrong_schema)),
            ("advswarm/paper/r1/detections", encode(&dets(header("r2", 1)))),
            ("advswarm/paper/r1/vio", b"\x00garbage".to_vec()),
            ("advswarm/paper/r2/state", encode(&state(header("zz", 1)))),
            ("advswarm/paper/r2/state", encode(&state(header("r1", 1)))),
            ("advswarm/paper/r2/state", b"\xa1\x61".to_vec()),
            ("advswarm/paper/clock", encode(&clock)[..7].to_vec()),
            // Graphs that do not fit the experiment: undecodable, robots it does not have, a
            // negative weight (all at a far tick, so that none could be the graph in force).
            ("advswarm/paper/topology", b"\xbf\x01 torn".to_vec()),
            ("advswarm/paper/topology", encode(&topology(&["r1", "zz"], vec![0.0, 1.0, 1.0, 0.0]))),
            (
                "advswarm/paper/topology",
                encode(&topology(&["r1", "r2"], vec![0.0, -1.0, 1.0, 0.0])),
            ),
            // r2's raw detections: the attacker's input when r2 is attacked, else r2's agent's.
            ("advswarm/paper/r2/detections", b"\x81\x82 torn".to_vec()),
            ("advswarm/paper/r2/detections", encode(&dets(header("r1", 1)))),
            // Another run's frame, and one whose stamp is not its tick's.
            ("advswarm/paper/r1/detections", encode(&dets(header("r1", 2).in_run(run_id ^ 2)))),
            (
                "advswarm/paper/r1/detections",
                encode(&dets(Header { stamp_ns: 7, ..header("r1", 2) })),
            ),
        ];
        let mut sent = 0;
        let mut rounds = 0u64;
        while child.try_wait().unwrap().is_none() && rounds < 20_000 {
            rounds += 1;
            // Old ticks once the run is under way (tick 1 of r1 and r2 is long past by round 100).
            if rounds == 100 {
                messages.push(("advswarm/paper/r1/detections", encode(&dets(header("r1", 1)))));
                messages.push(("advswarm/paper/r2/state", encode(&state(header("r2", 0)))));
            }
            for (key, bytes) in &messages {
                if session.put(*key, bytes.clone()).await.is_ok() {
                    sent += 1;
                }
            }
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
        let _ = session.close().await;
        sent
    })
}

/// The run's nonce from its `run.json`, which the launcher writes before any process starts
/// (waited for, bounded).
pub fn run_id_of(run: &Run) -> u64 {
    let path = run.out().join("run.json");
    let started = Instant::now();
    loop {
        if let Ok(text) = std::fs::read_to_string(&path)
            && let Ok(v) = serde_json::from_str::<Value>(&text)
            && let Some(id) = v["run_id"].as_u64()
        {
            return id;
        }
        assert!(started.elapsed() < Duration::from_secs(60), "no {} after 60 s", path.display());
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Asserts that a run's log.csv is, value for value, tests/fixtures/behaviour/`name`.log.csv.gz
/// (the recorded run on an open bus), the measured `iter_us` aside. Columns added since the
/// recording are not compared (tests/behaviour.rs says why); a recorded column that is gone fails.
pub fn assert_log_is_fixture(log: &Path, name: &str) {
    use std::io::Read;
    let mut recorded = String::new();
    let path = root().join(format!("tests/fixtures/behaviour/{name}.log.csv.gz"));
    let gz = std::fs::File::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    flate2::read::GzDecoder::new(gz).read_to_string(&mut recorded).unwrap();
    let mut r = csv::Reader::from_reader(recorded.as_bytes());
    let header_old: Vec<String> = r.headers().unwrap().iter().map(str::to_owned).collect();
    let old: Vec<Vec<String>> =
        r.records().map(|x| x.unwrap().iter().map(str::to_owned).collect()).collect();
    let (header_new, new) = read_csv(log);
    let now_at: Vec<usize> = header_old
        .iter()
        .map(|h| {
            let gone = || panic!("{}: recorded column {h} is gone", log.display());
            header_new.iter().position(|n| n == h).unwrap_or_else(gone)
        })
        .collect();
    assert_eq!(old.len(), new.len(), "{} rows against the fixture's", log.display());
    for (row, (a, b)) in old.iter().zip(&new).enumerate() {
        for (c, column) in header_old.iter().enumerate().filter(|(_, h)| *h != "iter_us") {
            assert_eq!(a[c], b[now_at[c]], "row {row}, column {column}");
        }
    }
}

/// Every file of `dir`, each after a `--- PATH` line: the processes' logs of a run started by
/// hand, for a failed assertion's message.
pub fn logs_in(dir: &Path) -> String {
    let mut text = String::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let body = std::fs::read_to_string(e.path()).unwrap_or_default();
        text += &format!("--- {}\n{body}", e.path().display());
    }
    text
}
