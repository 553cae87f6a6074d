use super::*;
use crate::stats::Gap;
use serde_json::json;

fn round_trip<T>(value: &T) -> T
where
    T: Serialize + serde::de::DeserializeOwned,
{
    let text = serde_json::to_string_pretty(value).unwrap();
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"))
}

fn agent() -> AgentStats {
    let mut dropped = DropCounts::default();
    dropped.count(DropReason::StaleTick, "advswarm/s/r1/state");
    let mut links = LinkStats { slow: 3, gone: 1, ..LinkStats::default() };
    links.left.insert("r1".into(), 2);
    links.gaps.push(Gap { robot: "r1".into(), resumed_at_s: 4.5, duration_s: 0.75 });
    AgentStats {
        robot: "r2".into(),
        ticks: 600,
        dropped_total: dropped.total(),
        dropped,
        boxes_rejected: advswarm_agent::rejection::Rejections {
            gated_out: 7,
            other_class: 600,
            ..Default::default()
        },
        neighbours_stale: 4,
        resilient: Some(ResilientStats {
            f: 1,
            ticks_trimmed: 5,
            values_trimmed: 9,
            graphs: vec![GraphGuarantee {
                from_tick: 0,
                robust: Guarantee::Fails,
                witness: Some([vec!["r1".into()], vec!["r2".into()]]),
            }],
        }),
        links,
        ticks_without_detections: 7,
        busy_ticks: 3,
        neighbour_latency_us: Some(Percentiles { p50: 120.0, p99: 900.0, samples: Some(599) }),
        peak_rss_mib: Some(41.5),
        stood_still: vec![StoodStill { at_tick: 300, for_s: 8.0, resumed_at_tick: 700 }],
        monitors: Some(MonitorStats {
            ticks: 590,
            first_tick: Some(10),
            ignored: 0,
            isolated: 4,
            monitors: vec![MonitorRecord {
                monitor: "sight".into(),
                about: Some("r1".into()),
                evaluated: 300,
                alarm_ticks: 40,
                threshold: Some(9.21),
                intervals: vec![[100, 140]],
            }],
        }),
        tello: Some(TelloStats {
            drone: "127.0.0.1:8889".into(),
            driver: json!({"sent": 5}),
            events: vec!["1.0 s: landing: stop".into()],
            landed: true,
            ..TelloStats::default()
        }),
        landed_because: None,
        perception: Some(DetectorStats {
            frames: 600,
            boxes_by_class: [(81, 590)].into(),
            frames_with_class: [(81, 580)].into(),
            median_detect_us: Some(2600),
            ..DetectorStats::default()
        }),
    }
}

#[test]
fn agent_stats_round_trip_with_the_keys_written_before() {
    let a = agent();
    assert_eq!(round_trip(&a), a);
    let v = serde_json::to_value(&a).unwrap();
    // The shape the json! map had: DropCounts nests its counts, class ids are string keys.
    assert_eq!(v["dropped"]["counts"]["stale_tick"], 1);
    assert_eq!(v["links"]["gaps"][0]["duration_s"], 0.75);
    assert_eq!(v["perception"]["boxes_by_class"]["81"], 590);
    assert_eq!(v["neighbour_latency_us"]["samples"], 599);
    assert!(v["landed_because"].is_null() && v.get("landed_because").is_some());
    // An agent of an earlier version, without the keys added since, still reads.
    let old: AgentStats = serde_json::from_value(json!({"robot": "r1", "ticks": 3})).unwrap();
    assert_eq!((old.robot.as_str(), old.ticks, old.perception), ("r1", 3, None));
    // A key of the wrong type is an error, not a default.
    assert!(serde_json::from_value::<AgentStats>(json!({"ticks": "many"})).is_err());
}

#[test]
fn sim_and_attacker_stats_round_trip() {
    let sim = SimStats {
        resends: 2,
        loop_s: 1.5,
        ticks_per_s: 400.0,
        perception: "detector".into(),
        virtual_tellos: Some(VirtualTelloStats {
            addresses: vec!["127.0.0.1:9000".into()],
            battery_at_exit: vec![87.5],
            video: vec![Some(VideoOutCounts { frames: 10, ..VideoOutCounts::default() }), None],
            ..VirtualTelloStats::default()
        }),
        ..SimStats::default()
    };
    assert_eq!(round_trip(&sim), sim);
    let v = serde_json::to_value(&sim).unwrap();
    assert!(v["tick_lateness_us"].is_null() && v["virtual_tellos"]["video"][1].is_null());

    let mut attacker = AttackerStats {
        messages: 600,
        per_message_us: Percentiles::of(&mut [3.0, 1.0, 2.0]),
        ..AttackerStats::default()
    };
    // Without image models there is no "camera" key at all.
    assert!(serde_json::to_value(&attacker).unwrap().get("camera").is_none());
    assert_eq!(round_trip(&attacker), attacker);
    attacker.camera = Some(AttackerCameraStats {
        frames: [(ImageAttackStatus::Attacked, 590)].into(),
        no_target: 3,
        ..AttackerCameraStats::default()
    });
    let v = serde_json::to_value(&attacker).unwrap();
    assert!(v["camera"]["per_frame_us"].is_null() && v["camera"].get("per_frame_us").is_some());
    assert_eq!(round_trip(&attacker), attacker);
}

#[test]
fn run_stats_keep_both_forms_of_the_run_block() {
    let launched = RunStats {
        run_id: Some(0xABCD_0001),
        wall_s: Some(12.5),
        outcome: Outcome::Completed,
        failures: Vec::new(),
        processes: Some(vec![ProcessStatus {
            process: "sim".into(),
            pid: 42,
            exit: Some("exit status: 0".into()),
            success: Some(true),
        }]),
        stats: ProcessStats {
            sim: Some(SimStats::default()),
            attacker: None,
            agents: [("r2".to_owned(), agent())].into(),
        },
        netlab: Some(None),
    };
    let v = serde_json::to_value(&launched).unwrap();
    assert!(v["netlab"].is_null() && v.get("netlab").is_some(), "{v}");
    let keys: Vec<&String> = v["stats"].as_object().unwrap().keys().collect();
    assert_eq!(keys, ["agent-r2", "sim"]);
    assert_eq!(v["stats"]["agent-r2"]["links"]["slow"], 3);
    assert_eq!(round_trip(&launched), launched);

    // `advswarm report`: only outcome and stats.
    let by_hand = RunStats { outcome: Outcome::ByHand, ..RunStats::default() };
    let v = serde_json::to_value(&by_hand).unwrap();
    let keys: Vec<&String> = v.as_object().unwrap().keys().collect();
    assert_eq!(keys, ["outcome", "stats"]);
    assert_eq!(round_trip(&by_hand), by_hand);

    // A failed run: the outcome a line of text, the failures as objects beside it.
    let failure = Failure::new(
        "agent-r2",
        Some(252),
        crate::outcome::Cause::Signal { signal: "SIGKILL".into() },
    );
    let failed = RunStats {
        outcome: Outcome::Failed(failure.clone()),
        failures: vec![failure],
        ..RunStats::default()
    };
    let v = serde_json::to_value(&failed).unwrap();
    assert_eq!(v["outcome"], "failed: agent-r2 died of SIGKILL at tick 252");
    assert_eq!(
        (&v["failures"][0]["tick"], &v["failures"][0]["cause"]["kind"]),
        (&json!(252), &json!("signal"))
    );
    assert_eq!(round_trip(&failed), failed);
    // The run block of an earlier version: a free-form outcome, no failures key.
    let old: RunStats =
        serde_json::from_value(json!({"outcome": "interrupted", "stats": {}})).unwrap();
    assert_eq!((old.outcome, old.failures), (Outcome::Other("interrupted".into()), vec![]));

    // A stats file of a process nobody knows is an error that names it.
    let err = serde_json::from_value::<RunStats>(json!({"stats": {"mystery": {}}}))
        .unwrap_err()
        .to_string();
    assert!(err.contains("mystery"), "{err}");
}

#[test]
fn wmsr_s_guarantee_is_planned_per_graph_of_sigma() {
    let load = |rel: &str| {
        let path = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
            .join("configs")
            .join(rel);
        crate::Experiment::load(&path).expect("config")
    };
    // The paper's two robots: f = 1 trims the only neighbour, no guarantee.
    let two = ResilientStats::plan(&load("paper/exp01.toml"), 1);
    assert_eq!(two.graphs.len(), 1);
    assert_eq!(two.graphs[0].robust, Guarantee::Fails);
    let witness = two.graphs[0].witness.clone().expect("a witness");
    assert_eq!([witness[0].len(), witness[1].len()], [1, 1], "{witness:?}");
    // K7 keeps it for f = 1 (it is (4, 4)-robust), not for f = 4.
    let seven = load("defences/seven-honest-wmsr.toml");
    assert_eq!(ResilientStats::plan(&seven, 1).graphs[0].robust, Guarantee::Holds);
    assert_eq!(ResilientStats::plan(&seven, 4).graphs[0].robust, Guarantee::Fails);
}
