//! Fuzz entry `protocol_key` (fuzz/fuzz_targets/protocol_key.rs runs it under libFuzzer,
//! tests/fuzz_regressions.rs over the corpus on stable): the input is a sample's key expression
//! as Zenoh hands it over, parsed by `Key::parse`, and a name as `RobotId` and `SwarmName`.
//!
//! Beyond "never panics": a parsed key prints back as the same text, the selectors that should
//! select it do, and an accepted name is a single key segment that prints back unchanged.

use advswarm_protocol::*;

/// Whether `s` is one wildcard-free key segment of at most `MAX_NAME_LEN` bytes.
fn one_segment(s: &str) -> bool {
    (1..=MAX_NAME_LEN).contains(&s.len())
        && s.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

/// The entry: never panics, whatever `data` is.
pub fn run(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(key) = Key::parse(text) {
        assert_eq!(key.to_string(), text, "a parsed key prints as another text");
        assert!(Selector::key(key.clone()).matches(&key));
        assert!(Selector::swarm(key.swarm().clone()).matches(&key));
        assert!(Selector::everything().matches(&key));
        if key.topic().is_per_robot() {
            let every = Selector::every_robot(key.swarm().clone(), key.topic());
            assert!(every.is_ok_and(|s| s.matches(&key)), "every_robot misses {text}");
        }
    }
    if let Ok(robot) = RobotId::new(text) {
        assert_eq!(robot.as_str(), text);
        assert!(one_segment(text), "robot id {text:?} is no plain key segment");
        assert!(!RESERVED_WORDS.contains(&text), "robot id {text:?} is a reserved word");
    }
    if let Ok(swarm) = SwarmName::new(text) {
        assert_eq!(swarm.as_str(), text);
        assert!(one_segment(text), "swarm name {text:?} is no plain key segment");
    }
}
