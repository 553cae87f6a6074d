//! Single well-formed messages from an outside client (a second Zenoh session on the run's
//! router, speaking with the run's own nonce from run.json) cannot end, freeze or steer a run:
//! each is judged against the tick and stamp windows before it counts.
//!
//! Before the windows, each of these broke a run: a detections message with a stamp in the past
//! made the agent exit ("time went backwards"); one at a tick near 2⁶⁴ froze its robot for the
//! rest of a realtime run; such a `cmd` made the simulator ignore the robot's real commands; such
//! a `state` cut a link for good; and in lockstep a forged frame of the next tick took the slot
//! of the real one.

mod common;

use advswarm_protocol::{
    Clock, ClockMode, Command, Covariance6, Detection, Detections, Header, RobotId, State,
    SwarmName, Topology, Vio, decode, encode,
};
use common::{Run, exp01_with, field, read_csv, run_id_of, spawn_run, summary};
use serde_json::Value;
use std::process::Child;
use std::time::{Duration, Instant};

/// Opens a client session on the run's router at `port` (bounded wait).
async fn client(port: u16) -> zenoh::Session {
    let mut cfg = zenoh::Config::default();
    cfg.insert_json5("mode", "\"client\"").unwrap();
    cfg.insert_json5("scouting/multicast/enabled", "false").unwrap();
    cfg.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]")).unwrap();
    let started = Instant::now();
    loop {
        match zenoh::open(cfg.clone()).await {
            Ok(s) => return s,
            Err(_) if started.elapsed() < Duration::from_secs(30) => {
                tokio::time::sleep(Duration::from_millis(50)).await
            }
            Err(e) => panic!("cannot reach the run's router: {e}"),
        }
    }
}

/// A config of exp01 (oracle, open bus) whose launcher listens on a port of our choosing.
fn config_on(port: u16, extra: &[(&str, &str)]) -> String {
    let listen = format!("listen = \"tcp/127.0.0.1:{port}\"");
    // An open bus: the forger is an outsider without credentials.
    let mut all = vec![("listen = \"tcp/127.0.0.1:0\"", listen.as_str()), common::OPEN_BUS];
    all.extend_from_slice(extra);
    exp01_with(&all)
}

fn header(robot: &str, tick: u64, stamp_ns: u64, run: u64) -> Header {
    let id = RobotId::new(robot).unwrap();
    Header::new(SwarmName::new("paper").unwrap(), id, tick, stamp_ns).in_run(run)
}

/// A jackal box where none is: a position fix metres off, if it ever counted.
fn lure(h: Header) -> Detections {
    let boxes = vec![Detection { class: 81, conf: 0.95, xywh: [320.0, 240.0, 400.0, 240.0] }];
    Detections { header: h, image_width: 640, image_height: 480, boxes }
}

fn state(h: Header) -> State {
    State {
        header: h,
        position: [9.0, 9.0, 0.7],
        velocity: [0.0; 3],
        covariance: Covariance6::ZERO,
        position_measured: true,
        obs_ratio: 1.0,
        localized: None,
        accuses: Vec::new(),
    }
}

fn unix_ns() -> u64 {
    let since = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap();
    u64::try_from(since.as_nanos()).unwrap()
}

fn drops(s: &Value, process: &str) -> Value {
    s["run"]["stats"][process]["dropped"]["counts"].clone()
}

fn count(drops: &Value, reason: &str) -> u64 {
    drops[reason].as_u64().unwrap_or(0)
}

/// Follows the run's clock and, at each tick k it hears, sends what `forge` makes of k and the
/// clock's stamp; until the run ends (bounded).
fn forge_along(
    port: u16,
    run_id: u64,
    child: &mut Child,
    forge: impl Fn(u64, u64) -> Vec<(String, Vec<u8>)>,
) -> usize {
    let rt =
        tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
    rt.block_on(async {
        let session = client(port).await;
        let clock = session.declare_subscriber("advswarm/paper/clock").await.unwrap();
        let mut sent = 0;
        let started = Instant::now();
        while child.try_wait().unwrap().is_none() && started.elapsed() < Duration::from_secs(120) {
            let Ok(Ok(sample)) =
                tokio::time::timeout(Duration::from_millis(200), clock.recv_async()).await
            else {
                continue;
            };
            let Ok(c) = decode::<Clock>(&sample.payload().to_bytes()) else { continue };
            if c.header.run != run_id || c.stop {
                continue;
            }
            for (key, bytes) in forge(c.tick, c.header.stamp_ns) {
                if session.put(key, bytes).await.is_ok() {
                    sent += 1;
                }
            }
        }
        let _ = session.close().await;
        sent
    })
}

/// Lockstep: forged frames of the coming ticks with stamps that are not theirs, of another run,
/// far in the future, and forged neighbour states — none takes a real message's slot, so the
/// log is value for value the one tests/behaviour.rs pins for Exp. 1.
#[test]
fn lockstep_forgeries_change_not_one_number() {
    let port = common::free_port();
    let run = Run::new(&config_on(port, &[]));
    let mut child = spawn_run(&run);
    let id = run_id_of(&run);
    let sent = forge_along(port, id, &mut child, |k, stamp| {
        let wrong = stamp + 1_000_000; // a millisecond off: not the tick's own stamp
        vec![
            ("advswarm/paper/r2/detections".into(), encode(&lure(header("r2", k + 1, wrong, id)))),
            (
                "advswarm/paper/r2/detections".into(),
                encode(&lure(header("r2", k + 1, stamp, id ^ 4))),
            ),
            (
                "advswarm/paper/r2/detections".into(),
                encode(&lure(header("r2", u64::MAX - 3, 0, id))),
            ),
            ("advswarm/paper/r1/state".into(), encode(&state(header("r1", k, wrong, id)))),
            (
                "advswarm/paper/r2/cmd".into(),
                encode(&Command {
                    header: header("r2", k + 1000, stamp, id),
                    tilt: [0.3, 0.3],
                    vertical_speed: 1.0,
                    yaw_rate: 0.0,
                    rc: [100, 100, 100, 0],
                }),
            ),
        ]
    });
    assert!(sent > 100, "the forger got {sent} messages out");
    let done = run.wait(&mut child);
    assert!(done.status.success(), "{}", done.stderr);
    let s = summary(&done);
    let d = drops(&s, "agent-r2");
    for reason in ["bad_stamp", "other_run", "future_tick"] {
        assert!(count(&d, reason) > 0, "{reason} not counted: {d}");
    }
    let sim = drops(&s, "sim");
    assert!(count(&sim, "future_tick") > 100, "the far-tick commands are counted: {sim}");
    // Box-level reasons are in the stats too: the oracle's other boxes (drones) are other_class.
    let boxes = &s["run"]["stats"]["agent-r2"]["boxes_rejected"];
    assert!(boxes["other_class"].as_u64().is_some(), "box-level reasons in stats.json: {boxes}");
    // Value for value the recorded Exp. 1 (measured iter_us aside).
    common::assert_log_is_fixture(&done.out.join("log.csv"), "exp01");
}

/// Realtime: one detections message with a stamp seconds in the past, one a tick ahead, one at a
/// tick near 2⁶⁴, a `cmd` and a `state` near 2⁶⁴, once each: every process lives, every robot
/// keeps its ticks, and the formation holds.
#[test]
fn realtime_single_forgeries_end_nothing_and_freeze_nothing() {
    let port = common::free_port();
    let config = config_on(
        port,
        &[
            ("clock = \"lockstep\"", "clock = \"realtime\""),
            ("ticks = 1000", "ticks = 400"),
            ("rms_from_s = 10.0", "rms_from_s = 4.0"),
        ],
    );
    let run = Run::new(&config);
    let mut child = spawn_run(&run);
    let id = run_id_of(&run);
    let huge = u64::MAX - 7;
    let sent = forge_along(port, id, &mut child, |k, stamp| {
        // Once, at tick 100, when every robot has long found the landmark.
        if k != 100 {
            return Vec::new();
        }
        let cmd = Command {
            header: header("r2", huge, stamp, id),
            tilt: [0.3, 0.3],
            vertical_speed: 1.0,
            yaw_rate: 0.0,
            rc: [100, 100, 100, 0],
        };
        let vio = Vio {
            header: header("r2", k + 1, stamp.saturating_sub(3_000_000_000), id),
            velocity: [0.0; 3],
            attitude: [1.0, 0.0, 0.0, 0.0],
            velocity_var: None,
            height: Some(0.7),
        };
        vec![
            (
                "advswarm/paper/r2/detections".into(),
                encode(&lure(header("r2", k + 1, stamp.saturating_sub(3_000_000_000), id))),
            ),
            ("advswarm/paper/r2/vio".into(), encode(&vio)),
            ("advswarm/paper/r2/detections".into(), encode(&lure(header("r2", k + 2, stamp, id)))),
            ("advswarm/paper/r2/detections".into(), encode(&lure(header("r2", huge, stamp, id)))),
            ("advswarm/paper/r2/cmd".into(), encode(&cmd)),
            ("advswarm/paper/r1/state".into(), encode(&state(header("r1", huge, unix_ns(), id)))),
        ]
    });
    assert!(sent >= 6, "the forger sent {sent}");
    let done = run.wait(&mut child);
    assert!(done.status.success(), "every process lives and the run completes: {}", done.stderr);
    let s = summary(&done);
    assert_eq!(field(&s, "run.outcome"), &Value::from("completed"));
    let d = drops(&s, "agent-r2");
    assert!(count(&d, "future_tick") >= 1, "the far tick is refused: {d}");
    assert!(
        count(&d, "bad_stamp") + count(&d, "stale_stamp") + count(&d, "late") >= 1,
        "the stamp in the past costs nothing: {d}"
    );
    assert!(
        count(&drops(&s, "sim"), "future_tick") >= 1,
        "the far cmd is refused: {}",
        drops(&s, "sim")
    );
    // No robot froze: each logged nearly every tick, r2 uses its neighbour after the forgery.
    for robot in ["r1", "r2"] {
        let (h, rows) = read_csv(&done.out.join(format!("agent-{robot}.csv")));
        assert!(rows.len() >= 380, "{robot} logged {} of 400 ticks", rows.len());
        if robot == "r2" {
            let used = h.iter().position(|c| c == "neighbours_used").unwrap();
            let tick = h.iter().position(|c| c == "tick").unwrap();
            let late = rows.iter().filter(|r| r[tick].parse::<u64>().unwrap() > 200);
            assert!(
                late.clone().count() > 100 && late.into_iter().all(|r| r[used] == "1"),
                "r2 lost r1"
            );
        }
    }
    let truth = s["formation"]["pairs"]["r2-r1"]["truth"]["rms_m"].as_f64().unwrap_or(f64::NAN);
    assert!(truth <= 0.2, "the formation holds on truth: {truth} m");
}

/// The realtime Exp. 1 of these tests: 400 ticks at 50 Hz, the RMS from 4 s.
const REALTIME: [(&str, &str); 3] = [
    ("clock = \"lockstep\"", "clock = \"realtime\""),
    ("ticks = 1000", "ticks = 400"),
    ("rms_from_s = 10.0", "rms_from_s = 4.0"),
];

fn truth_rms(s: &Value) -> f64 {
    s["formation"]["pairs"]["r2-r1"]["truth"]["rms_m"].as_f64().unwrap_or(f64::NAN)
}

/// Realtime, open bus, once each at tick 100: a graph from the next tick with weights 1 000, a
/// stop, a clock 2²² ticks ahead and one 30 ticks ahead (each stamped at its own tick's time),
/// and r2's detections of the next tick stamped 4.9 s ahead (inside the old 5 s window). Each
/// is judged against the plan and this host's clock, never against the last message heard:
/// refused and counted, every robot flies every tick to the end, and the formation on ground
/// truth is within 0.1 m of the unforged run's.
#[test]
fn realtime_forged_graph_stop_clocks_and_a_future_stamp_leave_the_formation_as_it_was() {
    let clean = Run::new(&config_on(common::free_port(), &REALTIME)).finish();
    assert!(clean.status.success(), "{}", clean.stderr);
    let unforged = truth_rms(&summary(&clean));
    let port = common::free_port();
    let run = Run::new(&config_on(port, &REALTIME));
    let mut child = spawn_run(&run);
    let id = run_id_of(&run);
    let tick_ns = 20_000_000; // 50 Hz
    let sent = forge_along(port, id, &mut child, |k, stamp| {
        if k != 100 {
            return Vec::new();
        }
        let clock = |tick: u64, stamp: u64, stop: bool| Clock {
            header: header("r1", tick, stamp, id),
            tick,
            t_s: stamp as f64 * 1e-9,
            dt_s: 0.02,
            mode: ClockMode::Realtime,
            stop,
            topology_tick: Some(0),
        };
        let robots = vec![RobotId::new("r1").unwrap(), RobotId::new("r2").unwrap()];
        let graph = Topology::new(header("r1", k + 1, stamp, id), robots, vec![0.0, 1e3, 1e3, 0.0])
            .unwrap();
        let far = k + (1 << 22);
        vec![
            ("advswarm/paper/topology".into(), encode(&graph)),
            ("advswarm/paper/clock".into(), encode(&clock(k, stamp, true))),
            ("advswarm/paper/clock".into(), encode(&clock(far, far * tick_ns, false))),
            ("advswarm/paper/clock".into(), encode(&clock(k + 30, (k + 30) * tick_ns, false))),
            (
                "advswarm/paper/r2/detections".into(),
                encode(&lure(header("r2", k + 1, stamp + 4_900_000_000, id))),
            ),
        ]
    });
    assert_eq!(sent, 5, "the forger sent its five messages");
    let done = run.wait(&mut child);
    assert!(done.status.success(), "{}", done.stderr);
    let s = summary(&done);
    assert_eq!(field(&s, "run.outcome"), &Value::from("completed"));
    for robot in ["r1", "r2"] {
        let d = drops(&s, &format!("agent-{robot}"));
        for reason in ["off_plan", "early_stop", "future_tick"] {
            assert!(count(&d, reason) >= 1, "{robot}: {reason} not counted: {d}");
        }
        let (_, rows) = read_csv(&done.out.join(format!("agent-{robot}.csv")));
        assert!(rows.len() >= 390, "{robot} logged {} of 400 ticks", rows.len());
    }
    assert!(count(&drops(&s, "agent-r2"), "bad_stamp") >= 1, "the 4.9 s stamp is refused");
    let forged = truth_rms(&s);
    assert!(
        (forged - unforged).abs() <= 0.1,
        "truth formation RMS {forged:.3} m forged, {unforged:.3} m not"
    );
}

/// Lockstep under `dt_jitter`: a frame or state of the coming tick stamped with the nominal
/// k · T_s — what a sender that ignores the jitter would write, and right in every other field —
/// is not the tick's stamp: counted, and the log is value for value the unforged run's.
#[test]
fn under_a_jittered_clock_a_nominal_stamp_is_refused() {
    let jitter = [(
        "# dt_jitter = { kind = \"shifted_exponential\", min_s = 0.020, mean_s = 0.035, max_s = 0.109 }",
        "dt_jitter = { kind = \"shifted_exponential\", min_s = 0.020, mean_s = 0.035, max_s = 0.109 }",
    )];
    let clean = Run::new(&config_on(common::free_port(), &jitter)).finish();
    assert!(clean.status.success(), "{}", clean.stderr);
    let port = common::free_port();
    let run = Run::new(&config_on(port, &jitter));
    let mut child = spawn_run(&run);
    let id = run_id_of(&run);
    let nominal = |k: u64| k * 35_000_000;
    let sent = forge_along(port, id, &mut child, |k, stamp| {
        // The clock's own stamp is the drawn one: the nominal one differs from tick 1 on.
        assert!(k == 0 || stamp != nominal(k), "tick {k} is not jittered");
        vec![
            (
                "advswarm/paper/r2/detections".into(),
                encode(&lure(header("r2", k + 1, nominal(k + 1), id))),
            ),
            (
                "advswarm/paper/r1/state".into(),
                encode(&state(header("r1", k + 1, nominal(k + 1), id))),
            ),
        ]
    });
    assert!(sent > 100, "the forger got {sent} messages out");
    let done = run.wait(&mut child);
    assert!(done.status.success(), "{}", done.stderr);
    let d = drops(&summary(&done), "agent-r2");
    assert!(count(&d, "bad_stamp") > 0, "bad_stamp not counted: {d}");
    let (h, forged) = read_csv(&done.out.join("log.csv"));
    let (_, unforged) = read_csv(&clean.out.join("log.csv"));
    let iter_us = h.iter().position(|c| c == "iter_us").unwrap();
    let strip = |rows: Vec<Vec<String>>| -> Vec<Vec<String>> {
        rows.into_iter()
            .map(|mut r| {
                r.remove(iter_us);
                r
            })
            .collect()
    };
    assert_eq!(strip(forged), strip(unforged));
}

/// The default bus is authenticated: on `advswarm run` of Exp. 1 as shipped (its `[security]`
/// untouched), a client without credentials opens no session on the run's router, so it reads
/// nothing of the run, and the run's summary says which bus it had.
#[test]
fn a_credential_less_client_reads_nothing_of_a_default_run() {
    let port = common::free_port();
    let listen = format!("listen = \"tcp/127.0.0.1:{port}\"");
    let run = Run::new(&exp01_with(&[
        ("listen = \"tcp/127.0.0.1:0\"", listen.as_str()),
        ("ticks = 1000", "ticks = 3000"), // about 10 s: longer than the outsider tries
    ]));
    let mut child = spawn_run(&run);
    run_id_of(&run); // the run is up
    let rt =
        tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
    let heard = rt.block_on(async {
        let mut cfg = zenoh::Config::default();
        cfg.insert_json5("mode", "\"client\"").unwrap();
        cfg.insert_json5("scouting/multicast/enabled", "false").unwrap();
        cfg.insert_json5("connect/endpoints", &format!("[\"tcp/127.0.0.1:{port}\"]")).unwrap();
        cfg.insert_json5("connect/timeout_ms", "3000").unwrap();
        let Ok(session) = zenoh::open(cfg).await else { return 0 };
        let sub = session.declare_subscriber("advswarm/**").await.unwrap();
        let mut heard = 0;
        let until = Instant::now() + Duration::from_secs(3);
        while let Ok(Ok(_)) =
            tokio::time::timeout(until.saturating_duration_since(Instant::now()), sub.recv_async())
                .await
        {
            heard += 1;
        }
        let _ = session.close().await;
        heard
    });
    let done = run.wait(&mut child);
    assert!(done.status.success(), "{}", done.stderr);
    assert_eq!(heard, 0, "an outsider read {heard} samples of the run");
    assert_eq!(field(&summary(&done), "bus"), &Value::from("usrpwd"));
}
