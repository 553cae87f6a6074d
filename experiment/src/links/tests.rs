use super::*;
use advswarm_sim::medium::{GilbertElliott, Range};

fn robots() -> Vec<String> {
    ["r1", "r2", "r3", "r4"].iter().map(|s| s.to_string()).collect()
}

fn section(toml_text: &str) -> LinksSection {
    toml::from_str(toml_text).expect("section parses")
}

fn plan(toml_text: &str) -> anyhow::Result<LinkPlan> {
    LinkPlan::resolve(&section(toml_text), &robots(), 0.02)
}

#[test]
fn defaults_then_overrides_in_file_order_by_robot_and_group() {
    let p = plan(
        r#"
        loss = 0.1
        delay_s = 0.02
        groups = { left = ["r1", "r2"], right = ["r3", "r4"] }
        [[link]]
        between = "left<->right"
        loss = 0.5
        [[link]]
        between = "r1->r3"
        delay_s = 0.1
        [[link]]
        between = "*->r4"
        rate_hz = 10.0
        "#,
    )
    .unwrap();
    let at = |from, to| p.params(0, from, to);
    // Inside a group: the defaults.
    assert_eq!(at(0, 1).loss, Some(Loss::Bernoulli(0.1)));
    assert_eq!(at(0, 1).delay_s, 0.02);
    // Across groups, both ways: the group's loss, the default delay.
    assert_eq!(at(0, 2).loss, Some(Loss::Bernoulli(0.5)));
    assert_eq!(at(2, 0).loss, Some(Loss::Bernoulli(0.5)));
    assert_eq!(at(2, 0).delay_s, 0.02);
    // r1 -> r3 only (directed): its delay on top of the group's loss.
    assert_eq!((at(0, 2).delay_s, at(2, 0).delay_s), (0.1, 0.02));
    // Everyone to r4 is limited; r4 to others is not.
    assert_eq!(at(1, 3).rate_hz, Some(10.0));
    assert_eq!(at(3, 1).rate_hz, None);
    assert!(!p.needs_positions());
    assert!((p.max_delay_s(4) - 0.1).abs() < 1e-12);
}

#[test]
fn the_schedule_replaces_the_whole_model_from_its_tick() {
    let p = plan(
        r#"
        loss = 0.3
        [[link]]
        between = "r1->r2"
        loss = 1.0
        [[schedule]]
        from_s = 1.0
        range = { disc_m = 2.0 }
        [[schedule]]
        from_tick = 80
        loss = { good_to_bad = 0.1, bad_to_good = 0.5 }
        "#,
    )
    .unwrap();
    assert_eq!(p.switch_ticks(), vec![0, 50, 80]);
    assert_eq!(p.params(49, 0, 1).loss, Some(Loss::Bernoulli(1.0)));
    assert_eq!(p.params(50, 0, 1).loss, None, "a schedule entry is a whole model");
    assert_eq!(p.params(50, 0, 1).range, Some(Range::Disc { disc_m: 2.0 }));
    assert!(matches!(
        p.params(1000, 2, 3).loss,
        Some(Loss::GilbertElliott(GilbertElliott { loss_bad, .. })) if loss_bad == 1.0
    ));
    assert!(p.needs_positions());
    assert_eq!(p.seed(9), 9);
}

#[test]
fn bad_input_is_refused_naming_the_field() {
    let refused = |text: &str, field: &str| {
        let e = format!("{:#}", plan(text).unwrap_err());
        assert!(e.contains(field), "{field} not named in: {e}");
    };
    refused("loss = 1.5", "network.links.loss = 1.5");
    refused("delay_s = -0.1", "network.links.delay_s");
    refused("[[link]]\nbetween = \"r1->r9\"\nloss = 0.1", "network.links.link[0].between");
    refused("[[link]]\nbetween = \"r1 r2\"", "network.links.link[0].between");
    refused("[[link]]\nbetween = \"r1->r2\"\nloss = -0.5", "network.links.link[0].loss");
    refused("groups = { g = [\"r1\", \"zz\"] }", "network.links.groups.g");
    refused("groups = { r2 = [\"r1\"] }", "network.links.groups.r2");
    refused("[[schedule]]\nfrom_tick = 5\nfrom_s = 1.0", "network.links.schedule[0]");
    refused(
        "[[schedule]]\nfrom_tick = 50\n[[schedule]]\nfrom_tick = 20",
        "network.links.schedule[1]",
    );
    refused(
        "[[schedule]]\nfrom_tick = 5\n[[schedule.link]]\nbetween = \"*->r1\"\nrate_hz = 0.0",
        "network.links.schedule[0].link[0].rate_hz",
    );
    refused("range = { d50_m = 2.0, width_m = -1.0 }", "network.links.range.width_m");
    assert!(toml::from_str::<LinksSection>("los = 0.1").is_err(), "unknown fields are errors");
}
