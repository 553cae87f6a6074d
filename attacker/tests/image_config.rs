//! `[attack.image.*]` TOML: the documented example, round trip, unknown fields, defaults, and
//! errors naming the bad field.

mod common;

use advswarm_attacker::{
    AttackConfig, ImageAttackError, ImageTamper, NoiseKind, OcclusionFill, Tamper,
};
use common::K;
use serde::{Deserialize, Serialize};

#[derive(Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Doc {
    #[serde(default)]
    attack: AttackConfig,
}

fn parse(s: &str) -> Result<AttackConfig, toml::de::Error> {
    toml::from_str::<Doc>(s).map(|d| d.attack)
}

/// The brief's example, without the perturbation (whose file is read by `ImageTamper::new`).
const EXAMPLE: &str = r#"
[attack]
targets = ["r2"]

[attack.image.noise]
eps = 8.0
schedule = { n = 1000, p = 1.0 }

[attack.image.occlusion]
fraction = 0.6

[attack.image.paste]
b = 5
q = 0.75
"#;

#[test]
fn example_parses_with_defaults_and_round_trips() {
    let cfg = parse(EXAMPLE).unwrap();
    assert!(cfg.has_image_models());
    assert!(cfg.is_passthrough(), "image models are not detection-level models");
    let img = cfg.image.as_ref().unwrap();
    let noise = img.noise.as_ref().unwrap();
    assert_eq!((noise.eps, noise.kind), (8.0, NoiseKind::Uniform));
    assert_eq!(noise.schedule.unwrap().n, 1000);
    let occ = img.occlusion.as_ref().unwrap();
    assert_eq!((occ.fraction, occ.fill, occ.grey), (0.6, OcclusionFill::Grey, 128));
    assert!(occ.schedule.is_none() && occ.window.is_none());
    assert_eq!(img.paste.as_ref().map(|p| (p.b, p.q)), Some((5, 0.75)));
    assert!(img.perturbation.is_none());
    let text = toml::to_string(&Doc { attack: cfg.clone() }).unwrap();
    assert_eq!(parse(&text).unwrap(), cfg, "{text}");
    ImageTamper::new(&cfg, K, 1, 0).unwrap();
    Tamper::new(&cfg, K, 1, 0).unwrap();
}

#[test]
fn every_field_parses() {
    let cfg = parse(
        r#"
[attack.image.noise]
eps = 4.5
kind = "sign"
window = { start_tick = 10, end_tick = 20 }
[attack.image.occlusion]
fraction = 1.0
fill = "noise"
grey = 0
schedule = { n = 10, p = 0.5 }
[attack.image.paste]
b = 0
q = 0.0
[attack.image.perturbation]
file = "models/pgd-landmark.png"
eps = 8.0
schedule = { n = 100, p = 0.3 }
window = { start_tick = 5 }
"#,
    )
    .unwrap();
    let img = cfg.image.as_ref().unwrap();
    assert_eq!(img.noise.as_ref().unwrap().kind, NoiseKind::Sign);
    assert_eq!(img.occlusion.as_ref().unwrap().fill, OcclusionFill::Noise);
    let p = img.perturbation.as_ref().unwrap();
    assert_eq!((p.file.as_str(), p.eps), ("models/pgd-landmark.png", Some(8.0)));
    cfg.validate(K).unwrap();
    let text = toml::to_string(&Doc { attack: cfg.clone() }).unwrap();
    assert_eq!(parse(&text).unwrap(), cfg, "{text}");
}

#[test]
fn no_image_section_means_no_image_models() {
    assert!(!parse("[attack]\n").unwrap().has_image_models());
    // An empty [attack.image] table configures nothing.
    let cfg = parse("[attack.image]\n").unwrap();
    assert!(!cfg.has_image_models());
    assert!(ImageTamper::new(&cfg, K, 1, 0).unwrap().is_passthrough());
    assert!(ImageTamper::new(&AttackConfig::default(), K, 1, 0).unwrap().is_passthrough());
}

#[test]
fn unknown_and_missing_fields_rejected() {
    for text in [
        "[attack.image]\nblur = 1\n",
        "[attack.image.noise]\neps = 1.0\nsigma = 2.0\n",
        "[attack.image.noise]\neps = 1.0\nkind = \"gauss\"\n",
        "[attack.image.occlusion]\nfraction = 0.5\nfill = \"black\"\n",
        "[attack.image.occlusion]\nfraction = 0.5\ngrey = 256\n",
        "[attack.image.paste]\nb = 1\nq = 0.1\nscale = 2\n",
        "[attack.image.perturbation]\nfile = \"x.png\"\nschedule = { n = 1, p = 1, x = 0 }\n",
        // Required fields.
        "[attack.image.noise]\nkind = \"sign\"\n",
        "[attack.image.occlusion]\nfill = \"grey\"\n",
        "[attack.image.paste]\nb = 3\n",
        "[attack.image.paste]\nq = 0.5\n",
        "[attack.image.perturbation]\neps = 3.0\n",
    ] {
        assert!(parse(text).is_err(), "accepted: {text}");
    }
}

fn field_of(text: &str) -> String {
    let cfg = parse(text).unwrap_or_else(|e| panic!("{text}: {e}"));
    let e = cfg.validate(K).unwrap_err();
    assert!(e.to_string().starts_with(e.field()), "{e}");
    // The detection-level Tamper refuses the same config, naming the same field.
    assert_eq!(Tamper::new(&cfg, K, 1, 0).unwrap_err(), e);
    match ImageTamper::new(&cfg, K, 1, 0) {
        Err(ImageAttackError::Config(c)) => assert_eq!(c, e),
        other => panic!("{text}: {other:?}"),
    }
    e.field().to_string()
}

#[test]
fn bad_values_name_the_field() {
    let cases: &[(&str, &str)] = &[
        ("[attack.image.noise]\neps = -1.0\n", "attack.image.noise.eps"),
        ("[attack.image.noise]\neps = 255.5\n", "attack.image.noise.eps"),
        ("[attack.image.noise]\neps = nan\n", "attack.image.noise.eps"),
        ("[attack.image.noise]\neps = inf\n", "attack.image.noise.eps"),
        (
            "[attack.image.noise]\neps = 8.0\nschedule = { n = 0, p = 0.5 }\n",
            "attack.image.noise.schedule.n",
        ),
        (
            "[attack.image.noise]\neps = 8.0\nschedule = { n = 1001, p = 0.5 }\n",
            "attack.image.noise.schedule.n",
        ),
        (
            "[attack.image.noise]\neps = 8.0\nschedule = { n = 10, p = 1.5 }\n",
            "attack.image.noise.schedule.p",
        ),
        (
            "[attack.image.noise]\neps = 8.0\nwindow = { start_tick = 9, end_tick = 9 }\n",
            "attack.image.noise.window.end_tick",
        ),
        ("[attack.image.occlusion]\nfraction = 0.0\n", "attack.image.occlusion.fraction"),
        ("[attack.image.occlusion]\nfraction = 1.01\n", "attack.image.occlusion.fraction"),
        ("[attack.image.occlusion]\nfraction = -0.5\n", "attack.image.occlusion.fraction"),
        ("[attack.image.occlusion]\nfraction = nan\n", "attack.image.occlusion.fraction"),
        (
            "[attack.image.occlusion]\nfraction = 0.5\nschedule = { n = 10, p = -0.1 }\n",
            "attack.image.occlusion.schedule.p",
        ),
        ("[attack.image.paste]\nb = 10001\nq = 0.5\n", "attack.image.paste.b"),
        ("[attack.image.paste]\nb = 5\nq = -0.5\n", "attack.image.paste.q"),
        ("[attack.image.paste]\nb = 5\nq = inf\n", "attack.image.paste.q"),
        (
            "[attack.image.paste]\nb = 5\nq = 0.5\nwindow = { start_tick = 3, end_tick = 1 }\n",
            "attack.image.paste.window.end_tick",
        ),
        ("[attack.image.perturbation]\nfile = \"  \"\n", "attack.image.perturbation.file"),
        (
            "[attack.image.perturbation]\nfile = \"x.png\"\neps = 256.0\n",
            "attack.image.perturbation.eps",
        ),
        (
            "[attack.image.perturbation]\nfile = \"x.png\"\neps = -0.1\n",
            "attack.image.perturbation.eps",
        ),
        (
            "[attack.image.perturbation]\nfile = \"x.png\"\nschedule = { n = 2000, p = 0.5 }\n",
            "attack.image.perturbation.schedule.n",
        ),
    ];
    for (text, field) in cases {
        assert_eq!(field_of(text), *field, "{text}");
    }
}

#[test]
fn edge_values_accepted() {
    for text in [
        "[attack.image.noise]\neps = 0.0\n",
        "[attack.image.noise]\neps = 255.0\nkind = \"sign\"\n",
        "[attack.image.occlusion]\nfraction = 1.0\n",
        "[attack.image.occlusion]\nfraction = 1e-9\n",
        "[attack.image.paste]\nb = 10000\nq = 0.0\n",
        "[attack.image.noise]\neps = 1.0\nschedule = { n = 1000, p = 0.0 }\n",
    ] {
        ImageTamper::new(&parse(text).unwrap(), K, 1, 0).unwrap();
    }
}
