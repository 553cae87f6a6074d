//! What a recording says about its payloads: each key's message type, and that type's CDDL
//! from docs/wire.md as the MCAP schema of its channels, so that a file explains itself.

use advswarm_protocol::{SCHEMA_VERSION, Topic};

/// The MCAP message encoding of our channels: the payload is the CBOR the bus carried.
pub const MESSAGE_ENCODING: &str = "cbor";
/// The MCAP schema encoding of our schemas: RFC 8610 CDDL (not in MCAP's registry of
/// well-known encodings, which has none for CBOR; readers that do not know it decode the
/// payloads schemaless, as CBOR allows).
pub const SCHEMA_ENCODING: &str = "cddl";

/// docs/wire.md, whose CDDL block is the schema of every message (protocol/tests/wire_doc.rs
/// checks that block against the encoder).
const WIRE_MD: &str = include_str!("../../../docs/wire.md");

/// The message type a topic carries: its Rust name and its CDDL rule; `None` for the
/// liveliness tokens (`alive`), which carry no payload.
pub fn message_type(topic: Topic) -> Option<(&'static str, &'static str)> {
    Some(match topic {
        Topic::Clock => ("Clock", "clock"),
        Topic::Topology => ("Topology", "topology"),
        Topic::Camera | Topic::CameraAttacked => ("CameraFrame", "camera_frame"),
        Topic::Detections | Topic::DetectionsAttacked => ("Detections", "detections"),
        Topic::Vio => ("Vio", "vio"),
        Topic::State => ("State", "state"),
        Topic::Cmd => ("Command", "command"),
        Topic::Truth => ("Truth", "truth"),
        Topic::Telemetry => ("Telemetry", "telemetry"),
        Topic::AttackLog => ("AttackLog", "attack_log"),
        Topic::Takeoff => ("Takeoff", "takeoff"),
        Topic::Preflight => ("Preflight", "preflight"),
        Topic::Alarm => ("Alarm", "alarm"),
        Topic::Alive => return None,
    })
}

/// The MCAP schema name of a message type: `advswarm.<Type>`.
pub fn schema_name(type_name: &str) -> String {
    format!("advswarm.{type_name}")
}

/// The whole CDDL of docs/wire.md.
pub fn wire_cddl() -> &'static str {
    let start = WIRE_MD.find("```cddl\n").map(|i| i + "```cddl\n".len()).unwrap_or(0);
    let end = WIRE_MD[start..].find("\n```").map_or(WIRE_MD.len(), |i| start + i + 1);
    &WIRE_MD[start..end]
}

/// A schema for one message type's channels: a CDDL document whose first rule (CDDL's root)
/// is that type's, followed by every rule of docs/wire.md.
pub fn schema_data(rule: &str) -> String {
    format!(
        "; advswarm wire schema version {SCHEMA_VERSION} (docs/wire.md): every payload on this \
         channel is one `{rule}`\nroot = {rule}\n\n{}",
        wire_cddl()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_message_type_has_its_rule_in_the_wire_cddl() {
        let cddl = wire_cddl();
        assert!(cddl.starts_with("; The first rule is the root"), "{}", &cddl[..80]);
        assert!(!cddl.contains("```"));
        for topic in Topic::ALL {
            let Some((_, rule)) = message_type(topic) else {
                assert_eq!(topic, Topic::Alive);
                continue;
            };
            assert!(cddl.contains(&format!("\n{rule} = ")), "no rule `{rule}` for {topic}");
            let data = schema_data(rule);
            assert!(data.contains(&format!("\nroot = {rule}\n")));
        }
    }

    #[test]
    fn the_schema_is_valid_cddl_that_takes_its_own_message_and_refuses_others() {
        use advswarm_protocol::{Clock, ClockMode, Header, RobotId, SwarmName, encode};
        let swarm = SwarmName::new("lab").expect("name");
        let robot = RobotId::new("r1").expect("name");
        let clock = Clock {
            header: Header::new(swarm, robot, 3, 105_000_000),
            tick: 3,
            t_s: 0.105,
            dt_s: 0.035,
            mode: ClockMode::Lockstep,
            stop: false,
            topology_tick: Some(0),
        };
        let bytes = encode(&clock);
        let own = schema_data("clock");
        cddl_cat::validate_cbor_bytes("root", &own, &bytes).expect("a clock is a clock");
        let other = schema_data("vio");
        assert!(cddl_cat::validate_cbor_bytes("root", &other, &bytes).is_err());
    }
}
