//! The deployment examples of docs/deploy.md: every Zenoh JSON5 file in configs/deploy/ is a
//! valid Zenoh configuration, and the one-host deployment started by hand — `advswarm router`,
//! then the sim and each agent with `--zenoh-config`, then `advswarm report` — flies Exp. 1 to
//! the same log as `advswarm run`.

mod common;

use common::*;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn every_deploy_file_is_a_zenoh_config() {
    let dir = root().join("configs/deploy");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "json5") {
            let cfg = zenoh::Config::from_file(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            // A camera frame queued whole (bus/src/lib.rs, TX_QUEUE_DATA), as in our own configs.
            let queue = cfg.get_json("transport/link/tx/queue/size/data").unwrap();
            assert_eq!(queue, "16", "{}", path.display());
            n += 1;
        }
    }
    assert!(n >= 8, "{n} files");
}

fn exe() -> &'static str {
    env!("CARGO_BIN_EXE_advswarm")
}

/// Waits for a process (bounded), killing it on timeout.
fn wait(child: &mut std::process::Child, what: &str) -> std::process::ExitStatus {
    let started = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        if started.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("{what} did not finish");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn the_one_host_deployment_by_hand_matches_advswarm_run() {
    // The authenticated default, as docs/deploy.md gives it: every role's credentials made once
    // by `keys init`, the router and each process started with them.
    let config_text = exp01_with(&[("ticks = 1000", "ticks = 300")]);
    let reference = Run::new(&config_text).finish();
    assert!(reference.status.success(), "{}", reference.stderr);

    let dir = tempfile::TempDir::new().unwrap();
    let config = dir.path().join("exp.toml");
    std::fs::write(&config, &config_text).unwrap();
    let keys = dir.path().join("keys");
    let init = Command::new(exe())
        .args(["keys", "init", "--days", "1", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&keys)
        .output()
        .unwrap();
    assert!(init.status.success(), "{}", String::from_utf8_lossy(&init.stderr));
    let out = dir.path().join("out");
    std::fs::create_dir_all(&out).unwrap();
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let deploy = root().join("configs/deploy");
    let logs = dir.path().join("logs");
    std::fs::create_dir_all(&logs).unwrap();
    let node = |role: &[&str]| {
        let log = std::fs::File::create(logs.join(format!("{}.log", role.join("-")))).unwrap();
        Command::new(exe())
            .args(role)
            .arg("--config")
            .arg(&config)
            .arg("--out")
            .arg(&out)
            .arg("--zenoh-config")
            .arg(deploy.join("one-host-client.json5"))
            .args(["--connect", &endpoint])
            .arg("--credentials")
            .arg(&keys)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap()
    };
    let mut agents = [node(&["agent", "--robot", "r1"]), node(&["agent", "--robot", "r2"])];
    let mut sim = node(&["sim"]);
    // The router last: the hosts need no start order (the clients wait for it).
    std::thread::sleep(Duration::from_millis(1500));
    // The file's fixed port is overridden here so that the test cannot collide with a router
    // already on 7447.
    let mut router = Command::new(exe())
        .args(["router", "--config"])
        .arg(deploy.join("one-host.json5"))
        .args(["--listen", &endpoint, "--security", "usrpwd", "--credentials"])
        .arg(&keys)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let sim_status = wait(&mut sim, "sim");
    let agent_status: Vec<_> = agents.iter_mut().map(|a| wait(a, "agent")).collect();
    let _ = router.kill();
    let _ = router.wait();
    let all_logs = || logs_in(&logs);
    assert!(sim_status.success() && agent_status.iter().all(|s| s.success()), "{}", all_logs());

    let report = Command::new(exe())
        .args(["report", "--config"])
        .arg(&config)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(report.status.success(), "{}", String::from_utf8_lossy(&report.stderr));
    let strip = |path: &std::path::Path| {
        let (header, rows) = read_csv(path);
        let drop = header.iter().position(|h| h == "iter_us").unwrap();
        rows.into_iter()
            .map(|mut r| {
                r.remove(drop);
                r
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(strip(&reference.out.join("log.csv")), strip(&out.join("log.csv")));
    assert!(out.join("report.md").exists() && out.join("plots/topology.png").exists());
}

#[test]
fn bad_zenoh_files_and_flags_are_clear_errors() {
    let dir = tempfile::TempDir::new().unwrap();
    let broken = dir.path().join("broken.json5");
    std::fs::write(&broken, "{ mode: \"router\", listen: { endpoints: [ }").unwrap();
    let missing = dir.path().join("missing.json5");
    let run = |args: &[&std::ffi::OsStr]| {
        let out = Command::new(exe()).args(args).output().unwrap();
        assert!(!out.status.success(), "{args:?} succeeded");
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let os = |s: &str| std::ffi::OsString::from(s);
    // A router with neither a file nor an endpoint, a broken file, a file that is not there.
    let err = run(&[&os("router")]);
    assert!(err.contains("give --listen ENDPOINT or --config FILE.json5"), "{err}");
    for file in [&broken, &missing] {
        let err = run(&[&os("router"), &os("--config"), file.as_os_str()]);
        assert!(
            err.contains("cannot read the Zenoh config") && err.contains(&*file.to_string_lossy()),
            "{err}"
        );
    }
    // A node with a broken file names it too.
    let config = dir.path().join("exp.toml");
    std::fs::write(&config, exp01_with(&[OPEN_BUS])).unwrap();
    let err = run(&[
        &os("sim"),
        &os("--config"),
        config.as_os_str(),
        &os("--out"),
        dir.path().as_os_str(),
        &os("--zenoh-config"),
        broken.as_os_str(),
    ]);
    assert!(err.contains("cannot read the Zenoh config") && err.contains("broken.json5"), "{err}");
    // An endpoint Zenoh cannot parse.
    let err = run(&[&os("router"), &os("--listen"), &os("carrier-pigeon/nowhere")]);
    assert!(err.contains("carrier-pigeon"), "{err}");
}
