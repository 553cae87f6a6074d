//! The flight recorder, end to end with the real binaries: `advswarm run --record` writes
//! `run.mcap`, which the `mcap` Python package (examples/python/read_mcap.py) reads as one
//! channel per key with every tick and every payload decoded by cbor2; `advswarm run --play`
//! puts it back into fresh agents, whose logs are the recorded run's byte for byte (but
//! `iter_us`); and a recorder killed with SIGKILL leaves a file readable up to its last chunk.
//! Needs the `.venv` (scripts/python-env: mcap, cbor2).

mod common;

use common::*;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn python() -> PathBuf {
    let py = root().join(".venv/bin/python");
    assert!(py.exists(), "{} missing: run scripts/python-env", py.display());
    py
}

/// examples/python/read_mcap.py's JSON about a recording.
fn read_mcap(file: &Path) -> Value {
    let out = Command::new(python())
        .arg(root().join("examples/python/read_mcap.py"))
        .arg(file)
        .output()
        .expect("run read_mcap.py");
    assert!(out.status.success(), "read_mcap.py: {}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("read_mcap.py prints JSON")
}

/// The rows of a CSV without the `iter_us` column (the one a replay may not repeat).
fn rows_but_iter_us(path: &Path) -> Vec<Vec<String>> {
    let (header, rows) = read_csv(path);
    let skip = header.iter().position(|h| h == "iter_us");
    std::iter::once(header)
        .chain(rows)
        .map(|r| {
            r.into_iter().enumerate().filter(|(i, _)| Some(*i) != skip).map(|(_, c)| c).collect()
        })
        .collect()
}

/// What docs/foxglove-layout.json shows: (topic, field) for every image, annotation, scene and
/// plotted path its panels name (field `None` for whole messages).
fn layout_refs() -> Vec<(String, Option<String>)> {
    let text = std::fs::read_to_string(root().join("docs/foxglove-layout.json")).unwrap();
    let layout: Value = serde_json::from_str(&text).expect("the layout is JSON");
    let mut refs = Vec::new();
    for panel in layout["configById"].as_object().expect("configById").values() {
        if let Some(topic) = panel["imageMode"]["imageTopic"].as_str() {
            refs.push((topic.to_owned(), None));
        }
        for key in ["annotations"] {
            for topic in panel["imageMode"][key].as_object().into_iter().flat_map(|m| m.keys()) {
                refs.push((topic.clone(), None));
            }
        }
        for topic in panel["topics"].as_object().into_iter().flat_map(|m| m.keys()) {
            refs.push((topic.clone(), None));
        }
        for path in panel["paths"].as_array().into_iter().flatten() {
            let value = path["value"].as_str().expect("a plot path");
            let (topic, field) = value.split_once('.').expect("topic.field");
            refs.push((topic.to_owned(), Some(field.to_owned())));
        }
    }
    assert!(refs.len() >= 8, "{refs:?}");
    refs
}

/// The fields of the first message of each JSON channel of a recording (Foxglove's series).
fn json_fields(file: &Path) -> Value {
    let script = r#"
import json, sys
from mcap.reader import NonSeekingReader
seen = {}
with open(sys.argv[1], "rb") as f:
    for _, c, m in NonSeekingReader(f).iter_messages(log_time_order=False):
        if c.message_encoding == "json" and c.topic not in seen:
            seen[c.topic] = sorted(json.loads(m.data))
print(json.dumps(seen))
"#;
    let out = Command::new(python()).arg("-c").arg(script).arg(file).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// The advswarm binary with `args`, its standard error into `dir/log`.
fn spawn_logged(dir: &Path, args: &[&str], log: &str) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(dir.join(log)).unwrap())
        .spawn()
        .unwrap()
}

/// Sends one SIGINT to `child` and waits for it to exit: at most `within`, or the test fails
/// (and kills it).
fn interrupt_within(child: &mut std::process::Child, name: &str, within: Duration) {
    let pid = nix::unistd::Pid::from_raw(i32::try_from(child.id()).unwrap());
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT).unwrap();
    let started = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if started.elapsed() > within {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{name} still running {within:?} after one SIGINT");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

const TICKS: u64 = 120;

fn short(config: &str) -> String {
    assert_eq!(config.matches("ticks = 1000 ").count(), 1);
    config.replace("ticks = 1000 ", &format!("ticks = {TICKS} "))
}

#[test]
fn a_recorded_run_has_one_channel_per_key_with_every_tick_and_plays_back_into_fresh_agents() {
    // Exp. 5 (the misclassification attack on r2): the attacker's outputs are recorded too,
    // and the played-back r2 must read them as the recorded r2 did.
    let text = std::fs::read_to_string(root().join("configs/paper/exp05.toml")).unwrap();
    let config = short(&text.replace(DETECTOR, ORACLE)).replace("n = 1000\n", "n = 120\n");
    let recorded = Run::new(&config).args(&["--record"]).finish();
    assert!(recorded.status.success(), "{}", recorded.stderr);
    let mcap = recorded.out.join("run.mcap");
    let seen = read_mcap(&mcap);
    assert_eq!(seen["ended_early"], Value::Null, "{seen}");
    let meta = &seen["metadata"]["advswarm"];
    assert_eq!(meta["ticks"], TICKS.to_string());
    assert_eq!(meta["robots"], "r1,r2");
    let channels = seen["channels"].as_object().unwrap();
    let mut want: Vec<String> = vec!["clock".into(), "topology".into(), "attack/r2/log".into()];
    for r in ["r1", "r2"] {
        for t in ["detections", "vio", "truth", "state", "cmd", "telemetry"] {
            want.push(format!("{r}/{t}"));
        }
    }
    want.push("r2/detections_attacked".into());
    for k in &want {
        assert!(channels.contains_key(&format!("advswarm/paper/{k}")), "no channel {k}: {seen}");
    }
    // Besides those, only the monitors' alarms (raised and cleared, not every tick), and
    // Foxglove's channels (topics from "/").
    let ours = |k: &&String| k.starts_with("advswarm/") && !k.ends_with("/alarm");
    assert_eq!(channels.keys().filter(ours).count(), want.len(), "{seen}");
    for (topic, schema, encoding) in [
        ("/scene", "foxglove.SceneUpdate", "protobuf"),
        ("/r1/boxes", "foxglove.ImageAnnotations", "protobuf"),
        ("/r2/boxes_attacked", "foxglove.ImageAnnotations", "protobuf"),
        ("/r2/filter", "advswarm.Filter", "json"),
        ("/r2/observability", "advswarm.Observability", "json"),
        ("/r2/attack", "advswarm.Attack", "json"),
    ] {
        let c = &channels[topic];
        assert_eq!(
            (c["schema"].as_str(), c["message_encoding"].as_str()),
            (Some(schema), Some(encoding)),
            "{topic}"
        );
    }
    assert_eq!(channels["/r2/filter"]["messages"], TICKS, "a series point a tick");
    // The shipped Foxglove layout names only what a recording has (its images: the camera
    // test below), down to the plotted fields.
    let fields = json_fields(&mcap);
    for (topic, field) in layout_refs() {
        if topic.contains("/image") {
            continue;
        }
        assert!(channels.contains_key(&topic), "the layout's {topic} is not in a recording");
        if let Some(field) = field {
            let have = fields[&topic].as_array().unwrap_or_else(|| panic!("{topic}: {fields}"));
            assert!(have.contains(&Value::from(field.clone())), "{topic}.{field}: {have:?}");
        }
    }
    let channels: serde_json::Map<String, Value> = channels
        .iter()
        .filter(|(k, _)| k.starts_with("advswarm/"))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect();
    let channels = &channels;
    for (key, c) in channels {
        assert_eq!(c["message_encoding"], "cbor", "{key}");
        assert_eq!(c["schema_encoding"], "cddl", "{key}");
        assert!(c["schema"].as_str().unwrap().starts_with("advswarm."), "{key}: {c}");
        assert_eq!(c["decoded"], c["messages"], "{key}: every payload decodes with cbor2");
        if key.ends_with("/topology") || key.ends_with("/alarm") {
            continue;
        }
        // Every tick 0..K-1 (the clock also has its stop tick K).
        assert_eq!(c["first_tick"], 0, "{key}: {c}");
        assert_eq!(c["missing_ticks"], 0, "{key}: {c}");
        let last = if key.ends_with("/clock") { TICKS } else { TICKS - 1 };
        assert_eq!(c["last_tick"], last, "{key}: {c}");
    }
    assert_eq!(channels["advswarm/paper/r1/state"]["schema"], "advswarm.State");
    assert_eq!(channels["advswarm/paper/r2/detections_attacked"]["schema"], "advswarm.Detections");
    let stats: Value = serde_json::from_str(
        &std::fs::read_to_string(recorded.out.join("recorder.stats.json")).unwrap(),
    )
    .unwrap();
    let total: u64 = channels.values().map(|c| c["messages"].as_u64().unwrap()).sum();
    assert_eq!(stats["messages"], total);
    assert_eq!(stats["undecodable"], 0);

    // The estimator again, offline, on what r2's agent read (the attacker's boxes: r2 is the
    // target): the same positions and ‖P‖₂, bit for bit.
    let replayed = recorded.out.join("replay-r2.jsonl");
    let status = Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .args(["replay", "--mcap", mcap.to_str().unwrap(), "--robot", "r2", "--out"])
        .arg(&replayed)
        .stderr(Stdio::null())
        .status()
        .unwrap();
    assert!(status.success());
    let (header, rows) = read_csv(&recorded.out.join("agent-r2.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let lines: Vec<Value> = std::fs::read_to_string(&replayed)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), rows.len());
    for (row, line) in rows.iter().zip(&lines) {
        for (i, c) in ["est_x", "est_y", "est_z"].iter().enumerate() {
            assert_eq!(row[col(c)].parse::<f64>().unwrap(), line["x"][i].as_f64().unwrap(), "{c}");
        }
        assert_eq!(row[col("p_norm2")].parse::<f64>().unwrap(), line["P_norm2"].as_f64().unwrap());
    }
    // Cut short, the recording replays as far as it goes and says it is damaged: no success.
    let bytes = std::fs::read(&mcap).unwrap();
    let cut = recorded.out.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 3 / 5]).unwrap();
    let partial = recorded.out.join("replay-cut.jsonl");
    let output = Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .args(["replay", "--mcap", cut.to_str().unwrap(), "--robot", "r2", "--out"])
        .arg(&partial)
        .arg("--config")
        .arg(recorded.out.join("config.toml"))
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "a damaged recording replayed as a success: {said}");
    assert!(
        said.contains("cut.mcap is damaged") && said.contains("ticks of r2 before it"),
        "{said}"
    );
    let replayed_ticks = std::fs::read_to_string(&partial).unwrap().lines().count();
    assert!((1..=lines.len()).contains(&replayed_ticks), "{replayed_ticks} of {}", lines.len());

    // Fresh agents, no simulator, no attacker: the recording in the world's seat.
    let played = Run::new(&config).args(&["--play", mcap.to_str().unwrap()]).finish();
    assert!(played.status.success(), "{}", played.stderr);
    // The recorded run was on the authenticated default; its replay puts every key itself.
    assert!(
        played.stderr.contains("this replay runs on an open bus on this host"),
        "{}",
        played.stderr
    );
    let ran = std::fs::read_to_string(played.out.join("config.toml")).unwrap();
    assert!(ran.contains("mode = \"none\""), "the run directory's config is what ran: {ran}");
    for r in ["r1", "r2"] {
        let a = rows_but_iter_us(&recorded.out.join(format!("agent-{r}.csv")));
        let b = rows_but_iter_us(&played.out.join(format!("agent-{r}.csv")));
        assert_eq!(a.len() as u64, TICKS + 1, "{r}");
        assert!(a == b, "{r}: the played-back agent's log differs from the recorded one");
    }
    assert_eq!(
        rows_but_iter_us(&recorded.out.join("log.csv")),
        rows_but_iter_us(&played.out.join("log.csv"))
    );
    assert_eq!(
        std::fs::read(recorded.out.join("truth.csv")).unwrap(),
        std::fs::read(played.out.join("truth.csv")).unwrap()
    );
    let processes = std::fs::read_to_string(played.out.join("processes.json")).unwrap();
    assert!(!processes.contains("attacker"), "{processes}");
    assert!(logs_in(&played.out.join("logs")).contains("played"), "the player ran");
}

#[test]
fn camera_frames_are_recorded_verbatim_with_their_schema() {
    let config = exp01_detector_with(&[("ticks = 1000 ", "ticks = 30 ")]);
    let run = Run::new(&config).args(&["--record"]).finish();
    assert!(run.status.success(), "{}", run.stderr);
    let seen = read_mcap(&run.out.join("run.mcap"));
    for r in ["r1", "r2"] {
        let c = &seen["channels"][format!("advswarm/paper/{r}/camera")];
        assert_eq!(c["schema"], "advswarm.CameraFrame", "{seen}");
        assert_eq!(c["messages"], 30);
        assert_eq!(c["decoded"], 30);
        assert_eq!(c["missing_ticks"], 0);
        // Beside them, one frame in ten as a Foxglove image: ticks 0, 10, 20.
        let image = &seen["channels"][format!("/{r}/image")];
        assert_eq!(image["schema"], "foxglove.RawImage", "{seen}");
        assert_eq!(image["messages"], 3);
    }
    for (topic, _) in layout_refs().into_iter().filter(|(t, _)| t.ends_with("/image")) {
        assert!(seen["channels"].get(&topic).is_some(), "the layout's {topic} is not recorded");
    }
    // 640 × 480 × 3 bytes a frame, two cameras, 30 ticks: the payloads are the frames.
    let stats: Value = serde_json::from_str(
        &std::fs::read_to_string(run.out.join("recorder.stats.json")).unwrap(),
    )
    .unwrap();
    assert!(stats["payload_bytes"].as_u64().unwrap() > 60 * 921_600, "{stats}");
}

#[test]
fn a_recorder_killed_outright_leaves_a_file_readable_and_one_sigint_stops_record_view_play_and_the_router()
 {
    // A recording to play: the oracle's Exp. 1 (lockstep, about a second of receive times).
    let source = Run::new(&exp01_with(&[])).args(&["--record"]).finish();
    assert!(source.status.success(), "{}", source.stderr);
    let source_mcap = source.out.join("run.mcap");
    let dir = tempfile::TempDir::new().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let spawn = |args: &[&str], log: &str| spawn_logged(dir.path(), args, log);
    let mut router = spawn(&["router", "--listen", &endpoint], "router.log");
    let killed = dir.path().join("killed.mcap");
    let mut recorder = spawn(
        &["record", "--connect", &endpoint, "--out", killed.to_str().unwrap()],
        "recorder.log",
    );
    let started = Instant::now();
    while !std::fs::read_to_string(dir.path().join("recorder.log"))
        .unwrap_or_default()
        .contains("recording")
    {
        assert!(started.elapsed() < Duration::from_secs(30), "the recorder did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    // A fifth of the recorded speed: about five seconds of samples. The recorder closes a chunk
    // every second; it is killed once its file has grown past its first 100 kB (a chunk or
    // two of the oracle's messages) while the player is still playing.
    let mut player = spawn(
        &["play", source_mcap.to_str().unwrap(), "--connect", &endpoint, "--rate", "0.2"],
        "player.log",
    );
    let started = Instant::now();
    while std::fs::metadata(&killed).map_or(0, |m| m.len()) < 100_000 {
        assert!(started.elapsed() < Duration::from_secs(60), "the recording does not grow");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(player.try_wait().unwrap().is_none(), "the player is still playing");
    recorder.kill().unwrap();
    recorder.wait().unwrap();
    // One SIGINT each stops the player, a second recorder, a viewer and the router within 5 s;
    // the recorder interrupted so finishes its file (footer and all).
    let interrupted = dir.path().join("interrupted.mcap");
    let mut second = spawn(
        &["record", "--connect", &endpoint, "--out", interrupted.to_str().unwrap()],
        "second.log",
    );
    let port = free_port().to_string();
    let mut viewer = spawn(&["view", "--connect", &endpoint, "--port", &port], "viewer.log");
    let started = Instant::now();
    while std::fs::metadata(&interrupted).map_or(0, |m| m.len()) < 10_000 {
        assert!(started.elapsed() < Duration::from_secs(60), "the second recording does not grow");
        std::thread::sleep(Duration::from_millis(20));
    }
    for (name, child) in [
        ("play", &mut player),
        ("record", &mut second),
        ("view", &mut viewer),
        ("router", &mut router),
    ] {
        assert!(child.try_wait().unwrap().is_none(), "{name} still runs before its SIGINT");
        interrupt_within(child, name, Duration::from_secs(5));
    }
    let whole = read_mcap(&interrupted);
    assert_eq!(whole["ended_early"], Value::Null, "SIGINT lets the recorder finish: {whole}");

    let seen = read_mcap(&killed);
    assert_ne!(seen["ended_early"], Value::Null, "no footer after SIGKILL: {seen}");
    let clock = &seen["channels"]["advswarm/paper/clock"];
    let got = clock["messages"].as_u64().unwrap_or(0);
    assert!((20..1000).contains(&got), "a prefix of the run: {got} clock messages: {seen}");
    assert_eq!(clock["decoded"], clock["messages"]);
    assert_eq!(clock["missing_ticks"], 0, "what was written is whole: {clock}");
    for (key, c) in seen["channels"].as_object().unwrap() {
        if key.starts_with("advswarm/") {
            assert_eq!(c["decoded"], c["messages"], "{key}");
        }
    }
}

#[test]
fn advswarm_view_serves_the_foxglove_channels_of_a_live_stream() {
    use tungstenite::client::IntoClientRequest;
    let source = Run::new(&short(&exp01_with(&[]))).args(&["--record"]).finish();
    assert!(source.status.success(), "{}", source.stderr);
    let dir = tempfile::TempDir::new().unwrap();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let port = free_port();
    let spawn = |args: &[&str], log: &str| spawn_logged(dir.path(), args, log);
    let mut router = spawn(&["router", "--listen", &endpoint], "router.log");
    let port_s = port.to_string();
    let mut viewer = spawn(&["view", "--connect", &endpoint, "--port", &port_s], "view.log");
    let started = Instant::now();
    while !std::fs::read_to_string(dir.path().join("view.log"))
        .unwrap_or_default()
        .contains("ws://")
    {
        assert!(started.elapsed() < Duration::from_secs(30), "the viewer did not start");
        std::thread::sleep(Duration::from_millis(20));
    }
    let mut request = format!("ws://127.0.0.1:{port}").into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, _) = tungstenite::connect(request).expect("a Foxglove WebSocket server");
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_ref() {
        s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    }
    // 120 lockstep ticks take some 0.06 s of receive times: played at 1/200 of that pace they
    // last about 12 s, time enough to see a channel advertised and subscribe while it still
    // carries messages, even on a loaded machine (the loop ends at the fifth message).
    let mcap = source.out.join("run.mcap");
    let mut player = spawn(
        &["play", mcap.to_str().unwrap(), "--connect", &endpoint, "--rate", "0.005"],
        "play.log",
    );
    // Channels are advertised as they first carry a message; subscribe to r1's filter series.
    let mut topics: std::collections::BTreeMap<String, u64> = Default::default();
    let mut subscribed = false;
    let mut series = Vec::new();
    let started = Instant::now();
    while series.len() < 5 && started.elapsed() < Duration::from_secs(60) {
        let Ok(msg) = ws.read() else { continue };
        match msg {
            tungstenite::Message::Text(text) => {
                let v: Value = serde_json::from_str(&text).unwrap();
                if v["op"] == "advertise" {
                    for c in v["channels"].as_array().unwrap() {
                        topics.insert(
                            c["topic"].as_str().unwrap().to_owned(),
                            c["id"].as_u64().unwrap(),
                        );
                    }
                }
            }
            tungstenite::Message::Binary(data) if data.first() == Some(&1) => {
                // opcode 1, subscription id (u32), log time (u64), then the message: JSON here.
                series.push(serde_json::from_slice::<Value>(&data[13..]).unwrap());
            }
            _ => {}
        }
        if !subscribed && let Some(id) = topics.get("/r1/filter") {
            let sub = serde_json::json!({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": id}]});
            ws.send(tungstenite::Message::Text(sub.to_string().into())).unwrap();
            subscribed = true;
        }
    }
    let _ = player.kill();
    let _ = player.wait();
    let _ = viewer.kill();
    let _ = viewer.wait();
    let _ = router.kill();
    let _ = router.wait();
    for t in ["/scene", "/r1/filter", "/r2/filter", "/r1/boxes", "/r1/observability"] {
        assert!(topics.contains_key(t), "{t} not advertised: {topics:?}");
    }
    assert!(series.len() >= 5, "r1's filter series: {series:?}");
    for s in &series {
        let p = s["p_norm2"].as_f64().expect("‖P‖₂ a number");
        assert!(p > 0.0 && p < 10.0, "{s}");
    }
}

#[test]
fn what_is_not_a_recording_or_a_pace_is_refused_before_the_bus() {
    let dir = tempfile::TempDir::new().unwrap();
    let text = dir.path().join("notes.mcap");
    std::fs::write(&text, "not a recording\n").unwrap();
    let file = text.to_str().unwrap();
    let port = format!("tcp/127.0.0.1:{}", free_port()); // nobody listens: no wait for it
    for (args, says) in [
        (vec!["replay", "--mcap", file, "--robot", "r1"], "not an MCAP file"),
        (vec!["play", file, "--connect", &port], "not an MCAP file"),
        (vec!["play", file, "--rate", "0", "--connect", &port], "--rate must be a positive"),
    ] {
        let started = Instant::now();
        let out = Command::new(env!("CARGO_BIN_EXE_advswarm")).args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?}");
        assert!(stderr.contains(says), "{args:?}: {stderr}");
        assert!(started.elapsed() < Duration::from_secs(10), "{args:?}: refused without a router");
    }
}
