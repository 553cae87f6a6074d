//! Chaos: realtime runs during which the test kills, stops and restarts the run's processes on a
//! schedule read from the logs' ticks, and then checks that the launcher told the truth and
//! cleaned up. What they prove:
//!
//! - the launcher exits non-zero, `run.outcome` names the first process that failed and
//!   `run.failures` lists every process killed, with its signal and the last tick it logged;
//!   a process that was only stopped and continued (SIGSTOP, SIGCONT) is no failure;
//! - after the launcher exits no process of the run is left;
//! - every per-tick log is whole (each row has every column and parses) and a killed process's
//!   log ends where the process died: nothing it had written is lost, nothing comes after;
//! - the survivors fly on as designed: every tick logged to the end, their commands within
//!   the tilt and rc limits, a dead neighbour dropped from their consensus (its token `gone`,
//!   `left` once), a stopped one counted `slow` with a gap of about the stop; the robot whose
//!   agent died hovers on the simulator's command timeout, the one whose attacker died flies on
//!   its missed measurements (`ticks_without_detections`).
//!
//! The second test does the same to a `[netlab]` lab's routers (root only; skipped with a
//! message otherwise): one killed and restarted by the lab on schedule, one killed from outside.
//!
//! Each test is bounded (every wait has a deadline; a run is about 15 s of wall clock) and
//! kills whatever it started on every way out (`Leftovers` guards). They run one at a time (a
//! lock): two realtime runs at once on two cores would measure the machine, not the runs.

mod common;

use common::{
    Leftovers, Run, all_pids, field, kill_pid, ours_alive, pid_of, read_csv, root, spawn_run,
    summary,
};
use nix::sys::signal::Signal;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Child;
use std::sync::Mutex;
use std::time::{Duration, Instant};

static SERIAL: Mutex<()> = Mutex::new(());

/// The experiments' realtime rate: ticks in one second of wall clock.
const RATE: u64 = 50;

/// The longest any one step of a schedule may take (a debug build on two busy cores).
const STEP_TIMEOUT: Duration = Duration::from_secs(60);

/// configs/<path> with textual replacements (each must match exactly once).
fn config_with(path: &str, replacements: &[(&str, &str)]) -> String {
    let mut text = std::fs::read_to_string(root().join("configs").join(path)).unwrap();
    for (from, to) in replacements {
        assert_eq!(text.matches(from).count(), 1, "{from:?} must occur once in {path}");
        text = text.replace(from, to);
    }
    text
}

/// The last tick of a log that is still being written: the `tick` column of its last whole
/// line (a line still being written is not read); `None` before the first row.
fn last_tick(path: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(path).ok()?;
    let whole = &text[..text.rfind('\n')? + 1];
    let mut lines = whole.lines();
    let column = lines.next()?.split(',').position(|h| h == "tick")?;
    lines.next_back()?.split(',').nth(column)?.parse().ok()
}

/// Waits (bounded) until `ready` holds; panics naming `what` if the launcher exits first or
/// the deadline passes.
fn wait_until(child: &mut Child, what: &str, mut ready: impl FnMut() -> bool) {
    let deadline = Instant::now() + STEP_TIMEOUT;
    while !ready() {
        if let Some(status) = child.try_wait().unwrap() {
            panic!("the launcher exited ({status}) while waiting for {what}");
        }
        assert!(Instant::now() < deadline, "no {what} in {STEP_TIMEOUT:?}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The simulator's clock as the logs show it: the last tick of truth.csv.
fn clock(run: &Run) -> u64 {
    last_tick(&run.out().join("truth.csv")).unwrap_or(0)
}

/// Waits until the simulator has logged tick `k`; returns the tick it is at.
fn wait_clock(run: &Run, child: &mut Child, k: u64) -> u64 {
    wait_until(child, &format!("tick {k} in truth.csv"), || clock(run) >= k);
    clock(run)
}

/// The state letter of a process in /proc (R, S, T for stopped, …).
fn proc_state(pid: u32) -> Option<char> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name is in parentheses and may hold spaces: the state follows the last ')'.
    stat[stat.rfind(')')? + 1..].trim_start().chars().next()
}

/// A process the test SIGKILLed, and what the logs said around the signal.
struct Killed {
    process: &'static str,
    log: PathBuf,
    /// The last tick of its own log just before the signal.
    before: u64,
    /// The simulator's clock just before and just after the signal.
    clock_before: u64,
    clock_after: u64,
}

fn sigkill(run: &Run, process: &'static str, log: PathBuf) -> Killed {
    let pid = pid_of(run, process);
    let clock_before = clock(run);
    let before = last_tick(&log).unwrap_or_else(|| panic!("{process} logged no tick"));
    kill_pid(pid, Signal::SIGKILL);
    Killed { process, log, before, clock_before, clock_after: clock(run) }
}

impl Killed {
    /// Its log after the run ends where it died, and returns that tick. Every row it had
    /// written when the signal went out is there (`before`: one `write` per row, nothing held
    /// in the process), and nothing after its death: at most the tick in flight, and no tick
    /// the simulator had not reached (+1: the simulator writes a tick's truth after sending
    /// it). Against the clock, "where it died" is within one second of ticks, not one tick:
    /// in realtime, on two shared cores, a debug-build process is often descheduled for longer
    /// than a tick (20 ms) and catches up after, so how far behind the clock its log is at any
    /// instant measures the machine; what the log lost is what `before` measures, exactly.
    fn assert_log_ends_at_death(&self) -> u64 {
        let last = last_tick(&self.log).expect("rows");
        let p = self.process;
        assert!(last >= self.before, "{p}: rows lost at its death: {last} < {}", self.before);
        assert!(
            last <= (self.before + 1).max(self.clock_after + 1),
            "{p}: logged tick {last} after its death (before {}, clock {})",
            self.before,
            self.clock_after
        );
        assert!(
            last + RATE >= self.clock_before,
            "{p}: log ends at {last}, more than a second before the clock's {} at its death",
            self.clock_before
        );
        last
    }
}

/// Every row of a CSV log whole: as many fields as the header (the csv reader refuses a short
/// or long row), each one a number or a bool, the robot's name in `robot`, empty only in
/// `nullable` columns; the file ends on a row's end. Returns the header and rows.
fn assert_whole(path: &Path, nullable: &[&str]) -> (Vec<String>, Vec<Vec<String>>) {
    let name = path.file_name().unwrap().to_string_lossy().into_owned();
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert!(text.ends_with('\n'), "{name} ends in half a row");
    let mut reader = csv::Reader::from_reader(text.as_bytes());
    let header: Vec<String> = reader.headers().unwrap().iter().map(str::to_owned).collect();
    // The filters below read the tick as the second column, as every per-tick log has it.
    assert_eq!(header.get(1).map(String::as_str), Some("tick"), "{name}: {header:?}");
    let mut rows = Vec::new();
    for (i, record) in reader.records().enumerate() {
        let record = record.unwrap_or_else(|e| panic!("{name}: row {}: {e}", i + 1));
        for (column, value) in header.iter().zip(record.iter()) {
            let ok = match column.as_str() {
                "robot" => value.starts_with('r'),
                // The alarms in force: monitor names, a neighbour's after a colon.
                // The neighbours heard this tick, `name:age` each (none at tick 0).
                "heard" => value.split_whitespace().all(|heard| {
                    heard
                        .rsplit_once(':')
                        .is_some_and(|(r, age)| r.starts_with('r') && age.parse::<u64>().is_ok())
                }),
                "alarms" if !value.is_empty() => value.split(' ').all(|alarm| {
                    let (monitor, about) = alarm.split_once(':').unwrap_or((alarm, "r"));
                    MONITORS.contains(&monitor) && about.starts_with('r')
                }),
                _ if value.is_empty() => nullable.contains(&column.as_str()),
                _ => value == "true" || value == "false" || value.parse::<f64>().is_ok(),
            };
            assert!(ok, "{name}: row {}: {column} = {value:?}", i + 1);
        }
        rows.push(record.iter().map(str::to_owned).collect());
    }
    (header, rows)
}

/// The monitors' names, as the log's `alarms` column writes them (protocol `AlarmMonitor`).
const MONITORS: [&str; 7] =
    ["nis", "misses", "gated", "observability", "sight", "sight_window", "residual"];

/// The agent log's columns that are empty by design (no box, no graph yet; no lie from an
/// honest robot; no alarm in force; the truth is joined in by the launcher, not written by the
/// agent).
const AGENT_NULLABLE: [&str; 12] = [
    "accepted_box",
    "alarms",
    "lie_x",
    "lie_y",
    "nis",
    "topology_tick",
    "true_x",
    "true_y",
    "true_z",
    "true_vx",
    "true_vy",
    "true_vz",
];

/// A process's stats file.
fn stats(out: &Path, process: &str) -> Value {
    let path = out.join(format!("{process}.stats.json"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// A column of rows as numbers.
fn col(header: &[String], rows: &[Vec<String>], name: &str) -> Vec<f64> {
    let i = header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
    rows.iter().map(|r| r[i].parse().unwrap_or(f64::NAN)).collect()
}

/// The ticks of a log, checked to run without a gap from 0 to at least `ticks - 2` (a realtime
/// agent may see the stop before the last tick's detections: the launcher's own tolerance).
fn assert_every_tick(name: &str, ticks: &[f64], expected: u64) {
    for (i, &k) in ticks.iter().enumerate() {
        assert_eq!(k, i as f64, "{name}: tick {i} missing or out of order (found {k})");
    }
    assert!(ticks.len() as u64 + 1 >= expected, "{name}: {} of {expected} ticks", ticks.len());
}

/// No process of the run left once the launcher has exited: the launcher reaps every child
/// before it exits, so this is checked at once, without a grace.
fn assert_none_left(pids: &[u32]) {
    let left: Vec<u32> = pids.iter().copied().filter(|&p| ours_alive(p)).collect();
    assert!(left.is_empty(), "processes outlived the launcher: {left:?}");
}

/// No process panicked (its log would say so: the launcher copies every child's stderr).
fn assert_no_panic(out: &Path) {
    for entry in std::fs::read_dir(out.join("logs")).unwrap() {
        let path = entry.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        assert!(!text.contains("panicked"), "{}:\n{text}", path.display());
    }
}

/// The failure of `process` in `run.failures`.
fn failure<'a>(s: &'a Value, process: &str) -> &'a Value {
    let failures = field(s, "run.failures").as_array().expect("run.failures");
    failures.iter().find(|f| f["process"] == process).unwrap_or_else(|| {
        panic!("{process} not in run.failures: {failures:?}");
    })
}

// ---------------------------------------------------------------------------------------------
// Scenario A: agents and the attacker.

const TICKS: u64 = 600;
/// SIGSTOP agent r1 at this tick of the clock, SIGCONT one second of ticks later.
const STOP_AT: u64 = 100;
/// SIGKILL the attacker (robot r2's detections go through it) at this tick …
const ATTACKER_AT: u64 = 250;
/// … and agent r3 at this one, leaving r1 and r2 five seconds to fly on without it.
const AGENT_AT: u64 = 350;

/// Exp. 8 (robot 2 under misclassification) in realtime on the oracle camera, with a third robot
/// on the complete graph, for 600 ticks (12 s): one robot can die while two fly on.
fn attacked_three_robots() -> String {
    config_with(
        "paper/exp08.toml",
        &[
            (common::DETECTOR, common::ORACLE),
            ("clock = \"lockstep\"", "clock = \"realtime\""),
            ("ticks = 1000", &format!("ticks = {TICKS}")),
            // Blocks about as long as the paper's (K/n = 5 ticks) over the shorter run: 6 ticks.
            ("\nn = 200\n", "\nn = 100\n"),
            (
                "[topology]",
                "[[robots]]\nname = \"r3\"\nposition = [1.3, -3.2, 0.7]\nyaw = 1.5707963267948966\noffset = [0.9, 0.0]\n\n[topology]",
            ),
            ("adjacency = [[0, 1], [1, 0]]", "adjacency = [[0, 1, 1], [1, 0, 1], [1, 1, 0]]"),
        ],
    )
}

#[test]
fn agents_and_the_attacker_killed_and_stopped_on_schedule() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let started = Instant::now();
    let run = Run::new(&attacked_three_robots());
    let mut child = spawn_run(&run);
    let _launcher = Leftovers(vec![child.id()]);
    let out = run.out();
    let agent_log = |r: &str| out.join(format!("agent-{r}.csv"));

    wait_clock(&run, &mut child, 1);
    let pids = all_pids(&run);
    let _children = Leftovers(pids.clone());

    // SIGSTOP agent r1 for one second of the clock. Stopped is not dead: the launcher has no
    // exit to see, the Zenoh session stays within its lease (10 s), so r1's neighbours see a
    // slow link, not a departure, and the simulator hovers its drone once its last command is
    // older than the command timeout (0.5 s).
    let r1 = pid_of(&run, "agent-r1");
    wait_clock(&run, &mut child, STOP_AT);
    kill_pid(r1, Signal::SIGSTOP);
    wait_until(&mut child, "agent r1 stopped", || proc_state(r1) == Some('T'));
    let frozen = last_tick(&agent_log("r1")).expect("r1 logged");
    let stopped_at = clock(&run);
    wait_clock(&run, &mut child, stopped_at + RATE);
    assert_eq!(last_tick(&agent_log("r1")), Some(frozen), "a stopped agent logged a tick");
    kill_pid(r1, Signal::SIGCONT);
    let continued_at = clock(&run);
    // It catches up: what it was sent while stopped waited in its sockets (a second of one
    // robot's inputs fits), and it runs those ticks in order, each on its own stamp, until it is
    // back at the clock — within a second. Nothing is dropped, so its log has every tick (the
    // survivors' checks below): the stop shows in its neighbours' links, not as a gap in its log.
    wait_until(&mut child, "agent r1 back at the clock", || {
        last_tick(&agent_log("r1")).is_some_and(|k| k >= continued_at)
    });
    let caught_up_at = clock(&run);
    assert!(
        caught_up_at <= continued_at + RATE,
        "r1 took from tick {continued_at} to {caught_up_at} to catch up"
    );

    wait_clock(&run, &mut child, ATTACKER_AT);
    let attacker = sigkill(&run, "attacker", out.join("attack-r2.csv"));
    wait_clock(&run, &mut child, AGENT_AT);
    let r3 = sigkill(&run, "agent-r3", agent_log("r3"));

    let finished = run.wait(&mut child);
    assert_none_left(&pids);
    assert!(!finished.status.success(), "a run whose processes were killed is a failure");
    assert_no_panic(&out);

    // The logs: whole, and the killed processes' ending where they died.
    let attacker_last = attacker.assert_log_ends_at_death();
    let r3_last = r3.assert_log_ends_at_death();
    assert_whole(&out.join("attack-r2.csv"), &[]);
    let (h3, rows3) = assert_whole(&agent_log("r3"), &AGENT_NULLABLE);
    assert_every_tick("agent-r3.csv", &col(&h3, &rows3, "tick"), r3_last + 1);
    let (ht, truth) = assert_whole(&out.join("truth.csv"), &[]);

    // The outcome: the attacker failed first (the stop of r1 is no failure), and each killed
    // process is listed with its signal and the last tick of its own log.
    let s = summary(&finished);
    assert_eq!(
        field(&s, "run.outcome").as_str(),
        Some(format!("failed: attacker died of SIGKILL at tick {attacker_last}").as_str()),
        "{}",
        finished.stderr
    );
    let failures = field(&s, "run.failures").as_array().unwrap();
    let names: Vec<&str> = failures.iter().filter_map(|f| f["process"].as_str()).collect();
    assert_eq!(names, ["attacker", "agent-r3"], "{failures:?}");
    for (process, tick) in [("attacker", attacker_last), ("agent-r3", r3_last)] {
        let f = failure(&s, process);
        assert_eq!(f["cause"]["kind"], "signal", "{f}");
        assert_eq!(f["cause"]["signal"], "SIGKILL", "{f}");
        assert_eq!(f["tick"], tick, "{f}");
    }
    // Metrics from what was logged, marked partial: only r3's agent log lacks ticks, from the
    // one after its death.
    assert_eq!(s["partial"], true);
    let missing = s["missing"].as_array().unwrap();
    assert_eq!(missing.len(), 1, "{missing:?}");
    assert_eq!((&missing[0]["robot"], &missing[0]["log"]), (&"r3".into(), &"agent".into()));
    assert_eq!(missing[0]["ranges"][0][0], r3_last + 1, "{missing:?}");

    // The simulator logged every robot's truth for every tick, the dead robot's too.
    let robot = ht.iter().position(|h| h == "robot").unwrap();
    for r in ["r1", "r2", "r3"] {
        let mine: Vec<Vec<String>> = truth.iter().filter(|row| row[robot] == r).cloned().collect();
        let ticks = col(&ht, &mine, "tick");
        assert_every_tick(&format!("truth.csv {r}"), &ticks, TICKS);
        assert_eq!(ticks.len() as u64, TICKS, "truth of {r}");
    }
    // r3 hovers once its last command is older than the command timeout: zero tilt and zero
    // climb, so it holds its height and gains no speed (drag 0: it keeps the speed it had).
    let r3_truth: Vec<Vec<String>> = truth
        .iter()
        .filter(|row| row[robot] == "r3" && row[1].parse::<u64>().unwrap() > r3_last + RATE)
        .cloned()
        .collect();
    let z = col(&ht, &r3_truth, "z");
    assert!(z.iter().all(|z| (z - 0.7).abs() < 0.1), "r3 left its height: {z:?}");
    let speed: Vec<f64> = col(&ht, &r3_truth, "vx")
        .iter()
        .zip(col(&ht, &r3_truth, "vy"))
        .map(|(x, y)| x.hypot(y))
        .collect();
    assert!(speed.last().unwrap() - speed[0] < 0.2, "r3 is still being flown: {speed:?}");

    // The survivors logged every tick to the end and commanded within the limits.
    for r in ["r1", "r2"] {
        let (h, rows) = assert_whole(&agent_log(r), &AGENT_NULLABLE);
        assert_every_tick(&format!("agent-{r}.csv"), &col(&h, &rows, "tick"), TICKS);
        let tilt_limit = 10f64.to_radians() + 1e-9;
        for c in ["tilt_pitch", "tilt_roll"] {
            assert!(col(&h, &rows, c).iter().all(|t| t.abs() <= tilt_limit), "{r}: {c}");
        }
        for c in ["rc_roll", "rc_pitch", "rc_throttle", "rc_yaw"] {
            assert!(col(&h, &rows, c).iter().all(|v| v.abs() <= 100.0), "{r}: {c}");
        }
        // The altitude loop's output limit.
        assert!(col(&h, &rows, "vertical_speed").iter().all(|v| v.abs() <= 0.5), "{r}");
        for c in ["est_x", "est_y", "est_z", "p_norm2"] {
            assert!(col(&h, &rows, c).iter().all(|v| v.is_finite()), "{r}: {c}");
        }
        // From a second after r3's death (its token goes with its connection at once; the
        // margin is for the ticks in flight) each uses the other alone, r3 in the graph but gone.
        let after: Vec<Vec<String>> = rows
            .iter()
            .filter(|row| row[1].parse::<u64>().unwrap() > r3_last + RATE)
            .cloned()
            .collect();
        assert!(after.len() as u64 > 3 * RATE, "{r}: {} ticks after r3's death", after.len());
        assert!(col(&h, &after, "neighbours_used").iter().all(|&n| n == 1.0), "{r}");
        assert!(col(&h, &after, "neighbours_stale").iter().all(|&n| n == 1.0), "{r}");

        let st = stats(&out, &format!("agent-{r}"));
        let links = &st["links"];
        // r3's token went with its process: gone once, counted on every tick since.
        assert_eq!(links["left"]["r3"], 1, "{r}: {links}");
        assert!(links["gone"].as_u64().unwrap() >= after.len() as u64, "{r}: {links}");
        // r1 was only stopped, well within its session's lease: no departure (and no robot
        // counts its own token).
        assert!(links["left"].get("r1").is_none(), "{r}: {links}");
        assert_eq!(st["ticks"], rows.len(), "{r}: {st}");
    }

    // The stop, as r1's neighbour r2 saw it: about a second without its state (longer than the
    // 0.2 s neighbour timeout), counted as slow ticks; and as r1 saw it, the same silence of
    // both neighbours (it heard nothing while stopped).
    let gap = |st: &Value, of: &str| -> f64 {
        st["links"]["gaps"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|g| g["robot"] == of)
            .filter_map(|g| g["duration_s"].as_f64())
            .fold(0.0, f64::max)
    };
    let r2 = stats(&out, "agent-r2");
    let (stop_gap, r1_gap) = (gap(&r2, "r1"), gap(&stats(&out, "agent-r1"), "r2"));
    assert!((0.5..5.0).contains(&stop_gap), "r2's gap of r1: {stop_gap} s: {}", r2["links"]);
    assert!((0.5..5.0).contains(&r1_gap), "r1's gap of r2: {r1_gap} s");
    assert!(r2["links"]["slow"].as_u64().unwrap() > 0, "{}", r2["links"]);

    // r2 after its attacker died: no box reached it (its detections came through the
    // attacker), and it estimated on missed measurements — VIO ticks run without boxes.
    let (h2, rows2) = read_csv(&agent_log("r2"));
    let after_attacker: Vec<Vec<String>> = rows2
        .iter()
        .filter(|row| row[1].parse::<u64>().unwrap() > attacker_last + 5)
        .cloned()
        .collect();
    assert!(col(&h2, &after_attacker, "candidates").iter().all(|&c| c == 0.0));
    let boxless = r2["ticks_without_detections"].as_u64().unwrap();
    assert!(boxless >= after_attacker.len() as u64, "{boxless} of {}", after_attacker.len());
    // A SIGKILLed process writes no stats: the summary goes on without them.
    assert!(!out.join("agent-r3.stats.json").exists() && !out.join("attacker.stats.json").exists());

    eprintln!(
        "chaos A: stop at {stopped_at} (r1 frozen at {frozen}), continued at {continued_at}, \
         caught up at {caught_up_at}; attacker killed at {} (logged {attacker_last}); r3 killed \
         at {} (logged {r3_last}); {:.1} s",
        attacker.clock_before,
        r3.clock_before,
        started.elapsed().as_secs_f64()
    );
}

// ---------------------------------------------------------------------------------------------
// Scenario B: the network lab's routers (root only).

const LAB_TICKS: u64 = 750;
/// The lab kills router site-a (r1's and r2's) 4 s into the run and restarts it 2 s later …
const PLANNED_FAULT: &str = "faults = [{ at_s = 4.0, router = \"site-a\", down_s = 2.0 }]";
/// … and the test SIGKILLs router site-b (r3's and r4's) at this tick (10 s), long after the
/// robots found each other again through the restarted site-a.
const ROUTER_AT: u64 = 500;

/// The site of each robot in the two-site scenario.
fn site(robot: &str) -> &'static str {
    if matches!(robot, "r1" | "r2") { "site-a" } else { "site-b" }
}

/// The two-site scenario (four robots on a ring, two per site) in realtime without its
/// partition, for 15 s, with the planned fault of site-a.
fn two_sites_with_a_router_fault() -> String {
    config_with(
        "scenarios/two-sites-partition-netlab.toml",
        &[
            ("ticks = 1400", &format!("ticks = {LAB_TICKS}")),
            (
                "  { from_s = 8.0, adjacency = [[0,1,0,0],[1,0,0,0],[0,0,0,1],[0,0,1,0]] },\n  { from_s = 20.0, generator = \"ring\" },\n",
                "",
            ),
            ("follow_topology = true", &format!("follow_topology = true\n{PLANNED_FAULT}")),
        ],
    )
}

#[test]
fn a_lab_router_killed_and_restarted_by_the_lab_and_one_killed_from_outside() {
    // SAFETY: geteuid has no preconditions.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped: [netlab] needs root (network namespaces, veths, nftables)");
        return;
    }
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let started = Instant::now();
    let run = Run::new(&two_sites_with_a_router_fault());
    let mut child = spawn_run(&run);
    let _launcher = Leftovers(vec![child.id()]);
    let out = run.out();

    wait_clock(&run, &mut child, 1);
    let mut pids = all_pids(&run);
    let _children = Leftovers(pids.clone());
    // The lab's own fault: site-a killed and started anew. processes.json names the new
    // router once it runs (it named the dead one's pid before the launcher rewrote it then).
    let site_a = pid_of(&run, "router-site-a");
    wait_until(&mut child, "the restarted site-a in processes.json", || {
        pid_of(&run, "router-site-a") != site_a
    });
    let restarted = pid_of(&run, "router-site-a");
    assert!(ours_alive(restarted), "processes.json names a dead site-a: {restarted}");
    pids.push(restarted);
    let _restarted = Leftovers(vec![restarted]);

    wait_clock(&run, &mut child, ROUTER_AT);
    let clock_before = clock(&run);
    kill_pid(pid_of(&run, "router-site-b"), Signal::SIGKILL);
    let clock_after = clock(&run);

    let finished = run.wait(&mut child);
    let s = summary(&finished);
    let lab = field(&s, "run.netlab");
    let lab_pids = lab["processes"].as_array().unwrap().iter().filter_map(|p| p["pid"].as_u64());
    pids.extend(lab_pids.map(|p| p as u32));
    assert_none_left(&pids);
    assert_no_panic(&out);
    // The lab is gone with the run: no namespace of its tag is left.
    let tag = field(lab, "lab.tag").as_str().expect("lab tag").to_owned();
    let netns = std::process::Command::new("ip").args(["netns", "list"]).output().unwrap();
    let netns = String::from_utf8_lossy(&netns.stdout);
    assert!(!netns.contains(&tag), "namespaces of lab {tag} left:\n{netns}");

    // What the launcher does today, and should: a router the lab kills on schedule
    // ([netlab.faults]) is part of the experiment — the network the run was asked to measure —
    // so the lab restarts it and it fails nothing. A router that dies any other way is a fault
    // of the lab itself: the network is no longer the one configured, and results measured on
    // it are not the experiment's. So the run fails naming it, with the clock's tick when the
    // launcher noticed (a router logs no ticks), the robots fly on (realtime), and the lab does
    // not restart it, which would hide the fault from the run's own numbers.
    assert!(!finished.status.success(), "a lab whose router died is a failed run");
    let events = lab["events"].as_array().unwrap();
    let at = |what: &str, router: &str| -> Vec<f64> {
        events
            .iter()
            .filter(|e| e[what] == true && e["router"] == router)
            .filter_map(|e| e["t_s"].as_f64())
            .collect()
    };
    let (killed, restarts) = (at("killed", "site-a"), at("restarted", "site-a"));
    assert!(killed.len() == 1 && (killed[0] - 4.0).abs() < 0.5, "{events:?}");
    assert!(restarts.len() == 1 && (restarts[0] - 6.0).abs() < 0.5, "{events:?}");
    assert!(at("restarted", "site-b").is_empty(), "the lab restarted site-b: {events:?}");
    let failures = field(&s, "run.failures").as_array().unwrap();
    assert_eq!(failures.len(), 1, "only site-b failed: {failures:?}");
    let f = failure(&s, "router-site-b");
    assert_eq!(f["cause"]["signal"], "SIGKILL", "{f}");
    let tick = f["tick"].as_u64().expect("the clock's tick");
    assert!(
        (clock_before..=clock_after + RATE).contains(&tick),
        "noticed at tick {tick}, killed between {clock_before} and {clock_after}"
    );
    assert_eq!(
        field(&s, "run.outcome").as_str(),
        Some(format!("failed: router-site-b died of SIGKILL at tick {tick}").as_str())
    );
    // Every robot flew on through both faults (the world reaches the agents over another
    // link): every tick logged, nothing missing.
    assert_eq!(s["partial"], true, "a failed run's metrics are partial");
    assert!(s["missing"].as_array().is_some_and(Vec::is_empty), "{}", s["missing"]);
    let robots = ["r1", "r2", "r3", "r4"];
    for r in robots {
        let (h, rows) = assert_whole(&out.join(format!("agent-{r}.csv")), &AGENT_NULLABLE);
        assert_every_tick(&format!("agent-{r}.csv"), &col(&h, &rows, "tick"), LAB_TICKS);
        // At the end: the robots behind site-a use each other; those behind the dead site-b
        // no one, both their ring neighbours gone (even each other: their router is).
        let end: Vec<Vec<String>> = rows
            .iter()
            .filter(|row| row[1].parse::<u64>().unwrap() > tick + RATE)
            .cloned()
            .collect();
        assert!(end.len() as u64 > 3 * RATE, "{r}: {} ticks after site-b died", end.len());
        let (used, stale) = if site(r) == "site-a" { (1.0, 1.0) } else { (0.0, 2.0) };
        assert!(col(&h, &end, "neighbours_used").iter().all(|&n| n == used), "{r}");
        assert!(col(&h, &end, "neighbours_stale").iter().all(|&n| n == stale), "{r}");
    }
    assert_whole(&out.join("truth.csv"), &[]);

    // The links, as each robot counted them: every robot cut off by site-a's outage left once
    // and came back once; every one cut off by site-b's death left once more and never came
    // back. Its own token, which its session loses with its router, is not counted.
    for o in robots {
        let links = &field(&s, "run.stats")[format!("agent-{o}")]["links"];
        assert!(links["left"].get(o).is_none() && links["returned"].get(o).is_none(), "{links}");
        for j in robots.iter().filter(|&&j| j != o) {
            let cut_by = |router: &str| u64::from(site(o) == router || site(j) == router);
            let n = |what: &str| links[what][*j].as_u64().unwrap_or(0);
            assert_eq!(n("left"), cut_by("site-a") + cut_by("site-b"), "{o} about {j}: {links}");
            assert_eq!(n("returned"), cut_by("site-a"), "{o} about {j}: {links}");
        }
        // The outage as a gap of about its length in a ring neighbour's states.
        let ring = [("r1", "r2"), ("r2", "r3"), ("r3", "r4"), ("r4", "r1")];
        for (a, b) in ring.iter().filter(|(a, b)| *a == o || *b == o) {
            let j = if *a == o { b } else { a };
            if site(o) == "site-b" && site(j) == "site-b" {
                continue; // site-a's outage did not cut them apart; site-b's never healed
            }
            let longest = links["gaps"]
                .as_array()
                .unwrap()
                .iter()
                .filter(|g| g["robot"] == *j)
                .filter_map(|g| g["duration_s"].as_f64())
                .fold(0.0, f64::max);
            assert!((1.5..10.0).contains(&longest), "{o}'s gap of {j}: {longest} s: {links}");
        }
    }
    eprintln!(
        "chaos B: site-a killed at {:.2} s, restarted at {:.2} s; site-b killed at tick \
         {clock_before}, noticed at {tick}; {:.1} s",
        killed[0],
        restarts[0],
        started.elapsed().as_secs_f64()
    );
}
