use super::credentials::{self, Plan};
use super::layout::{self, Layout};
use super::rights::{access_control, rights};
use super::*;
use advswarm_experiment::Experiment;
use advswarm_experiment::security::SecurityMode;
use std::os::unix::fs::PermissionsExt;
use std::path::Path;

fn load(path: &str) -> Experiment {
    Experiment::load(&Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join(path))
        .expect("a shipped config loads")
}

/// The configs whose roles differ: no attack, a detection attack, an image attack, real-time
/// Tellos, seven robots.
const CONFIGS: &[&str] = &[
    "configs/paper/exp01.toml",
    "configs/paper/exp03.toml",
    "configs/attacks/linf16-noise.toml",
    "configs/scenarios/tello-virtual.toml",
    "configs/defences/staggered-biased.toml",
];

#[test]
fn role_names_round_trip_and_unknown_ones_are_refused() {
    let exp = load("configs/paper/exp01.toml");
    for role in Role::all(&exp) {
        assert_eq!(Role::parse(&role.user()).unwrap(), role);
    }
    assert_eq!(Role::all(&exp)[3].user(), "agent-r1");
    assert!(Role::parse("agent-").is_err());
    assert!(Role::parse("pilot").unwrap_err().to_string().contains("unknown role"));
}

#[test]
fn a_robot_puts_only_on_its_own_keys_and_nobody_else_on_them() {
    for path in CONFIGS {
        let exp = load(path);
        let swarm = format!("advswarm/{}/", exp.swarm());
        for robot in exp.robot_ids() {
            let mine = format!("{swarm}{robot}/");
            let r = rights(&exp, &Role::Agent(robot.clone())).unwrap();
            assert!(
                r.put.iter().any(|k| k.ends_with("/state")),
                "{path}: {robot} publishes its state"
            );
            for key in &r.put {
                assert!(key.starts_with(&mine), "{path}: {robot} may put on {key}");
                assert!(!key.contains('*'), "{path}: {robot}'s put {key} is a wildcard");
            }
            // Its own token in any run (credentials serve many runs), and no other.
            assert_eq!(r.token, [format!("{mine}alive/*")], "{path}: {robot}'s tokens");
            for other in Role::all(&exp).into_iter().filter(|o| *o != Role::Agent(robot.clone())) {
                for key in rights(&exp, &other).unwrap().put {
                    if other == Role::Router(None) {
                        continue; // routers forward everything
                    }
                    // The world's sensor keys are the simulator's; nobody else may speak as robot i.
                    let world = ["/camera", "/vio", "/detections", "/truth"];
                    let sim_world = other == Role::Sim && world.iter().any(|w| key.ends_with(w));
                    let attacked = other == Role::Attacker
                        && (key.ends_with("_attacked") || key.contains("/attack/"));
                    assert!(
                        !key.starts_with(&mine) || sim_world || attacked,
                        "{path}: {other} may put on {robot}'s key {key}"
                    );
                }
            }
        }
    }
}

#[test]
fn the_attacker_and_the_observer_are_confined() {
    for path in CONFIGS {
        let exp = load(path);
        let attacker = rights(&exp, &Role::Attacker).unwrap();
        for key in &attacker.put {
            assert!(
                key.ends_with("_attacked") || key.ends_with("/log"),
                "{path}: attacker puts {key}"
            );
            assert!(!key.ends_with("/cmd") && !key.ends_with("/state"));
        }
        assert_eq!(attacker.put.is_empty(), exp.attack_targets().is_empty(), "{path}");
        let observer = rights(&exp, &Role::Observer).unwrap();
        assert!(observer.put.is_empty() && observer.token.is_empty(), "{path}");
        assert_eq!(observer.subscribe, vec![format!("advswarm/{}/**", exp.swarm())]);
        // The simulator never commands nor speaks for a robot's estimate.
        for key in rights(&exp, &Role::Sim).unwrap().put {
            assert!(!key.ends_with("/cmd") && !key.ends_with("/state"), "{path}: sim puts {key}");
        }
    }
}

#[test]
fn the_access_control_section_denies_by_default_and_names_every_rule_it_uses() {
    let exp = load("configs/paper/exp03.toml");
    let acl = access_control(&exp).unwrap();
    assert_eq!(acl["enabled"], true);
    assert_eq!(acl["default_permission"], "deny");
    let ids: Vec<&str> =
        acl["rules"].as_array().unwrap().iter().map(|r| r["id"].as_str().unwrap()).collect();
    let subjects: Vec<&str> =
        acl["subjects"].as_array().unwrap().iter().map(|s| s["id"].as_str().unwrap()).collect();
    for p in acl["policies"].as_array().unwrap() {
        for r in p["rules"].as_array().unwrap() {
            assert!(ids.contains(&r.as_str().unwrap()), "policy {} names rule {r}", p["id"]);
        }
        for s in p["subjects"].as_array().unwrap() {
            assert!(subjects.contains(&s.as_str().unwrap()));
        }
    }
    let mut unique = ids.clone();
    unique.sort_unstable();
    unique.dedup();
    assert_eq!(unique.len(), ids.len(), "rule ids are unique");
    // r2's rule to put names its own state and not r1's.
    let put = acl["rules"].as_array().unwrap().iter().find(|r| r["id"] == "agent-r2-put").unwrap();
    let keys: Vec<&str> =
        put["key_exprs"].as_array().unwrap().iter().map(|k| k.as_str().unwrap()).collect();
    assert!(keys.contains(&"advswarm/paper/r2/state"));
    assert!(!keys.iter().any(|k| k.contains("/r1/")));
    // Zenoh itself accepts the section.
    let mut cfg = zenoh::Config::default();
    cfg.insert_json5("access_control", &acl.to_string()).expect("Zenoh parses our rules");
}

#[test]
fn made_credentials_pass_their_checks_and_keep_secrets_private() {
    let exp = load("configs/paper/exp01.toml");
    let dir = tempfile::tempdir().unwrap();
    let plan = Plan { days: 3, router_hosts: vec!["10.0.0.2".into()] };
    let m = credentials::make(&exp, dir.path(), &plan).unwrap();
    assert_eq!(m.roles.len(), 3 + 2 + 2);
    assert!(m.router_hosts.contains(&"10.0.0.2".to_owned()));
    let layout = Layout::new(dir.path());
    let day = 86_400;
    assert!((m.not_after_unix - m.created_unix - 3 * day).abs() <= 1);
    for role in Role::all(&exp) {
        for mode in [SecurityMode::Usrpwd, SecurityMode::Tls] {
            layout.check("paper", &role, mode).unwrap();
            assert!(layout.zenoh_config(&role, mode).is_file());
        }
        let cert = layout::read_cert(&layout.cert(&role)).unwrap();
        assert_eq!(cert.common_name, role.user());
        for secret in [layout.key(&role), layout.password(&role)] {
            let mode = std::fs::metadata(&secret).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o600, "{}", secret.display());
        }
    }
    // Every role's password, once, in the router's dictionary.
    let dictionary = std::fs::read_to_string(layout.dictionary()).unwrap();
    assert_eq!(dictionary.lines().count(), m.roles.len());
    let r1 = Role::parse("agent-r1").unwrap();
    assert!(dictionary.contains(&format!("agent-r1:{}", layout.read_password(&r1).unwrap())));
    // Refusals: another swarm, a role the experiment does not have, a certificate swapped in.
    assert!(
        layout.check("other", &r1, SecurityMode::Tls).unwrap_err().to_string().contains("swarm")
    );
    let stranger = Role::parse("agent-r9").unwrap();
    assert!(
        layout
            .check("paper", &stranger, SecurityMode::Tls)
            .unwrap_err()
            .to_string()
            .contains("no credentials")
    );
    std::fs::copy(layout.cert(&Role::Sim), layout.cert(&r1)).unwrap();
    let e = layout.check("paper", &r1, SecurityMode::Tls).unwrap_err().to_string();
    assert!(e.contains("\"sim\"'s, not role agent-r1's"), "{e}");
}

#[test]
fn an_expired_or_future_certificate_is_refused_with_its_name() {
    let facts =
        layout::CertFacts { common_name: "agent-r2".into(), not_before: 100, not_after: 200 };
    let p = Path::new("keys/agent-r2/cert.pem");
    assert!(facts.valid_at(150, p).is_ok());
    let e = facts.valid_at(260, p).unwrap_err().to_string();
    assert!(e.contains("agent-r2") && e.contains("expired 60 s ago"), "{e}");
    assert!(facts.valid_at(40, p).unwrap_err().to_string().contains("not valid for another 60 s"));
}

#[test]
fn role_configs_are_zenoh_configs() {
    let exp = load("configs/paper/exp01.toml");
    let dir = tempfile::tempdir().unwrap();
    credentials::make(&exp, dir.path(), &Plan { days: 1, router_hosts: Vec::new() }).unwrap();
    let layout = Layout::new(dir.path());
    for role in [Role::Router(None), Role::Agent(exp.robot_id(0).clone())] {
        for mode in [SecurityMode::Usrpwd, SecurityMode::Tls] {
            let path = layout.zenoh_config(&role, mode);
            zenoh::Config::from_file(&path)
                .unwrap_or_else(|e| panic!("{} is not a Zenoh config: {e}", path.display()));
        }
    }
    let router =
        zenoh_config::role_config(&layout, &Role::Router(None), SecurityMode::Tls).unwrap();
    assert_eq!(router["mode"], "router");
    assert_eq!(router["access_control"]["default_permission"], "deny");
    assert_eq!(router["transport"]["link"]["tls"]["enable_mtls"], true);
}

#[test]
fn tls_turns_tcp_endpoints_into_tls_and_leaves_sockets_alone() {
    assert_eq!(SecurityMode::Tls.endpoint("tcp/127.0.0.1:7447"), "tls/127.0.0.1:7447");
    assert_eq!(
        SecurityMode::Tls.endpoint("unixsock-stream//tmp/r.sock"),
        "unixsock-stream//tmp/r.sock"
    );
    assert_eq!(SecurityMode::Usrpwd.endpoint("tcp/127.0.0.1:7447"), "tcp/127.0.0.1:7447");
}

#[test]
fn the_tls_switch_reads_only_the_security_mode() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("e.toml");
    std::fs::write(&p, "[security]\nmode = \"tls\"\n").unwrap();
    assert!(file_wants_tls(&p));
    std::fs::write(&p, "[security]\nmode = \"usrpwd\"\n").unwrap();
    assert!(!file_wants_tls(&p));
    std::fs::write(&p, "not toml [").unwrap();
    assert!(!file_wants_tls(&p));
    assert!(!file_wants_tls(&dir.path().join("missing.toml")));
}

#[test]
fn a_secure_bus_refuses_peers_that_would_bypass_the_router() {
    let mut c = advswarm_experiment::ExperimentConfig::read(
        &Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join("configs/paper/exp01.toml"),
    )
    .unwrap();
    c.security.mode = SecurityMode::Tls;
    assert!(Experiment::from_config(c.clone()).is_ok());
    c.network.mode = advswarm_experiment::NetworkMode::Peer;
    let e = Experiment::from_config(c).unwrap_err().to_string();
    assert!(e.contains("security: mode = \"tls\" needs network.mode = \"client\""), "{e}");
}

#[test]
fn broken_credentials_files_are_clear_errors() {
    let exp = load("configs/paper/exp01.toml");
    let dir = tempfile::tempdir().unwrap();
    let bad = |plan: Plan| credentials::make(&exp, dir.path(), &plan).unwrap_err().to_string();
    assert!(bad(Plan { days: 0, router_hosts: vec![] }).contains("at least a day"));
    let e = format!(
        "{:#}",
        credentials::make(
            &exp,
            dir.path(),
            &Plan { days: 1, router_hosts: vec!["bad host!".into()] }
        )
        .unwrap_err()
    );
    assert!(e.contains("\"bad host!\" is neither an IP address nor a host name"), "{e}");
    for good in ["10.0.0.2", "::1", "site-a.example", "router1"] {
        let plan = Plan { days: 1, router_hosts: vec![good.into()] };
        credentials::make(&exp, dir.path(), &plan).unwrap_or_else(|e| panic!("{good}: {e:#}"));
    }
    credentials::make(&exp, dir.path(), &Plan { days: 1, router_hosts: vec![] }).unwrap();
    let layout = Layout::new(dir.path());
    let r1 = Role::parse("agent-r1").unwrap();
    // An emptied password, a certificate that is not one, a manifest that is not one.
    std::fs::write(layout.password(&r1), "\n").unwrap();
    let e = layout.check("paper", &r1, SecurityMode::Usrpwd).unwrap_err().to_string();
    assert!(e.contains("role agent-r1") && e.contains("is empty"), "{e}");
    std::fs::write(layout.cert(&Role::Sim), "not a certificate").unwrap();
    let e = layout.check("paper", &Role::Sim, SecurityMode::Tls).unwrap_err().to_string();
    assert!(e.contains("not a PEM certificate"), "{e}");
    std::fs::write(layout.access_control(), "{ not json").unwrap();
    let e = format!(
        "{:#}",
        zenoh_config::role_keys(&layout, &Role::Router(None), SecurityMode::Tls).unwrap_err()
    );
    assert!(e.contains("not an access-control section"), "{e}");
    std::fs::write(layout.manifest(), "[]").unwrap();
    let e = format!("{:#}", layout.check("paper", &Role::Sim, SecurityMode::Tls).unwrap_err());
    assert!(e.contains("is not a manifest"), "{e}");
}
