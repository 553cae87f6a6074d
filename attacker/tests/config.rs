//! `[attack]` TOML: defaults, round trip, unknown fields, errors naming the field.

mod common;

use advswarm_attacker::{AttackConfig, DelayModel, Tamper};
use common::K;
use serde::{Deserialize, Serialize};

#[derive(Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Doc {
    #[serde(default)]
    attack: AttackConfig,
}

const FULL: &str = r#"
[attack]
targets = ["r2"]
target_class = 81
window = { start_tick = 0, end_tick = 1000 }

[attack.misclassification]
n = 200
p = 0.2
relabel_to = 4
window = { start_tick = 10 }

[attack.spurious]
b = 5
q = 0.75
schedule = { n = 400, p = 0.3 }
window = { start_tick = 0, end_tick = 900 }

[attack.bias]
dxywh = [10.0, 0.0, -5.0, 0.0]
schedule = { n = 100, p = 0.5 }

[attack.latency]
delay = { kind = "uniform", min_s = 0.01, max_s = 0.05 }
drop_p = 0.1
"#;

fn parse(s: &str) -> Result<AttackConfig, toml::de::Error> {
    toml::from_str::<Doc>(s).map(|d| d.attack)
}

#[test]
fn full_config_round_trips() {
    let cfg = parse(FULL).unwrap();
    assert_eq!(cfg.targets, vec!["r2".to_string()]);
    assert_eq!(cfg.misclassification.as_ref().unwrap().n, Some(200));
    assert_eq!(
        cfg.latency.as_ref().unwrap().delay,
        Some(DelayModel::Uniform { min_s: 0.01, max_s: 0.05 })
    );
    let text = toml::to_string(&Doc { attack: cfg.clone() }).unwrap();
    assert_eq!(parse(&text).unwrap(), cfg, "{text}");
    Tamper::new(&cfg, K, 1, 0).unwrap();
    for delay in [DelayModel::Fixed { s: 0.05 }, DelayModel::Exponential { mean_s: 0.02 }] {
        let mut c = cfg.clone();
        c.latency.as_mut().unwrap().delay = Some(delay);
        let text = toml::to_string(&Doc { attack: c.clone() }).unwrap();
        assert_eq!(parse(&text).unwrap(), c, "{text}");
    }
}

#[test]
fn defaults_are_passthrough() {
    for text in ["", "[attack]\n"] {
        let cfg = parse(text).unwrap();
        assert_eq!(cfg, AttackConfig::default());
        assert!(cfg.is_passthrough());
        assert_eq!(cfg.target_class, 81);
        assert!(cfg.targets.is_empty());
    }
    let cfg = parse("[attack.latency]\n").unwrap();
    let l = cfg.latency.unwrap();
    assert_eq!((l.delay, l.drop_p, l.window), (None, 0.0, None));
    let cfg = parse("[attack.misclassification]\np = 0.5\n").unwrap();
    let m = cfg.misclassification.unwrap();
    assert_eq!((m.n, m.relabel_to, m.window), (None, None, None));
}

#[test]
fn unknown_fields_rejected() {
    for text in [
        "[attack]\ntarget = [\"r2\"]\n",
        "[attack.misclassification]\np = 0.5\nq = 1\n",
        "[attack.spurious]\nb = 1\nq = 0.1\nschedule = { n = 4, p = 0.1, x = 1 }\n",
        "[attack.bias]\ndxywh = [0.0, 0.0, 0.0, 0.0]\nscale = 2\n",
        "[attack.latency]\ndelay = { kind = \"fixed\", s = 0.1, jitter = 0.1 }\n",
        "[attack.latency]\ndelay = { kind = \"gamma\", s = 0.1 }\n",
        "[attack]\nwindow = { start = 3 }\n",
    ] {
        assert!(parse(text).is_err(), "accepted: {text}");
    }
    // Required fields.
    assert!(parse("[attack.spurious]\nb = 3\n").is_err());
    assert!(parse("[attack.misclassification]\nn = 3\n").is_err());
}

fn err(text: &str, ticks: u64) -> String {
    let cfg = parse(text).unwrap();
    let e = Tamper::new(&cfg, ticks, 1, 0).unwrap_err();
    assert!(e.to_string().starts_with(e.field()), "{e}");
    e.field().to_string()
}

#[test]
fn bad_values_name_the_field() {
    let cases: &[(&str, u64, &str)] = &[
        ("[attack.spurious]\nb = 3\nq = -0.1\n", K, "attack.spurious.q"),
        ("[attack.spurious]\nb = 3\nq = nan\n", K, "attack.spurious.q"),
        ("[attack.spurious]\nb = 3\nq = inf\n", K, "attack.spurious.q"),
        ("[attack.spurious]\nb = 1000001\nq = 0.1\n", K, "attack.spurious.b"),
        (
            "[attack.spurious]\nb = 1\nq = 0.1\nschedule = { n = 0, p = 0.3 }\n",
            K,
            "attack.spurious.schedule.n",
        ),
        (
            "[attack.spurious]\nb = 1\nq = 0.1\nschedule = { n = 4, p = 1.5 }\n",
            K,
            "attack.spurious.schedule.p",
        ),
        ("[attack.misclassification]\nn = 0\np = 0.2\n", K, "attack.misclassification.n"),
        ("[attack.misclassification]\nn = 1001\np = 0.2\n", K, "attack.misclassification.n"),
        ("[attack.misclassification]\np = 0.2\n", 0, "attack.misclassification.n"),
        ("[attack.misclassification]\nn = 10\np = -0.2\n", K, "attack.misclassification.p"),
        ("[attack.misclassification]\nn = 10\np = nan\n", K, "attack.misclassification.p"),
        (
            "[attack.misclassification]\np = 0.2\nwindow = { start_tick = 5, end_tick = 5 }\n",
            K,
            "attack.misclassification.window.end_tick",
        ),
        ("[attack]\nwindow = { start_tick = 9, end_tick = 2 }\n", K, "attack.window.end_tick"),
        ("[attack.bias]\ndxywh = [1.0, nan, 0.0, 0.0]\n", K, "attack.bias.dxywh"),
        (
            "[attack.bias]\ndxywh = [1.0, 0.0, 0.0, 0.0]\nschedule = { n = 2000, p = 0.5 }\n",
            K,
            "attack.bias.schedule.n",
        ),
        ("[attack.latency]\ndelay = { kind = \"fixed\", s = -0.1 }\n", K, "attack.latency.delay.s"),
        (
            "[attack.latency]\ndelay = { kind = \"uniform\", min_s = 0.2, max_s = 0.1 }\n",
            K,
            "attack.latency.delay.max_s",
        ),
        (
            "[attack.latency]\ndelay = { kind = \"uniform\", min_s = -1.0, max_s = 0.1 }\n",
            K,
            "attack.latency.delay.min_s",
        ),
        (
            "[attack.latency]\ndelay = { kind = \"exponential\", mean_s = inf }\n",
            K,
            "attack.latency.delay.mean_s",
        ),
        ("[attack.latency]\ndrop_p = 1.01\n", K, "attack.latency.drop_p"),
        // Finite but beyond a day: would overflow the node's Duration.
        (
            "[attack.latency]\ndelay = { kind = \"fixed\", s = 1e300 }\n",
            K,
            "attack.latency.delay.s",
        ),
        (
            "[attack.latency]\ndelay = { kind = \"exponential\", mean_s = 1e6 }\n",
            K,
            "attack.latency.delay.mean_s",
        ),
        ("[attack.latency]\ndrop_p = 7\n", K, "attack.latency.drop_p"),
    ];
    for (text, ticks, field) in cases {
        assert_eq!(err(text, *ticks), *field, "{text}");
    }
}

#[test]
fn edge_values_accepted() {
    for text in [
        "[attack.misclassification]\nn = 1000\np = 1.0\n",
        "[attack.misclassification]\nn = 1\np = 0.0\n",
        "[attack.spurious]\nb = 1000000\nq = 0.0\n",
        "[attack.latency]\ndelay = { kind = \"fixed\", s = 0.0 }\ndrop_p = 1.0\n",
        "[attack.latency]\ndelay = { kind = \"uniform\", min_s = 0.1, max_s = 0.1 }\n",
    ] {
        Tamper::new(&parse(text).unwrap(), K, 1, 0).unwrap();
    }
    // No schedule needed: K = 0 is fine.
    Tamper::new(&parse("[attack.bias]\ndxywh = [1.0, 0.0, 0.0, 0.0]\n").unwrap(), 0, 1, 0).unwrap();
}
