//! docs/wire.md is the wire format for everyone else: its CDDL must accept every message our
//! encoder writes — the fixed samples and arbitrary ones (proptest) — and refuse what is not the
//! message it names, so that the page cannot drift from the code unnoticed.

mod common;

use advswarm_protocol::*;
use common::*;
use proptest::prelude::*;
use std::sync::OnceLock;

/// The page's CDDL: every ```cddl block, in order, as one schema.
fn schema() -> &'static str {
    static SCHEMA: OnceLock<String> = OnceLock::new();
    SCHEMA.get_or_init(|| {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/wire.md");
        let page = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let mut out = String::new();
        let mut inside = false;
        for line in page.lines() {
            match line.trim() {
                "```cddl" => inside = true,
                "```" if inside => inside = false,
                _ if inside => {
                    out.push_str(line);
                    out.push('\n');
                }
                _ => {}
            }
        }
        assert!(!out.is_empty(), "docs/wire.md has no ```cddl block");
        out
    })
}

/// `msg`'s bytes against the page's rule `rule`.
fn check<M: Message>(rule: &str, msg: &M) -> Result<(), String> {
    cddl_cat::validate_cbor_bytes(rule, schema(), &encode(msg)).map_err(|e| format!("{rule}: {e}"))
}

#[test]
fn every_sample_message_is_what_the_page_says() {
    let results = [
        check("camera_frame", &sample_camera()),
        check("detections", &sample_detections()),
        check("vio", &sample_vio()),
        check("state", &sample_state()),
        check("command", &sample_command()),
        check("truth", &sample_truth()),
        check("telemetry", &sample_telemetry()),
        check("clock", &sample_clock()),
        check("topology", &sample_topology()),
        check("attack_log", &sample_attack()),
        check("alarm", &sample_alarm()),
    ];
    let failed: Vec<&String> = results.iter().filter_map(|r| r.as_ref().err()).collect();
    assert!(failed.is_empty(), "{failed:#?}");
}

#[test]
fn the_page_refuses_a_message_for_another() {
    // A clock is no vio, a state is no command: the rules are not so loose that anything passes.
    assert!(check("vio", &sample_clock()).is_err());
    assert!(check("command", &sample_state()).is_err());
    assert!(check("alarm", &sample_detections()).is_err());
    assert!(check("no_such_rule", &sample_clock()).is_err());
    // A clock without its tick, or with a tick that is text, is no clock.
    let clock: ciborium::Value = ciborium::from_reader(&encode(&sample_clock())[..]).unwrap();
    type Entries = Vec<(ciborium::Value, ciborium::Value)>;
    let edited = |f: &dyn Fn(&mut Entries)| {
        let mut v = clock.clone();
        f(v.as_map_mut().expect("a clock is a map"));
        let mut bytes = Vec::new();
        ciborium::into_writer(&v, &mut bytes).unwrap();
        cddl_cat::validate_cbor_bytes("clock", schema(), &bytes)
    };
    assert!(edited(&|_| {}).is_ok());
    assert!(edited(&|m| m.retain(|(k, _)| k.as_text() != Some("tick"))).is_err());
    assert!(
        edited(&|m| {
            for (k, v) in m.iter_mut() {
                if k.as_text() == Some("tick") {
                    *v = ciborium::Value::Text("seven".into());
                }
            }
        })
        .is_err()
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]
    #[test] fn any_camera_frame(m in camera()) { check("camera_frame", &m).map_err(TestCaseError::fail)?; }
    #[test] fn any_detections(m in detections()) { check("detections", &m).map_err(TestCaseError::fail)?; }
    #[test] fn any_vio(m in vio()) { check("vio", &m).map_err(TestCaseError::fail)?; }
    #[test] fn any_state(m in state()) { check("state", &m).map_err(TestCaseError::fail)?; }
    #[test] fn any_command(m in command()) { check("command", &m).map_err(TestCaseError::fail)?; }
    #[test] fn any_truth(m in truth()) { check("truth", &m).map_err(TestCaseError::fail)?; }
    #[test] fn any_telemetry(m in telemetry()) { check("telemetry", &m).map_err(TestCaseError::fail)?; }
    #[test] fn any_clock(m in clock()) { check("clock", &m).map_err(TestCaseError::fail)?; }
    #[test] fn any_topology(m in topology()) { check("topology", &m).map_err(TestCaseError::fail)?; }
    #[test] fn any_attack_log(m in attack()) { check("attack_log", &m).map_err(TestCaseError::fail)?; }
    #[test] fn any_alarm(m in alarm()) { check("alarm", &m).map_err(TestCaseError::fail)?; }
}
