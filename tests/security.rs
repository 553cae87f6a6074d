//! A secure bus: outsiders cannot join, no robot speaks as another, the attacker is
//! confined to its keys, and a secure run flies exactly as an open one. Every refusal is seen
//! from outside: clients of our own (Zenoh sessions with one role's credentials, read from the
//! per-role configs `advswarm keys init` writes) try, during a live run, what a role must not.

mod common;

use common::{Run, exp01_with, run_id_of, spawn_run};
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_advswarm");
/// What the clients put: no real process ever sends these bytes.
const FORGED: &[u8] = b"forged by a test client";
const ALLOWED: &[u8] = b"a test client on its own key";

/// `advswarm keys init --config CONFIG --out DIR`.
fn keys_init(config: &Path, out: &Path) {
    let o = Command::new(BIN)
        .args(["keys", "init", "--days", "1", "--config"])
        .arg(config)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "keys init: {}", String::from_utf8_lossy(&o.stderr));
}

/// Exp. 1 on the oracle camera, its router on `port`, on a `mode` bus with credentials in `keys`.
fn secure_config(port: u16, mode: &str, keys: &Path) -> String {
    let listen = format!("listen = \"tcp/127.0.0.1:{port}\"");
    let security = format!("mode = \"{mode}\"\ncredentials = \"{}\"\n", keys.display());
    exp01_with(&[
        ("listen = \"tcp/127.0.0.1:0\"", listen.as_str()),
        (common::OPEN_BUS.0, security.as_str()),
    ])
}

/// A client config: one role's JSON5 from a credentials directory (None: no credentials at all),
/// connecting to `endpoint`, giving up after 3 s.
fn client_config(keys: Option<(&Path, &str)>, mode: &str, endpoint: &str) -> zenoh::Config {
    let mut cfg = match keys {
        Some((dir, role)) => {
            zenoh::Config::from_file(dir.join(role).join(format!("zenoh-{mode}.json5")))
                .expect("keys init writes a Zenoh config per role")
        }
        None => {
            let mut c = zenoh::Config::default();
            c.insert_json5("mode", "\"client\"").unwrap();
            c.insert_json5("scouting/multicast/enabled", "false").unwrap();
            c
        }
    };
    cfg.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]")).unwrap();
    cfg.insert_json5("connect/timeout_ms", "3000").unwrap();
    cfg
}

/// Opens a client, retrying while the run's router may still be starting (bounded).
async fn open_retrying(cfg: zenoh::Config) -> zenoh::Session {
    let started = Instant::now();
    loop {
        match zenoh::open(cfg.clone()).await {
            Ok(s) => return s,
            Err(_) if started.elapsed() < Duration::from_secs(20) => {
                tokio::time::sleep(Duration::from_millis(100)).await
            }
            Err(e) => panic!("a client with credentials cannot join: {e}"),
        }
    }
}

/// Asserts that a client without the right credentials is kept out: the router refuses its
/// session (Zenoh's client then reports a connect timeout). Were it let in, it would hear the
/// run and reach its subscribers, which the observer's tally would show.
async fn kept_out(cfg: zenoh::Config, what: &str) {
    if let Ok(session) = zenoh::open(cfg).await {
        let sub = session.declare_subscriber("advswarm/**").await.unwrap();
        let heard = tokio::time::timeout(Duration::from_secs(1), sub.recv_async()).await;
        panic!("{what} opened a session on the run's router (heard: {:?})", heard.is_ok());
    }
}

/// One secure lockstep run of Exp. 1 with the clients at work; returns what the observer heard
/// (`key` or `key forged|allowed` → samples).
fn attacked_secure_run(mode: &str, robots_per_process: usize) -> BTreeMap<String, u32> {
    let port = common::free_port();
    let holder = tempfile::tempdir().unwrap();
    let keys = holder.path().join("keys");
    let per = format!("robots_per_process = {robots_per_process} ");
    let config = secure_config(port, mode, &keys).replacen("robots_per_process = 1 ", &per, 1);
    let run = Run::new(&config);
    keys_init(&run.config, &keys);
    // Credentials of the same roles from another CA, and so other passwords too.
    let foreign = holder.path().join("foreign");
    keys_init(&run.config, &foreign);
    let mut child = spawn_run(&run);
    let run_id = run_id_of(&run);
    assert!(run_id > 0);
    let scheme = if mode == "tls" { "tls" } else { "tcp" };
    let endpoint = format!("{scheme}/127.0.0.1:{port}");
    let heard = Arc::new(Mutex::new(BTreeMap::<String, u32>::new()));
    let rt =
        tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().unwrap();
    rt.block_on(async {
        let observer =
            open_retrying(client_config(Some((&keys, "observer")), mode, &endpoint)).await;
        let tally = heard.clone();
        let _all = observer
            .declare_subscriber("advswarm/paper/**")
            .callback(move |s| {
                let bytes = s.payload().to_bytes();
                let tag = match &bytes[..] {
                    b if b == FORGED => " forged",
                    b if b == ALLOWED => " allowed",
                    _ => "",
                };
                *tally.lock().unwrap().entry(format!("{}{tag}", s.key_expr())).or_default() += 1;
            })
            .await
            .unwrap();
        // r2's credentials in another process, and the attacker's.
        let impostor =
            open_retrying(client_config(Some((&keys, "agent-r2")), mode, &endpoint)).await;
        let attacker =
            open_retrying(client_config(Some((&keys, "attacker")), mode, &endpoint)).await;
        // Outsiders, meanwhile: no credentials; another CA's (tls) or other passwords (usrpwd).
        let (foreign2, endpoint2, mode2) = (foreign.clone(), endpoint.clone(), mode.to_owned());
        let outsiders = tokio::spawn(async move {
            let mode = mode2.as_str();
            kept_out(client_config(None, mode, &endpoint2), "a client without credentials").await;
            let plain = format!("tcp/127.0.0.1:{port}");
            kept_out(client_config(None, mode, &plain), "a plain TCP client").await;
            let other_ca = client_config(Some((&foreign2, "agent-r1")), mode, &endpoint2);
            kept_out(other_ca, "a client with another CA's credentials (or passwords)").await;
        });
        let mut sent = 0;
        let started = Instant::now();
        while child.try_wait().unwrap().is_none() && started.elapsed() < Duration::from_secs(90) {
            for key in ["advswarm/paper/r1/state", "advswarm/paper/r1/cmd", "advswarm/paper/clock"]
            {
                impostor.put(key, FORGED).await.unwrap();
            }
            for key in [
                "advswarm/paper/r1/cmd",
                "advswarm/paper/r2/cmd",
                "advswarm/paper/r1/detections_attacked",
            ] {
                attacker.put(key, FORGED).await.unwrap();
            }
            // The control: a put a role may make arrives.
            impostor.put("advswarm/paper/r2/telemetry", ALLOWED).await.unwrap();
            sent += 7;
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        assert!(sent > 100, "the clients put {sent} times during the run");
        outsiders.await.expect("the outsiders' checks");
        for s in [impostor, attacker, observer] {
            let _ = s.close().await;
        }
    });
    let done = run.wait(&mut child);
    assert!(done.status.success(), "{}", done.stderr);
    // The same log as the open bus's recorded Exp. 1, value for value.
    common::assert_log_is_fixture(&done.out.join("log.csv"), "exp01");
    heard.lock().unwrap().clone()
}

fn assert_confined(mode: &str, heard: &BTreeMap<String, u32>) {
    let count = |k: &str| heard.get(k).copied().unwrap_or(0);
    // The observer heard the run, and the allowed put: the refusals below are the rules'.
    assert!(count("advswarm/paper/r1/state") > 500, "{mode}: real states heard: {heard:?}");
    assert!(count("advswarm/paper/r1/cmd") > 500, "{mode}: real commands heard: {heard:?}");
    assert!(count("advswarm/paper/r2/telemetry allowed") > 0, "{mode}: {heard:?}");
    let forged: Vec<_> = heard.iter().filter(|(k, _)| k.ends_with(" forged")).collect();
    assert!(forged.is_empty(), "{mode}: forged puts reached a subscriber: {forged:?}");
}

/// mTLS from the experiment's CA: outsiders without a certificate of it cannot connect, r2's
/// certificate cannot put r1's state or command, the attacker's cannot put a command, and
/// the run is the open bus's to the last digit.
#[test]
fn tls_keeps_outsiders_out_and_every_role_on_its_keys() {
    let heard = attacked_secure_run("tls", 1);
    assert_confined("tls", &heard);
}

/// User/password: the same refusals with Zenoh's authentication on plain TCP, both robots'
/// agents in one process (`[agent] robots_per_process = 2`): each holds its own credentials
/// (with one robot's, the other's states and commands would be refused and the run would stall).
#[test]
fn usrpwd_keeps_outsiders_out_and_every_role_on_its_keys() {
    let heard = attacked_secure_run("usrpwd", 2);
    assert_confined("usrpwd", &heard);
}

/// The shipped secure scenario runs from a checkout with credentials made for the run, and
/// flies as Exp. 1 does on an open bus.
#[test]
fn secure_exp01_runs_on_credentials_made_for_the_run() {
    let out = tempfile::tempdir().unwrap();
    let o = Command::new(BIN)
        .current_dir(common::root())
        .args(["run", "configs/scenarios/secure-exp01.toml", "--out"])
        .arg(out.path())
        .stdout(Stdio::null())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let creds = out.path().join("credentials");
    for f in ["ca.pem", "access-control.json5", "agent-r1/cert.pem", "agent-r2/key.pem"] {
        assert!(creds.join(f).is_file(), "{f} made for the run");
    }
    common::assert_log_is_fixture(&out.path().join("log.csv"), "exp01");
}

/// Credentials that are missing, or made for another swarm, stop a run before anything starts,
/// with a message that says so.
#[test]
fn a_run_without_valid_credentials_refuses_to_start() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nowhere");
    let cfg = dir.path().join("exp.toml");
    std::fs::write(&cfg, secure_config(common::free_port(), "tls", &missing)).unwrap();
    let refused = |cfg: &Path| {
        let started = Instant::now();
        let o = Command::new(BIN)
            .arg("run")
            .arg(cfg)
            .arg("--out")
            .arg(dir.path().join("out"))
            .output()
            .unwrap();
        assert!(!o.status.success());
        assert!(started.elapsed() < Duration::from_secs(20), "refused at once");
        String::from_utf8_lossy(&o.stderr).into_owned()
    };
    let e = refused(&cfg);
    assert!(e.contains("role router cannot join") && e.contains("no credentials in"), "{e}");
    // Another swarm's credentials.
    let other = dir.path().join("other.toml");
    std::fs::write(
        &other,
        std::fs::read_to_string(&cfg).unwrap().replace("swarm = \"paper\"", "swarm = \"other\""),
    )
    .unwrap();
    keys_init(&other, &missing);
    let e = refused(&cfg);
    assert!(e.contains("credentials for swarm \"other\""), "{e}");
}

/// A process whose certificate the router refuses exits with an error naming its role.
#[test]
fn a_refused_process_names_its_role() {
    let dir = tempfile::tempdir().unwrap();
    let port = common::free_port();
    let (keys, foreign) = (dir.path().join("keys"), dir.path().join("foreign"));
    let cfg = dir.path().join("exp.toml");
    std::fs::write(&cfg, secure_config(port, "tls", &keys)).unwrap();
    keys_init(&cfg, &keys);
    keys_init(&cfg, &foreign);
    let mut router = Command::new(BIN)
        .args(["router", "--security", "tls", "--credentials"])
        .arg(&keys)
        .args(["--listen", &format!("tcp/127.0.0.1:{port}")])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let agent = Command::new(BIN)
        .args(["agent", "--robot", "r1", "--config"])
        .arg(&cfg)
        .arg("--credentials")
        .arg(&foreign)
        .args(["--connect", &format!("tcp/127.0.0.1:{port}"), "--out"])
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    let _ = router.kill();
    let _ = router.wait();
    assert!(!agent.status.success());
    assert!(started.elapsed() < Duration::from_secs(60));
    let e = String::from_utf8_lossy(&agent.stderr);
    assert!(e.contains("agent-r1") && e.contains("as role agent-r1 with tls credentials"), "{e}");
    assert!(e.contains(&format!("tls/127.0.0.1:{port}")), "it names the TLS endpoint: {e}");
}

/// docs/deploy.md's secure two-site deployment on loopback: two routers enforcing the rules
/// (site B's connecting to site A's over TLS, as the `router` role), the simulator at site A, the
/// agents at site B, every process started by hand with `--credentials`; `advswarm report`
/// then gives the open bus's Exp. 1 to the last digit.
#[test]
fn a_secure_two_site_deployment_by_hand_flies_exp01() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (common::free_port(), common::free_port());
    let keys = dir.path().join("keys");
    let cfg = dir.path().join("exp.toml");
    std::fs::write(&cfg, secure_config(a, "tls", &keys)).unwrap();
    keys_init(&cfg, &keys);
    let out = dir.path().join("out");
    let logs = dir.path().join("logs");
    std::fs::create_dir_all(&logs).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    let spawn = |name: &str, args: &[&str]| {
        let log = std::fs::File::create(logs.join(format!("{name}.log"))).unwrap();
        Command::new(BIN)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap()
    };
    let keys_arg = keys.to_str().unwrap();
    let site_a = format!("tcp/127.0.0.1:{a}");
    let site_b = format!("tcp/127.0.0.1:{b}");
    let mut routers = vec![
        spawn(
            "router-a",
            &["router", "--security", "tls", "--credentials", keys_arg, "--listen", &site_a],
        ),
        spawn(
            "router-b",
            &[
                "router",
                "--security",
                "tls",
                "--credentials",
                keys_arg,
                "--listen",
                &site_b,
                "--connect",
                &site_a,
            ],
        ),
    ];
    let node = |name: &str, role: &[&str], router: &str| {
        let mut args: Vec<&str> = role.to_vec();
        args.extend(["--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        args.extend(["--credentials", keys_arg, "--connect", router]);
        spawn(name, &args)
    };
    let mut nodes = vec![
        node("agent-r1", &["agent", "--robot", "r1"], &site_b),
        node("agent-r2", &["agent", "--robot", "r2"], &site_b),
        node("sim", &["sim"], &site_a),
    ];
    let started = Instant::now();
    let mut statuses = Vec::new();
    for n in &mut nodes {
        let status = loop {
            if let Some(s) = n.try_wait().unwrap() {
                break Some(s);
            }
            if started.elapsed() > Duration::from_secs(120) {
                let _ = n.kill();
                break None;
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        statuses.push(status);
    }
    for r in &mut routers {
        let _ = r.kill();
        let _ = r.wait();
    }
    let all_logs = || common::logs_in(&logs);
    assert!(
        statuses.iter().all(|s| s.is_some_and(|s| s.success())),
        "{statuses:?}\n{}",
        all_logs()
    );
    let report = Command::new(BIN)
        .args(["report", "--config"])
        .arg(&cfg)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(report.status.success(), "{}", String::from_utf8_lossy(&report.stderr));
    common::assert_log_is_fixture(&out.join("log.csv"), "exp01");
}
