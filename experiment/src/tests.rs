//! Loading and planning experiments: the shipped files, σ(t) in both clock modes, and configs
//! that must be refused at load with the field named.

use super::*;
use std::path::PathBuf;

fn config_path(rel: &str) -> PathBuf {
    Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join("configs").join(rel)
}

/// Every experiment file we ship loads and validates, and its σ(t) resolves.
#[test]
fn every_shipped_experiment_loads() {
    let root = config_path("");
    let mut n = 0;
    for dir in ["paper", "scenarios", "bench", "topology", "defences", "defences/compare", "agents"]
    {
        for entry in std::fs::read_dir(root.join(dir)).expect("configs dir") {
            let path = entry.expect("entry").path();
            if path.extension().is_some_and(|e| e == "toml") {
                let exp = Experiment::load(&path).unwrap_or_else(|e| panic!("{e:#}"));
                assert!(!exp.schedule().segments().is_empty(), "{}", path.display());
                assert_eq!(exp.robot_ids().len(), exp.robots.len(), "{}", path.display());
                n += 1;
            }
        }
    }
    assert!(n >= 16 + 4 + 6 + 9, "{n} files");
}

/// W-MSR with f = 1 on the paper's two robots would trim the only neighbour each has: refused
/// at load, naming the graph and the sets that show it, unless asked for without the guarantee.
#[test]
fn wmsr_is_refused_where_the_graph_cannot_carry_it() {
    let text = std::fs::read_to_string(config_path("paper/exp01.toml")).expect("exp01");
    let with = |resilient: &str| {
        let mut c: ExperimentConfig = toml::from_str(&text).expect("exp01 parses");
        c.coordination.resilient = Some(
            toml::from_str::<toml::Table>(resilient)
                .map(|t| t["r"].clone().try_into().expect("a resilient config"))
                .expect("toml"),
        );
        Experiment::from_config(c)
    };
    let e = with("r = { method = \"wmsr\", f = 1 }").expect_err("refused");
    let said = format!("{e:#}");
    assert!(said.contains("coordination.resilient: W-MSR with f = 1 holds only on (2, 2)-robust graphs, and the graph from tick 0 is not"), "{said}");
    assert!(said.contains("{r1}") && said.contains("{r2}"), "{said}");
    assert!(with("r = { method = \"wmsr\", f = 1, unguaranteed = true }").is_ok());
    assert!(with("r = { method = \"wmsr\", f = 0 }").is_ok(), "f = 0 needs (1, 1)");
}

/// The topology lab's geometric scenarios cut links by distance; the others have no medium.
#[test]
fn the_topology_scenarios_have_the_medium_they_say() {
    for n in [10, 50, 100] {
        let geometric =
            Experiment::load(&config_path(&format!("topology/geometric{n}.toml"))).expect("loads");
        assert_eq!(geometric.robots.len(), n);
        let plan = geometric.link_plan().expect("a range law");
        assert!(plan.needs_positions());
        let ring =
            Experiment::load(&config_path(&format!("topology/ring{n}.toml"))).expect("loads");
        assert!(ring.link_plan().is_none());
        assert!(ring.schedule().segments()[0].graph.lambda2() > 0.0, "ring{n} is connected");
    }
}

#[test]
fn switch_times_become_ticks_of_the_clock_mode() {
    let exp = Experiment::load(&config_path("scenarios/five-drone-switching.toml")).expect("loads");
    let ticks = |exp: &Experiment| -> Vec<u64> {
        exp.schedule().segments().iter().map(|s| s.from_tick).collect()
    };
    // Lockstep T_s = 0.035 s: 8 s is tick 229 (228.57 rounded).
    assert_eq!(ticks(&exp), vec![0, 229, 457, 686, 914]);
    // Realtime at 50 Hz: 8 s is tick 400.
    let mut config = exp.into_config();
    config.experiment.clock = ClockKind::Realtime;
    let exp = Experiment::from_config(config).expect("plans");
    assert_eq!(ticks(&exp), vec![0, 400, 800, 1200, 1600]);
}

/// The attacker declares itself on the bus as `attacker`: no robot may take that name.
#[test]
fn a_robot_named_like_the_attacker_is_refused() {
    let mut config = ExperimentConfig::read(&config_path("paper/exp03.toml")).expect("reads");
    assert!(config.attack.is_some(), "exp03 has an [attack]");
    assert_eq!(config.robots[0].name, "r1", "r1 is no target");
    config.robots[0].name = ATTACKER_NAME.into();
    let err = format!("{:#}", Experiment::from_config(config).expect_err("refused"));
    assert!(err.contains("robots[0].name") && err.contains("\"attacker\""), "{err}");
}

/// Direct mode: drones at one address are told apart by their interfaces, which must differ.
#[test]
fn drones_at_one_address_need_an_interface_each() {
    let config =
        ExperimentConfig::read(&config_path("flight/two-tellos-virtual.toml")).expect("reads");
    assert_eq!(config.robots[0].tello, config.robots[1].tello, "both at 192.168.10.1");
    Experiment::from_config(config.clone()).expect("one interface each: loads");
    let refused =
        |c: ExperimentConfig| format!("{:#}", Experiment::from_config(c).expect_err("refused"));
    let mut same = config.clone();
    same.robots[1].interface = same.robots[0].interface.clone();
    let err = refused(same);
    assert!(err.contains("robots[1].tello") && err.contains("on wl-r1"), "{err}");
    let mut one_without = config.clone();
    one_without.robots[0].interface = None;
    let err = refused(one_without);
    assert!(err.contains("robots[1].tello") && err.contains("interface"), "{err}");
    let mut bad = config.clone();
    bad.robots[0].interface = Some("wlan/1".into());
    assert!(refused(bad).contains("robots[0].interface"));
    let mut long = config;
    long.robots[0].interface = Some("a-very-long-interface".into());
    assert!(refused(long).contains("1 to 15 characters"));
}

/// A bad adjacency is an error at load, never a silent complete graph.
#[test]
fn an_invalid_adjacency_fails_at_load() {
    let mut config = ExperimentConfig::read(&config_path("paper/exp01.toml")).expect("reads");
    config.topology.adjacency = vec![vec![0.0, 1.0]];
    let err = format!("{:#}", Experiment::from_config(config.clone()).expect_err("refused"));
    assert!(err.contains("topology.adjacency"), "{err}");
    config.topology.adjacency = vec![vec![0.0, 1.0], vec![-1.0, 0.0]];
    let err = format!("{:#}", Experiment::from_config(config).expect_err("refused"));
    assert!(err.contains("topology.adjacency"), "{err}");
}

/// A mode serde refuses is named by its path, in `[network]` and `[network.comm]` alike.
#[test]
fn a_bad_network_mode_names_its_field() {
    let text = std::fs::read_to_string(config_path("paper/exp01.toml")).expect("exp01.toml");
    assert!(text.contains("mode = \"client\""), "exp01 sets network.mode");
    let bad = text.replacen("mode = \"client\"", "mode = \"router\"", 1);
    let err = format!("{:#}", config::parse_toml::<ExperimentConfig>(&bad).expect_err("bad"));
    assert!(err.contains("network.mode") && err.contains("router"), "{err}");
    let comm = format!("{text}\n[network.comm]\nmode = \"router\"\n");
    // exp01 has no [network.comm] yet, so appending one is a valid table.
    let err = format!("{:#}", config::parse_toml::<ExperimentConfig>(&comm).expect_err("bad"));
    assert!(err.contains("network.comm.mode"), "{err}");
    let good = config::parse_toml::<ExperimentConfig>(&text).expect("parses");
    assert_eq!(good.network.mode, NetworkMode::Client);
}

/// One change to a valid config and the words its refusal must hold.
type Case = (&'static str, fn(&mut ExperimentConfig), &'static [&'static str]);

/// One bad value per section and per kind of field — a huge duration, a negative angle, a
/// probability of 7, a zero rate, a zero count, a NaN — is refused at plan time, and the error
/// chain names the field's path (the section, then the field below it).
#[test]
fn every_section_refuses_out_of_range_values_naming_the_field() {
    let cases: &[Case] = &[
        // [experiment]
        ("zero count", |c| c.experiment.ticks = 0, &["experiment.ticks"]),
        ("huge duration", |c| c.experiment.dt_s = 1e300, &["experiment.dt_s", "1e300"]),
        ("zero rate", |c| c.experiment.rate_hz = 0.0, &["experiment.rate_hz"]),
        ("negative time", |c| c.experiment.rms_from_s = -1.0, &["experiment.rms_from_s"]),
        // [agent]
        (
            "huge duration",
            |c| c.agent.neighbour_timeout_s = 1e300,
            &["agent.neighbour_timeout_s must be in (0, 86400] s, got 1e300"],
        ),
        ("NaN", |c| c.agent.stall_timeout_s = f64::NAN, &["agent.stall_timeout_s", "NaN"]),
        ("zero duration", |c| c.agent.detections_grace_s = 0.0, &["agent.detections_grace_s"]),
        // [network]
        ("huge lease", |c| c.network.lease_ms = Some(u64::MAX), &["network.lease_ms"]),
        // [estimator]
        ("NaN", |c| c.estimator.filter.q_pos = f64::NAN, &["estimator.filter.q_pos"]),
        ("huge duration", |c| c.estimator.filter.min_dt = 1e300, &["estimator.filter.min_dt"]),
        ("zero count", |c| c.estimator.gate.max_candidates = 0, &["estimator.gate.max_candidates"]),
        (
            "angle",
            |c| c.estimator.camera.pitch_down_deg = 200.0,
            &["estimator.camera.pitch_down_deg"],
        ),
        ("zero", |c| c.estimator.localization.eps_low = 0.0, &["estimator.localization.eps_low"]),
        // [coordination]
        (
            "negative angle",
            |c| c.coordination.saturation.max_abs_rad = -0.1,
            &["coordination.saturation.max_abs_rad"],
        ),
        (
            "a right angle",
            |c| c.coordination.saturation.max_abs_rad = std::f64::consts::FRAC_PI_2,
            &["coordination.saturation.max_abs_rad"],
        ),
        ("negative gain", |c| c.coordination.gains.alpha = -1.0, &["coordination.gains.alpha"]),
        (
            "zero count",
            |c| c.coordination.reference.period_iterations = 0.0,
            &["coordination.reference.period_iterations"],
        ),
        (
            "zero scale",
            |c| c.coordination.rc.percent_per_degree = 0.0,
            &["coordination.rc.percent_per_degree"],
        ),
        (
            "huge duration",
            |c| c.coordination.altitude.derivative_filter_tau_s = 1e300,
            &["coordination.altitude.derivative_filter_tau_s"],
        ),
        // [world]
        ("probability of 7", |c| c.world.oracle.p_detect = 7.0, &["world", "oracle.p_detect"]),
        (
            "negative angle",
            |c| c.world.dynamics.max_tilt_deg = -5.0,
            &["world", "dynamics.max_tilt_deg"],
        ),
        ("huge duration", |c| c.world.wind.gust_tau = 1e300, &["world", "wind.gust_tau"]),
        ("NaN", |c| c.world.vio.velocity_sigma = f64::NAN, &["world", "vio.velocity_sigma"]),
        // [perception]
        ("zero count", |c| c.perception.jpeg_quality = 0, &["perception.jpeg_quality"]),
        (
            "probability of 7",
            |c| c.perception.detector.nms.conf_threshold = 7.0,
            &["perception.detector.nms.conf_threshold"],
        ),
        (
            "fraction of 7",
            |c| c.perception.render.min_visible = 7.0,
            &["perception.render.min_visible"],
        ),
        // [attack]
        (
            "probability of 7",
            |c| {
                c.attack = Some(AttackConfig {
                    targets: vec!["r2".into()],
                    latency: Some(advswarm_attacker::LatencyConfig {
                        delay: None,
                        drop_p: 7.0,
                        window: None,
                    }),
                    ..Default::default()
                })
            },
            &["attack", "attack.latency.drop_p"],
        ),
        (
            "huge delay",
            |c| {
                c.attack = Some(AttackConfig {
                    targets: vec!["r2".into()],
                    latency: Some(advswarm_attacker::LatencyConfig {
                        delay: Some(advswarm_attacker::DelayModel::Fixed { s: 1e300 }),
                        drop_p: 0.0,
                        window: None,
                    }),
                    ..Default::default()
                })
            },
            &["attack.latency.delay.s"],
        ),
        // [tello]
        (
            "huge duration",
            |c| {
                let mut t = tello::TelloSection::default();
                t.safety.state_timeout_s = 1e300;
                c.tello = Some(t)
            },
            &["tello.state_timeout_s"],
        ),
        (
            "zero rate",
            |c| {
                let mut t = tello::TelloSection::default();
                t.link.rc_hz = 0.0;
                c.tello = Some(t)
            },
            &["tello.rc_hz"],
        ),
        // [netlab]
        (
            "huge duration",
            |c| {
                let lab = "[netlab]\nrouters = [{ name = \"a\" }]\n\
                    hosts = [{ name = \"r1\", router = \"a\" }, { name = \"r2\", router = \"a\" }]\n\
                    faults = [{ at_s = 1.0, router = \"a\", down_s = 1e300 }]\n";
                c.netlab = Some(netlab::LabSpec::from_toml(lab).expect("a lab"));
            },
            &["netlab.faults[0].down_s"],
        ),
    ];
    let base = ExperimentConfig::read(&config_path("paper/exp01.toml")).expect("reads");
    Experiment::from_config(base.clone()).expect("exp01 itself is valid");
    for (kind, edit, words) in cases {
        let mut config = base.clone();
        edit(&mut config);
        let err = match Experiment::from_config(config) {
            Ok(_) => panic!("{kind} {words:?}: accepted"),
            Err(e) => format!("{e:#}"),
        };
        for w in *words {
            assert!(err.contains(w), "{kind}: {err:?} does not name {w:?}");
        }
    }
}

/// The readings of the paper's ambiguities (docs/fidelity.md) are closed sets: a value outside
/// them is named by its path, never taken for the default.
#[test]
fn a_bad_initiation_association_or_noise_scale_names_its_field() {
    let text = std::fs::read_to_string(config_path("paper/exp16.toml")).expect("exp16.toml");
    for (from, to, field) in [
        ("init = \"prior\"", "init = \"last_detection\"", "estimator.init"),
        ("association = \"nearest\"", "association = \"furthest\"", "estimator.gate.association"),
        ("noise_scale = \"coordinate\"", "noise_scale = \"image\"", "attack.spurious.noise_scale"),
    ] {
        assert!(text.contains(from), "exp16 sets {field}");
        let bad = text.replacen(from, to, 1);
        let err = format!("{:#}", config::parse_toml::<ExperimentConfig>(&bad).expect_err("bad"));
        assert!(err.contains(field), "{field}: {err}");
    }
}

#[test]
fn the_loop_timing_models_are_lockstep_only_and_bounded() {
    let text = std::fs::read_to_string(config_path("paper/exp13.toml")).expect("exp13.toml");
    let jitter = "dt_jitter = { kind = \"uniform\", min_s = 0.03, max_s = 0.04 }\n";
    let with = |edits: &[(&str, &str)]| -> anyhow::Result<Experiment> {
        let mut t = text.clone();
        for (from, to) in edits {
            assert!(t.contains(from), "{from}");
            t = t.replacen(from, to, 1);
        }
        Experiment::from_config(config::parse_toml::<ExperimentConfig>(&t)?)
    };
    let err = |edits: &[(&str, &str)]| format!("{:#}", with(edits).expect_err("refused"));
    let dt = "dt_s = 0.035 ";
    let jittered = format!("{jitter}{dt}");
    // Accepted in lockstep; the plan's clock is drawn from the run's seed.
    let exp = with(&[(dt, &jittered)]).expect("a jittered lockstep run");
    let other = exp.clone().with_seed(9);
    assert!(exp.lockstep_clock().is_jittered());
    assert_ne!(exp.lockstep_stamp_ns(10), other.lockstep_stamp_ns(10));
    assert_eq!(exp.clone().with_seed(1).lockstep_stamp_ns(10), exp.lockstep_stamp_ns(10));
    let realtime = [("clock = \"lockstep\"", "clock = \"realtime\"")];
    let e = err(&[realtime[0], (dt, &jittered)]);
    assert!(e.contains("experiment.dt_jitter: lockstep only"), "{e}");
    let e = err(&[(dt, &jittered), ("ticks = 1000 ", "ticks = 2000000 ")]);
    assert!(e.contains("experiment.ticks (with dt_jitter)"), "{e}");
    let bad = "dt_jitter = { kind = \"uniform\", min_s = 0.03, max_s = 1e9 }\n";
    let e = err(&[(dt, &format!("{bad}{dt}"))]);
    assert!(e.contains("experiment.dt_jitter.max_s"), "{e}");
    let overload = ("overload_s_per_box = 0.0 ", "overload_s_per_box = 0.0006 ");
    with(&[overload]).expect("overload in lockstep");
    let e = err(&[realtime[0], overload]);
    assert!(e.contains("agent.overload_s_per_box: lockstep only"), "{e}");
    let e = err(&[("overload_s_per_box = 0.0 ", "overload_s_per_box = -1.0 ")]);
    assert!(e.contains("agent.overload_s_per_box"), "{e}");
}

#[test]
fn camera_paced_robots_may_end_a_second_short_of_the_stop_and_others_a_tick() {
    let every_tick = Experiment::load(&config_path("paper/exp01.toml")).expect("loads");
    assert_eq!((every_tick.frame_ticks(), every_tick.end_slack_ticks()), (1, 1));
    // 30 fps video on a 50 Hz clock: three frames are 5 ticks, one second is 50.
    let flight = Experiment::load(&config_path("flight/two-tellos-loopback.toml")).expect("loads");
    assert_eq!((flight.frame_ticks(), flight.end_slack_ticks()), (5, 50));
}

#[test]
fn robots_share_a_process_only_where_no_robot_needs_its_own() {
    let load = |rel: &str, per: &str| {
        let text = std::fs::read_to_string(config_path(rel)).expect("a shipped config");
        let edited =
            text.replacen("robots_per_process = 1 ", &format!("robots_per_process = {per} "), 1);
        assert!(text.contains("robots_per_process = 1 "), "{rel} sets robots_per_process");
        config::parse_toml::<ExperimentConfig>(&edited).and_then(Experiment::from_config)
    };
    let exp = load("topology/ring10.toml", "4").expect("ring10, 4 robots a process");
    assert_eq!(exp.agent_processes(), [vec![0, 1, 2, 3], vec![4, 5, 6, 7], vec![8, 9]]);
    let exp = load("topology/ring10.toml", "1").expect("one a process");
    assert_eq!(exp.agent_processes().len(), 10);
    for (rel, per, field) in [
        ("topology/ring10.toml", "0", "agent.robots_per_process = 0"),
        ("topology/ring10.toml", "1001", "agent.robots_per_process = 1001"),
        ("scenarios/tello-virtual.toml", "2", "with [tello]"),
        ("scenarios/two-sites-partition-netlab.toml", "2", "with [netlab]"),
    ] {
        let e = format!("{:#}", load(rel, per).expect_err("refused"));
        assert!(e.contains(field), "{rel}: {e}");
    }
}

#[test]
fn faults_that_need_what_the_run_lacks_are_refused_naming_the_entry() {
    let text = std::fs::read_to_string(config_path("topology/ring10.toml")).expect("ring10");
    let load = |more: &str| {
        let t = format!("{text}\n{more}");
        config::parse_toml::<ExperimentConfig>(&t).and_then(Experiment::from_config)
    };
    let restart =
        "[[faults]]\nkind = \"restart_router\"\nrouter = \"a\"\nfrom_s = 1.0\nfor_s = 1.0\n";
    let e = format!("{:#}", load(restart).expect_err("no lab"));
    assert!(e.contains("faults[0].router") && e.contains("no [netlab] router"), "{e}");
    let crash = "[[faults]]\nkind = \"crash\"\nrobot = \"r2\"\nfrom_s = 1.0\n";
    load(crash).expect("a lockstep crash");
    let skew =
        "[[faults]]\nkind = \"skew\"\nrobot = \"r2\"\noffset_s = 6.0\nfrom_s = 1.0\nfor_s = 1.0\n";
    let e = format!("{:#}", load(skew).expect_err("a lockstep skew"));
    assert!(e.contains("faults[0]: skew[0] is for simulated realtime runs"), "{e}");
    let hosted_realtime = text
        .replacen("robots_per_process = 1 ", "robots_per_process = 2 ", 1)
        .replacen("clock = \"lockstep\"", "clock = \"realtime\"", 1);
    let t = format!("{hosted_realtime}\n{crash}");
    let e = format!(
        "{:#}",
        config::parse_toml::<ExperimentConfig>(&t)
            .and_then(Experiment::from_config)
            .expect_err("a realtime crash of a shared process")
    );
    assert!(e.contains("faults[0]: crash[0] in realtime"), "{e}");
}

#[test]
fn a_robots_agent_is_builtin_a_command_or_external_and_refused_where_only_ours_will_do() {
    use crate::robots::AgentProgram;
    let with_r2 = |rel: &str, line: &str, more: &str| {
        let text = std::fs::read_to_string(config_path(rel)).expect("a shipped config");
        let r2 = format!("offset = [-0.9, 0.0]\n{line}\n");
        assert_eq!(text.matches("offset = [-0.9, 0.0]\n").count(), 1, "{rel}");
        let t = format!("{}\n{more}", text.replacen("offset = [-0.9, 0.0]\n", &r2, 1));
        config::parse_toml::<ExperimentConfig>(&t).and_then(Experiment::from_config)
    };
    let exp = Experiment::load(&config_path("agents/exp01-python-agent.toml")).expect("loads");
    let program =
        AgentProgram::Command(vec![".venv/bin/python".into(), "examples/python/agent.py".into()]);
    assert_eq!(exp.robots[1].agent, program);
    assert!(exp.robots[0].agent.is_builtin());
    // The robot of another program is in no built-in process.
    assert_eq!(exp.agent_processes(), [vec![0]]);
    assert_eq!(exp.outside_agents().map(|(i, _)| i).collect::<Vec<_>>(), [1]);
    let exp = with_r2("paper/exp01.toml", "agent = \"external\"", "").expect("external");
    assert_eq!(exp.robots[1].agent, AgentProgram::External);
    let exp = with_r2("paper/exp01.toml", "agent = \"builtin\"", "").expect("builtin");
    assert_eq!(exp.agent_processes(), [vec![0], vec![1]]);
    for (line, more, says) in [
        ("agent = \"python\"", "", "agent = \"python\": expected \"builtin\", \"external\""),
        ("agent = { command = [] }", "", "robots[1].agent: the command is empty"),
        ("agent = { command = [\"a\"], env = 1 }", "", "agent: expected \"builtin\""),
        ("agent = 3", "", "agent: expected"),
        (
            "agent = \"external\"",
            "[[faults]]\nkind = \"crash\"\nrobot = \"r1\"\nfrom_s = 1.0\n",
            "robots[1].agent = external: [[faults]] are carried out by the built-in agents",
        ),
        (
            "agent = { command = [\"x\"] }",
            "[attack]\ntargets = []\n[attack.compromised]\nrobot = \"r2\"\nlie = { kind = \"bias\", offset_m = [1.5, 0.0] }\n",
            "[attack.compromised] makes r2 lie",
        ),
    ] {
        let e = format!("{:#}", with_r2("paper/exp01.toml", line, more).expect_err(line));
        assert!(e.contains(says), "{line}: {e}");
    }
    let e = with_r2("flight/two-tellos-loopback.toml", "agent = \"external\"", "")
        .expect_err("a flight");
    assert!(format!("{e:#}").contains("with [tello]"), "{e:#}");
}
