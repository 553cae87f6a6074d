//! Multi-host runs in network namespaces: `advswarm run` with a `[netlab]` section puts each
//! robot's agent in its own namespace and the lab's Zenoh routers in theirs. These tests need
//! root and `ip netns`; without them they fail with the launcher's "network namespaces
//! unavailable" message rather than pass.
//!
//! They run one at a time (a lock): the realtime ones measure formation error on the wall clock,
//! and two of them at once on two cores would measure the machine instead.

mod common;

use common::*;
use serde_json::Value;
use std::sync::Mutex;

static SERIAL: Mutex<()> = Mutex::new(());

/// A scenario of configs/scenarios with textual replacements (each must match exactly once).
fn scenario_with(name: &str, replacements: &[(&str, &str)]) -> String {
    let mut text = std::fs::read_to_string(root().join("configs/scenarios").join(name)).unwrap();
    for (from, to) in replacements {
        assert_eq!(text.matches(from).count(), 1, "{from:?} must occur once in {name}");
        text = text.replace(from, to);
    }
    // These labs have two routers, which usrpwd cannot carry: an open bus where the scenario
    // is on the authenticated default.
    text.replace(OPEN_BUS.0, OPEN_BUS.1)
}

/// The two-site scenario without its partition (a steady ring) for 15 s, with more edits.
fn steady_two_sites(more: &[(&str, &str)]) -> String {
    let mut edits = vec![
        ("ticks = 1400", "ticks = 750"),
        (
            "  { from_s = 8.0, adjacency = [[0,1,0,0],[1,0,0,0],[0,0,0,1],[0,0,1,0]] },\n  { from_s = 20.0, generator = \"ring\" },\n",
            "",
        ),
    ];
    edits.extend_from_slice(more);
    scenario_with("two-sites-partition-netlab.toml", &edits)
}

/// A run's summary without what differs between equal runs (the run's own statistics, the
/// config's text, measured iteration times).
fn comparable_summary(run: &Finished) -> Value {
    let mut s = summary(run);
    let o = s.as_object_mut().unwrap();
    o.remove("run");
    o.remove("config");
    o.remove("bus");
    for r in o["per_robot"].as_array_mut().unwrap() {
        r.as_object_mut().unwrap().remove("iteration_us");
    }
    s
}

fn run_ok(config: &str) -> Finished {
    let run = Run::new(config).finish();
    assert!(run.status.success(), "{}", run.stderr);
    run
}

fn num(v: &Value, path: &str) -> f64 {
    field(v, path).as_f64().unwrap_or_else(|| panic!("{path} is not a number: {}", field(v, path)))
}

/// No namespace of the run's lab is left (the tag is in the summary's lab description).
fn assert_lab_removed(s: &Value) {
    assert!(field(s, "run.netlab.teardown_error").is_null(), "{}", field(s, "run.netlab"));
    let tag = field(s, "run.netlab.lab.tag").as_str().expect("lab tag").to_owned();
    let list = std::process::Command::new("ip").args(["netns", "list"]).output().unwrap();
    let list = String::from_utf8_lossy(&list.stdout);
    assert!(!list.contains(&tag), "namespaces of lab {tag} left behind:\n{list}");
}

/// The agents' link statistics of one robot.
fn links<'a>(s: &'a Value, robot: &str) -> &'a Value {
    &s["run"]["stats"][format!("agent-{robot}")]["links"]
}

const THREE_ROBOTS: &str = "[[robots]]\nname = \"r3\"\nposition = [1.3, -3.2, 0.7]\nyaw = 1.5707963267948966\noffset = [0.9, 0.0]\n\n[topology]";

/// Three robots, complete graph, then a path from 10 s: exp01 with one more robot.
fn three_robot_lockstep() -> String {
    exp01_with(&[
        // Two lab routers: an open bus, or tls (usrpwd cannot carry them).
        OPEN_BUS,
        ("ticks = 1000", "ticks = 500"),
        ("[topology]", THREE_ROBOTS),
        (
            "adjacency = [[0, 1], [1, 0]]",
            "adjacency = [[0, 1, 1], [1, 0, 1], [1, 1, 0]]\nschedule = [{ from_s = 10.0, generator = \"path\" }]",
        ),
    ])
}

const THREE_HOSTS: &str = r#"
[netlab]
routers = [{ name = "site-a" }, { name = "site-b", links = ["site-a"] }]
hosts = [{ name = "r1", router = "site-a" }, { name = "r2", router = "site-a" }, { name = "r3", router = "site-b" }]
"#;

#[test]
fn three_robot_lockstep_across_hosts_gives_the_one_host_summary() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let one = run_ok(&three_robot_lockstep());
    let lab = run_ok(&(three_robot_lockstep() + THREE_HOSTS));
    assert_eq!(comparable_summary(&one), comparable_summary(&lab));
    // And it really crossed hosts: three agent namespaces, two routers, the site link.
    let s = summary(&lab);
    assert_eq!(
        field(&s, "run.netlab.lab.hosts").as_array().map(Vec::len),
        Some(3),
        "{}",
        field(&s, "run.netlab.lab")
    );
    assert_eq!(field(&s, "run.netlab.lab.routers").as_array().map(Vec::len), Some(2));
    assert_eq!(
        field(&s, "topology.segments")[1]["from_tick"].as_f64(),
        Some((10.0f64 / 0.035).round())
    );
    assert_lab_removed(&s);
}

/// The same three robots across hosts on a TLS bus: every lab router takes the run's
/// credentials and enforces its rules, the agents reach the world over the Unix socket by
/// password and each other over TLS through the routers, and the summary is the open one-host
/// run's.
#[test]
fn a_secure_lab_run_gives_the_open_one_host_summary() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let one = run_ok(&three_robot_lockstep());
    let tls = three_robot_lockstep().replace(OPEN_BUS.1, "mode = \"tls\"    ");
    let lab = run_ok(&(tls + THREE_HOSTS));
    assert_eq!(comparable_summary(&one), comparable_summary(&lab));
    // The lab's routers ran with the rules, over TLS.
    let log = std::fs::read_to_string(lab.out.join("logs/router-site-b.log")).unwrap();
    assert!(log.contains("tls with the access-control rules of"), "{log}");
    assert!(lab.out.join("credentials/access-control.json5").is_file());
    assert_lab_removed(&summary(&lab));
}

/// What a test client puts on keys that are not its role's; no process of a run sends it.
const FORGED: &[u8] = b"forged by a test client";
/// What it puts on a key its role may use: the control that the path works.
const ALLOWED: &[u8] = b"a test client on its own key";

/// The refusals of tests/security.rs across namespace hosts: during a tls lab run, a
/// client in r3's namespace — r3's own host — tries r3's certificate on r1's and r2's states, and
/// a client without credentials tries to join r3's router; an observer beside them hears r1's
/// states across the routers, r3's own put, and nothing forged.
#[test]
fn a_compromised_robot_in_its_namespace_cannot_speak_for_another() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let config = three_robot_lockstep()
        .replace("ticks = 500", "ticks = 3000")
        .replace(OPEN_BUS.1, "mode = \"tls\"    ")
        + THREE_HOSTS;
    let run = Run::new(&config);
    let mut child = spawn_run(&run);
    // agent-r3 running in its namespace: where it is, and the router it reaches the others by.
    let started = std::time::Instant::now();
    let pid = loop {
        let listed = std::fs::read_to_string(run.out().join("processes.json")).unwrap_or_default();
        if listed.contains("agent-r3") {
            break pid_of(&run, "agent-r3");
        }
        assert!(started.elapsed() < std::time::Duration::from_secs(60), "no agent-r3");
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    let ns = std::process::Command::new("ip")
        .args(["netns", "identify", &pid.to_string()])
        .output()
        .unwrap();
    let ns = String::from_utf8_lossy(&ns.stdout).trim().to_owned();
    assert!(ns.ends_with("-r3"), "agent-r3 runs in namespace {ns:?}");
    let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap();
    let args: Vec<String> =
        cmdline.split(|&b| b == 0).map(|a| String::from_utf8_lossy(a).into_owned()).collect();
    let at = args.iter().position(|a| a == "--comm-connect").expect("the agent's router");
    let endpoint = args[at + 1].replace("tcp/", "tls/");
    let creds = run.out().join("credentials");
    let helper = std::process::Command::new("ip")
        .args(["netns", "exec", &ns])
        .arg(std::env::current_exe().unwrap())
        .args(["--exact", "client_in_a_lab_namespace", "--ignored", "--nocapture"])
        .env("ADVSWARM_LAB_CLIENT", format!("{endpoint} {}", creds.display()))
        .env("ZENOH_RUNTIME", "(app: (worker_threads: 1), acc: (handover: app), tx: (handover: app), rx: (handover: app), net: (handover: app))")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&helper.stdout);
    let done = run.wait(&mut child);
    assert!(done.status.success(), "{}", done.stderr);
    let result: Value = stdout
        .lines()
        .find_map(|l| l.strip_prefix("RESULT "))
        .and_then(|l| serde_json::from_str(l).ok())
        .unwrap_or_else(|| {
            panic!("the client said: {stdout}\n{}", String::from_utf8_lossy(&helper.stderr))
        });
    assert_eq!(result["outsider_refused"], true, "{result}");
    assert_eq!(result["forged_heard"], 0, "{result}");
    assert!(result["allowed_heard"].as_u64().unwrap() > 0, "{result}");
    assert!(result["r1_states_heard"].as_u64().unwrap() > 50, "{result}");
    assert!(result["puts"].as_u64().unwrap() > 50, "{result}");
    assert_lab_removed(&summary(&done));
}

/// The client of the test above, run by it inside r3's namespace (`ip netns exec`); it does
/// nothing without `ADVSWARM_LAB_CLIENT` = "ENDPOINT CREDENTIALS-DIR".
#[test]
#[ignore = "a helper process of a_compromised_robot_in_its_namespace_cannot_speak_for_another"]
fn client_in_a_lab_namespace() {
    use std::sync::Arc;
    use std::sync::atomic::{AtomicU64, Ordering};
    use std::time::{Duration, Instant};
    let Ok(arg) = std::env::var("ADVSWARM_LAB_CLIENT") else { return };
    let (endpoint, creds) = arg.split_once(' ').unwrap();
    let config = |role: Option<&str>| {
        let mut c = match role {
            Some(r) => zenoh::Config::from_file(format!("{creds}/{r}/zenoh-tls.json5")).unwrap(),
            None => {
                let mut c = zenoh::Config::default();
                c.insert_json5("mode", "\"client\"").unwrap();
                c.insert_json5("scouting/multicast/enabled", "false").unwrap();
                c
            }
        };
        c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]")).unwrap();
        c.insert_json5("connect/timeout_ms", "3000").unwrap();
        c
    };
    let rt =
        tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
    rt.block_on(async {
        let outsider_refused = zenoh::open(config(None)).await.is_err();
        let observer = zenoh::open(config(Some("observer"))).await.unwrap();
        let (forged, allowed, real) =
            (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
        let (f, a, r) = (forged.clone(), allowed.clone(), real.clone());
        let _sub = observer
            .declare_subscriber("advswarm/paper/**")
            .callback(move |s| {
                let bytes = s.payload().to_bytes();
                if &bytes[..] == FORGED {
                    f.fetch_add(1, Ordering::Relaxed);
                } else if &bytes[..] == ALLOWED {
                    a.fetch_add(1, Ordering::Relaxed);
                } else if s.key_expr().as_str() == "advswarm/paper/r1/state" {
                    r.fetch_add(1, Ordering::Relaxed);
                }
            })
            .await
            .unwrap();
        let impostor = zenoh::open(config(Some("agent-r3"))).await.unwrap();
        let mut puts = 0u64;
        let started = Instant::now();
        while started.elapsed() < Duration::from_secs(4) {
            for key in
                ["advswarm/paper/r1/state", "advswarm/paper/r2/state", "advswarm/paper/topology"]
            {
                impostor.put(key, FORGED).await.unwrap();
            }
            impostor.put("advswarm/paper/r3/telemetry", ALLOWED).await.unwrap();
            puts += 4;
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        tokio::time::sleep(Duration::from_millis(300)).await;
        let result = serde_json::json!({
            "outsider_refused": outsider_refused,
            "forged_heard": forged.load(Ordering::Relaxed),
            "allowed_heard": allowed.load(Ordering::Relaxed),
            "r1_states_heard": real.load(Ordering::Relaxed),
            "puts": puts,
        });
        println!("RESULT {result}");
        let _ = impostor.close().await;
        let _ = observer.close().await;
    });
}

#[test]
fn a_launcher_killed_outright_takes_the_labs_processes_with_it() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let config = three_robot_lockstep().replace("ticks = 500", "ticks = 1000000") + THREE_HOSTS;
    let run = Run::new(&config);
    let mut child = spawn_run(&run);
    let _launcher = Leftovers(vec![child.id()]);
    let r3_log = run.out().join("agent-r3.csv");
    assert!(wait_rows(&r3_log, 50, std::time::Duration::from_secs(60)), "r3 never logged");
    // Agents in their namespaces (`ip netns exec`), the lab's routers, the simulator.
    let pids = all_pids(&run);
    let _children = Leftovers(pids.clone());
    assert!(pids.len() >= 6, "{pids:?}");
    kill_pid(child.id(), nix::sys::signal::Signal::SIGKILL);
    let _ = child.wait();
    let orphans = wait_all_dead(&pids, std::time::Duration::from_secs(5));
    // The namespaces outlive it (nobody ran the teardown): the next lab, or this, removes them.
    let cleanup = std::process::Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .args(["netlab", "cleanup"])
        .output()
        .unwrap();
    assert!(orphans.is_empty(), "lab processes outlived a SIGKILLed launcher: {orphans:?}");
    assert!(cleanup.status.success(), "{}", String::from_utf8_lossy(&cleanup.stderr));
}

#[test]
fn five_robots_in_realtime_follow_a_switching_schedule_across_hosts() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let config = scenario_with(
        "five-drone-switching.toml",
        &[("ticks = 1200", "ticks = 1000"), ("clock = \"lockstep\"", "clock = \"realtime\"")],
    ) + r#"
[netlab]
routers = [{ name = "site-a" }, { name = "site-b", links = ["site-a"] }]
hosts = [
  { name = "r1", router = "site-a" }, { name = "r2", router = "site-a" }, { name = "r3", router = "site-a" },
  { name = "r4", router = "site-b" }, { name = "r5", router = "site-b" },
]
"#;
    let run = run_ok(&config);
    let s = summary(&run);
    // 20 s at 50 Hz: L1, the ring from 8 s, the star from 16 s.
    let segments = field(&s, "topology.segments").as_array().unwrap();
    assert_eq!(segments.len(), 5);
    for robot in field(&s, "topology.per_robot").as_array().unwrap() {
        // Each agent switched within a few ticks of the simulator publishing the new graph.
        let lag = robot["max_switch_lag_ticks"].as_u64().expect("switches seen");
        assert!(lag <= 5, "{robot}");
        // Every tick it ran used the graph in force, but for a switch's first ticks. (How many
        // ticks ran depends on the machine's load in realtime: at least half, or this test
        // measures nothing.)
        let on = robot["on_schedule"].as_u64().unwrap();
        let off =
            robot["off_schedule"].as_u64().unwrap() + robot["without_graph"].as_u64().unwrap();
        assert!(on >= 500 && off <= 10, "{robot}");
    }
    // Agreement before each switch (truth, inside the one component).
    for seg in &segments[..3] {
        let end = seg["component_consensus_end_m"].as_f64().expect("consensus");
        assert!(end < 0.1, "{seg}");
    }
    assert_lab_removed(&s);
}

#[test]
fn a_partition_splits_the_team_into_two_agreeing_halves_and_heals() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let run = run_ok(&scenario_with("two-sites-partition-netlab.toml", &[]));
    let s = summary(&run);
    // The real link between the sites went down with the split and came back with the heal.
    let events = field(&s, "run.netlab.events").as_array().unwrap();
    let link: Vec<(f64, bool)> = events
        .iter()
        .filter(|e| e["link"].is_string())
        .map(|e| (e["t_s"].as_f64().unwrap(), e["up"].as_bool().unwrap()))
        .collect();
    assert_eq!(link.len(), 2, "{events:?}");
    assert!(!link[0].1 && (link[0].0 - 8.0).abs() < 0.5, "{link:?}");
    assert!(link[1].1 && (link[1].0 - 20.0).abs() < 0.5, "{link:?}");
    let seg = field(&s, "topology.segments").as_array().unwrap();
    assert_eq!(seg[1]["components"], 2);
    // Inside each half, agreement during the split; the whole team after the heal.
    assert!(seg[1]["component_consensus_end_m"].as_f64().unwrap() < 0.08, "{}", seg[1]);
    assert!(seg[2]["component_consensus_end_m"].as_f64().unwrap() < 0.08, "{}", seg[2]);
    // The other site's tokens went with the link and came back; the silence is reported.
    for (robot, across) in [("r1", "r4"), ("r3", "r2")] {
        let l = links(&s, robot);
        assert_eq!(l["left"][across], 1, "{robot}: {l}");
        assert_eq!(l["returned"][across], 1, "{robot}: {l}");
        let gap = l["gaps"].as_array().unwrap().iter().find(|g| g["robot"] == across).expect("gap");
        assert!(gap["duration_s"].as_f64().unwrap() > 10.0, "{gap}");
        // The routers re-dial each other within their 1 s retry once the link is up (Zenoh's
        // default backoff to 4 s made it 4.1 s).
        let heard_again = gap["resumed_at_s"].as_f64().unwrap() - link[1].0;
        assert!(
            (0.0..2.0).contains(&heard_again),
            "{robot} heard {across} again {heard_again} s after the heal"
        );
    }
    // At the end both ring neighbours are used again.
    let (header, rows) = read_csv(&run.out.join("log.csv"));
    let used = header.iter().position(|h| h == "neighbours_used").unwrap();
    let robot = header.iter().position(|h| h == "robot").unwrap();
    let last_r1 = rows.iter().rev().find(|r| r[robot] == "r1").unwrap();
    assert_eq!(last_r1[used], "2");
    assert_lab_removed(&s);
}

#[test]
fn agents_reconnect_after_a_router_restart_and_the_gap_is_reported() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    // The restart from the run's fault plan (the same as a `[[netlab.faults]]` entry).
    let config = steady_two_sites(&[])
        + "\n[[faults]]\nkind = \"restart_router\"\nrouter = \"site-a\"\nfrom_s = 5.0\nfor_s = 2.0\n";
    let run = run_ok(&config);
    let s = summary(&run);
    let events = field(&s, "run.netlab.events").as_array().unwrap();
    assert!(events.iter().any(|e| e["killed"] == true), "{events:?}");
    assert!(events.iter().any(|e| e["restarted"] == true), "{events:?}");
    for robot in ["r1", "r2", "r3", "r4"] {
        // Flying on through the outage: every tick logged.
        let r = field(&s, "per_robot")
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["name"] == robot)
            .unwrap()
            .clone();
        assert!(r["ticks_logged"].as_u64().unwrap() >= 745, "{r}");
        // The outage shows as a gap of about the down time in the neighbours' states.
        let gaps = links(&s, robot)["gaps"].as_array().cloned().unwrap_or_default();
        let longest = gaps.iter().filter_map(|g| g["duration_s"].as_f64()).fold(0.0, f64::max);
        assert!(longest > 1.5, "{robot}: {gaps:?}");
    }
    // Reconnected: at the end every agent uses both neighbours again.
    let (header, rows) = read_csv(&run.out.join("log.csv"));
    let [used, robot, tick] =
        ["neighbours_used", "robot", "tick"].map(|c| header.iter().position(|h| h == c).unwrap());
    for name in ["r1", "r2", "r3", "r4"] {
        let last: Vec<&Vec<String>> = rows
            .iter()
            .filter(|r| r[robot] == name && r[tick].parse::<u64>().unwrap() > 700)
            .collect();
        assert!(
            last.iter().all(|r| r[used] == "2"),
            "{name} after the restart: {:?}",
            last.iter().map(|r| &r[used]).collect::<Vec<_>>()
        );
    }
    let md = std::fs::read_to_string(run.out.join("report.md")).unwrap();
    assert!(md.contains("Gaps > timeout"), "the report shows the gaps");
    assert_lab_removed(&s);
}

#[test]
fn ten_percent_loss_and_twenty_ms_delay_on_every_link_keep_the_formation_bounded() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let config = steady_two_sites(&[
        ("loss_percent = 0.0", "loss_percent = 10.0"),
        ("delay_ms = 0.0", "delay_ms = 20.0"),
    ]);
    let run = run_ok(&config);
    let s = summary(&run);
    // The delay is real: a state crosses at least two proxied hops (host → router → host).
    for robot in ["r1", "r2", "r3", "r4"] {
        let p50 = num(&s, &format!("run.stats.agent-{robot}.neighbour_latency_us.p50"));
        assert!(p50 > 40_000.0, "{robot}: p50 {p50} µs");
    }
    // Bounded and reported: the team's truth consensus RMS over t ≥ 10 s.
    let rms = num(&s, "formation.consensus.truth.rms_m");
    assert!(rms < 0.15, "consensus RMS {rms}");
    let md = std::fs::read_to_string(run.out.join("report.md")).unwrap();
    assert!(md.contains("Communication graph"));
    assert_lab_removed(&s);
}

/// One SIGINT to a launcher with a lab: within 5 s every process of the run has ended, the
/// lab's namespaces are gone (the teardown ran), and the run is reported interrupted.
#[test]
fn one_sigint_stops_a_run_in_the_lab_within_5_s_and_tears_the_lab_down() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let config = three_robot_lockstep().replace("ticks = 500", "ticks = 1000000") + THREE_HOSTS;
    let run = Run::new(&config);
    let mut child = spawn_run(&run);
    let _launcher = Leftovers(vec![child.id()]);
    let r3_log = run.out().join("agent-r3.csv");
    assert!(wait_rows(&r3_log, 50, std::time::Duration::from_secs(60)), "r3 never logged");
    let pids = all_pids(&run);
    let _children = Leftovers(pids.clone());
    kill_pid(child.id(), nix::sys::signal::Signal::SIGINT);
    let started = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        assert!(
            started.elapsed() < std::time::Duration::from_secs(5),
            "still running 5 s after SIGINT"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(wait_all_dead(&pids, std::time::Duration::from_millis(200)).is_empty());
    let s = summary(&run);
    assert_eq!(field(&s, "run.outcome"), "interrupted by SIGINT");
    assert_eq!(field(&s, "run.netlab.teardown_error"), &Value::Null);
    let namespaces = std::process::Command::new("ip").args(["netns", "list"]).output().unwrap();
    let listed = String::from_utf8_lossy(&namespaces.stdout);
    let hosts = field(&s, "run.netlab.lab.hosts").as_array().unwrap();
    assert_eq!(hosts.len(), 3, "{hosts:?}");
    for host in hosts {
        let ns = host["netns"].as_str().unwrap();
        assert!(!listed.lines().any(|l| l.split_whitespace().next() == Some(ns)), "{ns} remains");
    }
}
