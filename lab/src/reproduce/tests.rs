use super::*;

fn args(out: &Path, variant: Variant, perception: Option<PerceptionSource>) -> ReproduceArgs {
    ReproduceArgs {
        seeds: 1,
        only: Vec::new(),
        out: out.into(),
        jobs: Some(1),
        network_mode: advswarm_experiment::NetworkMode::Client,
        configs: Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/..")).join("configs/paper"),
        perception,
        variant: vec![variant],
    }
}

fn table(path: &Path) -> toml::Table {
    toml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Removes `key` from the table at `path`, returning whether it was there.
fn remove(t: &mut toml::Table, path: &[&str], key: &str) -> Option<toml::Value> {
    let mut t = t;
    for name in path {
        t = t.get_mut(*name)?.as_table_mut()?;
    }
    t.remove(key)
}

#[test]
fn a_variant_changes_the_one_field_it_names_and_nothing_else() {
    let dir = tempfile::TempDir::new().unwrap();
    for variant in [
        Variant::FirstDetection,
        Variant::MostConfident,
        Variant::SpuriousBoxSize,
        Variant::LoopJitter,
        Variant::Overload,
    ] {
        let (section, key, value) = variant.edit().unwrap().unwrap();
        for exp in [1, 13, 16] {
            let a = args(dir.path(), variant, None);
            let derived = config_for(&a, exp).unwrap();
            // What it ran is a valid experiment: the field exists under that name.
            Experiment::load(&derived).unwrap();
            let mut original = table(&a.configs.join(format!("exp{exp:02}.toml")));
            let mut changed = table(&derived);
            let set = remove(&mut changed, section, key);
            // The file may spell the field's default out: compare the rest.
            let default = remove(&mut original, section, key);
            let has_spurious = original
                .get("attack")
                .and_then(|a| a.as_table())
                .is_some_and(|a| a.contains_key("spurious"));
            if variant == Variant::SpuriousBoxSize && !has_spurious {
                // Exp. 1 has no spurious boxes: nothing to change, and no attack added.
                assert_eq!(set, default, "exp {exp}");
            } else {
                assert_eq!(set.as_ref(), Some(&value), "exp {exp}");
            }
            assert_eq!(changed, original, "{} on exp {exp}", variant.name());
        }
    }
}

#[test]
fn the_paper_variant_runs_the_configs_as_they_are() {
    let dir = tempfile::TempDir::new().unwrap();
    let a = args(dir.path(), Variant::Paper, None);
    assert_eq!(config_for(&a, 8).unwrap(), a.configs.join("exp08.toml"));
    // With --perception too, only the source differs.
    let a = args(dir.path(), Variant::FirstDetection, Some(PerceptionSource::Oracle));
    let derived = config_for(&a, 8).unwrap();
    let mut changed = table(&derived);
    assert_eq!(remove(&mut changed, &["perception"], "source").unwrap().as_str(), Some("oracle"));
    remove(&mut changed, &["estimator"], "init").unwrap();
    let mut original = table(&a.configs.join("exp08.toml"));
    remove(&mut original, &["perception"], "source");
    remove(&mut original, &["estimator"], "init");
    assert_eq!(changed, original);
}

#[test]
fn every_variant_is_spelled_on_the_command_line_as_in_its_config_value() {
    use clap::ValueEnum as _;
    for v in Variant::value_variants() {
        assert_eq!(Variant::from_str(v.name(), false), Ok(*v), "{}", v.name());
    }
    assert_eq!(Variant::value_variants().len(), 6);
    assert_eq!(variants_name(&[Variant::Paper]), "paper");
    assert_eq!(
        variants_name(&[Variant::FirstDetection, Variant::MostConfident]),
        "first_detection+most_confident"
    );
}

#[test]
fn variants_combine_field_by_field() {
    let dir = tempfile::TempDir::new().unwrap();
    let mut a = args(dir.path(), Variant::FirstDetection, None);
    a.variant.push(Variant::MostConfident);
    let derived = config_for(&a, 13).unwrap();
    Experiment::load(&derived).unwrap();
    let mut changed = table(&derived);
    assert_eq!(
        remove(&mut changed, &["estimator"], "init").unwrap().as_str(),
        Some("first_detection")
    );
    let association = remove(&mut changed, &["estimator", "gate"], "association").unwrap();
    assert_eq!(association.as_str(), Some("most_confident"));
    let mut original = table(&a.configs.join("exp13.toml"));
    // exp13.toml may spell the defaults out; compare without them.
    remove(&mut original, &["estimator"], "init");
    remove(&mut original, &["estimator", "gate"], "association");
    assert_eq!(changed, original);
}

#[test]
fn zero_jobs_or_seeds_are_clear_errors_before_any_run() {
    let dir = tempfile::TempDir::new().unwrap();
    let mut a = args(dir.path(), Variant::Paper, Some(PerceptionSource::Oracle));
    a.jobs = Some(0);
    let e = run(&a).unwrap_err().to_string();
    assert!(e.contains("--jobs must be at least 1"), "{e}");
    a.jobs = Some(1);
    a.seeds = 0;
    let e = run(&a).unwrap_err().to_string();
    assert!(e.contains("--seeds must be at least 1"), "{e}");
    assert!(!dir.path().join("runs").exists(), "nothing ran");
}
