//! The wire format from Python, as docs/wire.md tells it: examples/python/listen.py (eclipse-zenoh
//! and cbor2) hears every key of a live run and decodes every sample; the messages
//! examples/python/publish.py builds by hand from the CDDL decode with our own decoder, headers
//! and all. Needs the `.venv` (scripts/python-env).

mod common;

use advswarm_protocol::{Alarm, AlarmMonitor, State, decode};
use common::*;
use nix::sys::signal::Signal;
use serde_json::Value;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn python() -> PathBuf {
    let py = root().join(".venv/bin/python");
    assert!(py.exists(), "{} missing: run scripts/python-env", py.display());
    py
}

fn wait_exit(child: &mut Child, what: &str, limit: Duration) -> std::process::ExitStatus {
    let started = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if started.elapsed() > limit {
            let _ = child.kill();
            panic!("{what} did not finish in {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn listen_py_hears_and_decodes_every_key_of_a_live_run() {
    let port = free_port();
    let ticks = 250;
    let config = exp01_with(&[
        ("clock = \"lockstep\"", "clock = \"realtime\""),
        ("ticks = 1000 ", &format!("ticks = {ticks} ")),
        ("listen = \"tcp/127.0.0.1:0\"", &format!("listen = \"tcp/127.0.0.1:{port}\"")),
        // listen.py joins without credentials: an open bus.
        OPEN_BUS,
    ]);
    let run = Run::new(&config);
    let summary = run.dir.path().join("listen.json");
    // The listener first: it waits for the run's router to come up.
    let mut listener = Command::new(python())
        .arg(root().join("examples/python/listen.py"))
        .args(["--connect", &format!("tcp/127.0.0.1:{port}"), "--until-stop", "--summary"])
        .args(["--keys", "advswarm/paper/**", "--seconds", "120"])
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&summary).unwrap())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let finished = run.finish();
    assert!(finished.status.success(), "{}", finished.stderr);
    let status = wait_exit(&mut listener, "listen.py", Duration::from_secs(60));
    assert!(status.success());
    let text = std::fs::read_to_string(&summary).unwrap();
    let json = &text[text.find('{').expect("a JSON summary")..];
    let heard: Value = serde_json::from_str(json).unwrap();
    assert_eq!(heard["stopped"], true, "it heard the stop tick: {heard}");
    assert_eq!(heard["undecodable"], 0);
    let keys = heard["keys"].as_object().unwrap();
    for r in ["r1", "r2"] {
        for t in ["detections", "vio", "truth", "state", "cmd", "telemetry"] {
            let key = format!("advswarm/paper/{r}/{t}");
            let k = keys.get(&key).unwrap_or_else(|| panic!("{key} never heard: {heard}"));
            // Realtime: it joined within the first ticks and heard every one after.
            assert_eq!(k["missing_after_first"], 0, "{key}: {k}");
            assert!(k["count"].as_u64().unwrap() >= ticks / 2, "{key}: {k}");
            assert!(k["last_tick"].as_u64().unwrap() + 3 >= ticks, "{key}: {k}");
        }
    }
    assert_eq!(keys["advswarm/paper/clock"]["missing_after_first"], 0);
    assert_eq!(keys["advswarm/paper/clock"]["last_tick"], ticks, "the stop tick");
}

#[test]
fn what_publish_py_builds_from_the_cddl_decodes_as_our_messages() {
    let dir = tempfile::TempDir::new().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let log = |name: &str| std::fs::File::create(dir.path().join(name)).unwrap();
    let mut router = Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .args(["router", "--listen", &endpoint])
        .stdout(Stdio::null())
        .stderr(log("router.log"))
        .spawn()
        .unwrap();
    let file = dir.path().join("python.mcap");
    let mut recorder = Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .args(["record", "--connect", &endpoint, "--keys", "advswarm/lab/**", "--out"])
        .arg(&file)
        .stdout(Stdio::null())
        .stderr(log("recorder.log"))
        .spawn()
        .unwrap();
    let started = Instant::now();
    while !std::fs::read_to_string(dir.path().join("recorder.log")).unwrap().contains("recording") {
        assert!(started.elapsed() < Duration::from_secs(30), "the recorder did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    let status = Command::new(python())
        .arg(root().join("examples/python/publish.py"))
        .args(["--connect", &endpoint, "--swarm", "lab", "--robot", "ext1", "--run", "42"])
        .args(["--ticks", "30", "--rate-hz", "200"])
        .stdout(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    std::thread::sleep(Duration::from_millis(300));
    kill_pid(recorder.id(), Signal::SIGTERM);
    assert!(wait_exit(&mut recorder, "the recorder", Duration::from_secs(30)).success());
    let _ = router.kill();
    let _ = router.wait();

    // Read with the mcap crate directly: what any Rust program would do with a recording.
    let bytes = std::fs::read(&file).unwrap();
    let (mut states, mut alarms) = (Vec::new(), Vec::new());
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        match m.channel.topic.as_str() {
            "advswarm/lab/ext1/state" => states.push(decode::<State>(&m.data).expect("a State")),
            "advswarm/lab/ext1/alarm" => alarms.push(decode::<Alarm>(&m.data).expect("an Alarm")),
            // Foxglove's views of them (the scene, the observability series).
            foxglove if foxglove.starts_with('/') => {}
            other => panic!("unexpected key {other}"),
        }
    }
    assert_eq!(states.len(), 30);
    assert_eq!(alarms.len(), 3);
    for (k, s) in states.iter().enumerate() {
        let k = k as u64;
        assert_eq!((s.header.tick, s.header.run, s.header.robot.as_str()), (k, 42, "ext1"));
        assert_eq!(s.header.stamp_ns, (k as f64 * 0.035 * 1e9).round() as u64);
        assert_eq!(s.localized, Some(true));
        assert!((s.position[0] - (0.1 * k as f64).cos()).abs() < 1e-12);
        assert_eq!(s.covariance.0[7], 0.01);
    }
    assert_eq!(alarms[0].monitor, AlarmMonitor::Nis);
    assert!(alarms[0].raised && !alarms[1].raised);
    assert_eq!(alarms[1].since_tick, 0);
}
