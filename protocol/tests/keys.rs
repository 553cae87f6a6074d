//! Key building and parsing: round-trips (proptest), exact strings, rejections, selectors, names.

mod common;

use advswarm_protocol::*;
use common::*;
use proptest::prelude::*;

/// Any of our concrete keys.
pub fn any_key() -> impl Strategy<Value = Key> {
    (swarm_name(), robot_id(), prop::sample::select(Topic::ALL.to_vec()), any::<u64>()).prop_map(
        |(s, r, t, run)| {
            if t == Topic::Alive {
                Key::alive(s, r, run)
            } else if t.is_per_robot() {
                Key::per_robot(s, r, t).unwrap()
            } else {
                Key::swarm_wide(s, t).unwrap()
            }
        },
    )
}

proptest! {
    #[test]
    fn key_roundtrip(k in any_key()) {
        let s = k.to_string();
        prop_assert_eq!(Key::parse(&s), Ok(k.clone()));
        prop_assert_eq!(s.parse::<Key>(), Ok(k));
    }

    /// Parsing arbitrary strings never panics, and whatever parses prints back identically.
    #[test]
    fn parse_any_string(s in "(advswarm/)?[a-z*$/_-]{0,12}(/[a-zA-Z0-9*]{0,6}){0,4}") {
        if let Ok(k) = Key::parse(&s) {
            prop_assert_eq!(k.to_string(), s);
        }
    }

    #[test]
    fn names_roundtrip(n in name()) {
        prop_assert_eq!(RobotId::new(n.clone()).unwrap().into_string(), n.clone());
        prop_assert_eq!(SwarmName::new(n.clone()).unwrap().to_string(), n);
    }

    #[test]
    fn bad_chars_are_refused(prefix in "[a-z]{0,5}", bad in "[^A-Za-z0-9_-]", suffix in "[a-z]{0,5}") {
        let s = format!("{prefix}{bad}{suffix}");
        let is_bad_char = matches!(RobotId::new(&s), Err(NameError::BadChar { .. }));
        prop_assert!(is_bad_char);
        let is_bad_char = matches!(SwarmName::new(&s), Err(NameError::BadChar { .. }));
        prop_assert!(is_bad_char);
    }

    /// Our own `matches` agrees with the shape of the selector strings.
    #[test]
    fn every_robot_matches_only_its_topic(k in any_key()) {
        let swarm = k.swarm().clone();
        for t in Topic::ALL.into_iter().filter(|t| t.is_per_robot()) {
            let sel = Selector::every_robot(swarm.clone(), t).unwrap();
            prop_assert_eq!(sel.matches(&k), k.topic() == t);
        }
        prop_assert!(Selector::swarm(swarm.clone()).matches(&k));
        prop_assert!(Selector::everything().matches(&k));
        prop_assert!(Selector::key(k.clone()).matches(&k));
        if let Some(r) = k.robot() {
            let tokens = matches!(k.topic(), Topic::AttackLog | Topic::Alive);
            prop_assert_eq!(Selector::robot(swarm.clone(), r.clone()).matches(&k), !tokens);
            prop_assert_eq!(
                Selector::alive_of(swarm.clone(), r.clone()).matches(&k),
                k.topic() == Topic::Alive
            );
        }
        if let Some(run) = k.run() {
            prop_assert!(Selector::alive_in_run(swarm.clone(), run).matches(&k));
            prop_assert!(!Selector::alive_in_run(swarm, run ^ 1).matches(&k));
        }
    }
}

#[test]
fn exact_key_strings() {
    let s = swarm();
    let r = rid("tello-2");
    let cases = [
        (Key::clock(s.clone()), "advswarm/lab/clock"),
        (Key::topology(s.clone()), "advswarm/lab/topology"),
        (Key::attack_log(s.clone(), r.clone()), "advswarm/lab/attack/tello-2/log"),
        (Key::alive(s.clone(), r.clone(), 42), "advswarm/lab/tello-2/alive/42"),
        (Key::alive(s.clone(), r.clone(), 0), "advswarm/lab/tello-2/alive/0"),
        (
            Key::per_robot(s.clone(), r.clone(), Topic::Camera).unwrap(),
            "advswarm/lab/tello-2/camera",
        ),
        (
            Key::per_robot(s.clone(), r.clone(), Topic::Detections).unwrap(),
            "advswarm/lab/tello-2/detections",
        ),
        (Key::per_robot(s.clone(), r.clone(), Topic::Vio).unwrap(), "advswarm/lab/tello-2/vio"),
        (Key::per_robot(s.clone(), r.clone(), Topic::State).unwrap(), "advswarm/lab/tello-2/state"),
        (Key::per_robot(s.clone(), r.clone(), Topic::Cmd).unwrap(), "advswarm/lab/tello-2/cmd"),
        (Key::per_robot(s.clone(), r.clone(), Topic::Truth).unwrap(), "advswarm/lab/tello-2/truth"),
        (
            Key::per_robot(s.clone(), r.clone(), Topic::Telemetry).unwrap(),
            "advswarm/lab/tello-2/telemetry",
        ),
    ];
    for (k, want) in cases {
        assert_eq!(k.to_string(), want);
        assert_eq!(Key::parse(want).unwrap(), k);
    }
    let k = Key::parse("advswarm/lab/tello-2/state").unwrap();
    assert_eq!(k.swarm().as_str(), "lab");
    assert_eq!(k.robot().map(RobotId::as_str), Some("tello-2"));
    assert_eq!(k.topic(), Topic::State);
    assert_eq!(Key::parse("advswarm/lab/clock").unwrap().robot(), None);
    // A token names its run, in decimal, once: the old unscoped key is no key of ours.
    assert_eq!(Key::parse("advswarm/lab/r1/alive/7").unwrap().run(), Some(7));
    assert_eq!(Key::parse("advswarm/lab/r1/state").unwrap().run(), None);
    for bad in [
        "advswarm/lab/r1/alive",
        "advswarm/lab/r1/alive/07",
        "advswarm/lab/r1/alive/x",
        "advswarm/lab/r1/alive/18446744073709551616",
        "advswarm/lab/r1/alive/1/2",
    ] {
        assert!(Key::parse(bad).is_err(), "{bad}");
    }
}

#[test]
fn selector_strings() {
    let s = swarm();
    assert_eq!(
        Selector::every_robot(s.clone(), Topic::State).unwrap().to_string(),
        "advswarm/lab/*/state"
    );
    assert_eq!(
        Selector::every_robot(s.clone(), Topic::Alive).unwrap().to_string(),
        "advswarm/lab/*/alive/*"
    );
    assert_eq!(Selector::alive_in_run(s.clone(), 9).to_string(), "advswarm/lab/*/alive/9");
    assert_eq!(Selector::alive_of(s.clone(), rid("r1")).to_string(), "advswarm/lab/r1/alive/*");
    assert_eq!(
        Selector::every_robot(s.clone(), Topic::AttackLog).unwrap().to_string(),
        "advswarm/lab/attack/*/log"
    );
    assert_eq!(Selector::robot(s.clone(), rid("r1")).to_string(), "advswarm/lab/r1/*");
    assert_eq!(Selector::swarm(s.clone()).to_string(), "advswarm/lab/**");
    assert_eq!(Selector::everything().to_string(), "advswarm/**");
    assert_eq!(Selector::key(Key::clock(s.clone())).to_string(), "advswarm/lab/clock");
    assert!(matches!(
        Selector::every_robot(s, Topic::Clock),
        Err(KeyError::WrongScope { topic: Topic::Clock, per_robot: false })
    ));
}

/// A key string and the check its parse error must pass.
type RejectionCase = (&'static str, fn(&KeyError) -> bool);

#[test]
fn key_rejections() {
    use KeyError::*;
    let cases: &[RejectionCase] = &[
        ("", |e| matches!(e, EmptySegment(_))),
        ("advswarm//clock", |e| matches!(e, EmptySegment(_))),
        ("advswarm/lab/clock/", |e| matches!(e, EmptySegment(_))),
        ("/advswarm/lab/clock", |e| matches!(e, EmptySegment(_))),
        ("advswarm/lab/r1//state", |e| matches!(e, EmptySegment(_))),
        ("other/lab/clock", |e| matches!(e, WrongPrefix(_))),
        ("Advswarm/lab/clock", |e| matches!(e, WrongPrefix(_))),
        ("advswarm", |e| matches!(e, UnknownTopic(_))),
        ("advswarm/lab", |e| matches!(e, UnknownTopic(_))),
        ("advswarm/lab/weather", |e| matches!(e, UnknownTopic(_))),
        ("advswarm/lab/r1/pose", |e| matches!(e, UnknownTopic(_))),
        ("advswarm/lab/r1/log", |e| matches!(e, UnknownTopic(_))),
        ("advswarm/lab/r1/state/extra", |e| matches!(e, UnknownTopic(_))),
        ("advswarm/lab/attack/r1", |e| matches!(e, UnknownTopic(_))),
        ("advswarm/lab/attack/r1/state", |e| matches!(e, UnknownTopic(_))),
        ("advswarm/lab/clock/state", |e| matches!(e, BadRobot(NameError::Reserved(_)))),
        ("advswarm/lab/attack/state", |e| matches!(e, BadRobot(NameError::Reserved(_)))),
        ("advswarm/lab/attack/topology/log", |e| matches!(e, BadRobot(NameError::Reserved(_)))),
        ("advswarm/lab/*/state", |e| matches!(e, BadRobot(NameError::BadChar { ch: '*', .. }))),
        ("advswarm/lab/r.1/state", |e| {
            matches!(e, BadRobot(NameError::BadChar { ch: '.', at: 1 }))
        }),
        ("advswarm/*/clock", |e| matches!(e, BadSwarm(NameError::BadChar { .. }))),
        ("advswarm/**", |e| matches!(e, UnknownTopic(_))),
        ("advswarm/la b/clock", |e| matches!(e, BadSwarm(_))),
    ];
    for (s, ok) in cases {
        let e = Key::parse(s).expect_err(s);
        assert!(ok(&e), "{s:?} gave {e:?}");
        let _ = e.to_string();
    }
    let long = "x".repeat(33);
    assert!(matches!(
        Key::parse(&format!("advswarm/lab/{long}/state")),
        Err(BadRobot(NameError::TooLong { len: 33, max: 32 }))
    ));
    assert!(matches!(
        Key::parse(&format!("advswarm/{long}/clock")),
        Err(BadSwarm(NameError::TooLong { .. }))
    ));
    assert!(matches!(
        Key::per_robot(swarm(), rid("r1"), Topic::Clock),
        Err(WrongScope { topic: Topic::Clock, per_robot: false })
    ));
    assert!(matches!(
        Key::swarm_wide(swarm(), Topic::State),
        Err(WrongScope { topic: Topic::State, per_robot: true })
    ));
}

#[test]
fn name_rules() {
    assert_eq!(RobotId::new(""), Err(NameError::Empty));
    assert!(RobotId::new("x".repeat(32)).is_ok());
    assert!(matches!(RobotId::new("x".repeat(33)), Err(NameError::TooLong { len: 33, max: 32 })));
    for w in RESERVED_WORDS {
        assert_eq!(RobotId::new(*w), Err(NameError::Reserved(w.to_string())));
        assert!(SwarmName::new(*w).is_ok(), "swarm names may be reserved words");
    }
    assert!(RobotId::new("Clock").is_ok(), "reserved words are case-sensitive, like keys");
    // Every topic's segment is reserved, so a new topic cannot be forgotten here.
    for t in Topic::ALL {
        assert!(RESERVED_WORDS.contains(&t.segment()), "{t:?}'s segment is not reserved");
    }
    assert!(RobotId::new("sim").is_ok() && RobotId::new("attacker").is_ok());
    assert!(matches!(RobotId::new("é"), Err(NameError::BadChar { ch: 'é', at: 0 })));
    assert_eq!("r-1_A".parse::<RobotId>().unwrap(), "r-1_A");
}
