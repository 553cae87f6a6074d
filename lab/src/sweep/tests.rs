use super::metrics::mean_std;
use super::*;
use advswarm_experiment::runlog::GraphRow;

#[test]
fn axes_read_toml_values_and_keep_commas_inside_brackets() {
    let a = Axis::parse("network.links.loss=0,0.2, 0.4").unwrap();
    assert_eq!(a.path, "network.links.loss");
    let v: Vec<toml::Value> = [0i64.into(), 0.2.into(), 0.4.into()].to_vec();
    assert_eq!(a.values, v);
    let a = Axis::parse("robots.0.position=[1.0, 2.0, 0.7],[0, 0, 1]").unwrap();
    assert_eq!(a.values.len(), 2);
    assert_eq!(a.values[0], toml::Value::try_from([1.0, 2.0, 0.7]).unwrap());
    let a = Axis::parse("topology.generator=ring,\"star\",{ a = 1, b = 2 }").unwrap();
    assert_eq!(a.values[0], toml::Value::String("ring".into()), "a bare word is a string");
    assert_eq!(a.values[1], toml::Value::String("star".into()));
    assert!(a.values[2].is_table());
    for bad in ["noequals", "=1,2", "a..b=1", "a=", "a=1,,2", "a=[1,2", "a=1]", "a=\"open"] {
        assert!(Axis::parse(bad).is_err(), "{bad:?} accepted");
    }
}

#[test]
fn the_grid_is_the_product_with_the_first_axis_slowest() {
    let a = Axis::parse("x=1,2").unwrap();
    let b = Axis::parse("y=a,b,c").unwrap();
    let g = grid(&[a, b]);
    assert_eq!(g.len(), 6);
    assert_eq!(g[0], vec![toml::Value::Integer(1), toml::Value::String("a".into())]);
    assert_eq!(g[3], vec![toml::Value::Integer(2), toml::Value::String("a".into())]);
    assert_eq!(grid(&[]).len(), 1, "no axis: the one point of the file itself");
}

#[test]
fn mean_and_sample_std() {
    assert_eq!(mean_std(&[]), None);
    assert_eq!(mean_std(&[2.0]), Some((2.0, 0.0)));
    let (m, s) = mean_std(&[1.0, 2.0, 3.0, 4.0]).unwrap();
    assert!((m - 2.5).abs() < 1e-12 && (s - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
}

fn graph_row(t: f64, configured: u32, delivered: u32, components: u32, d: f64) -> GraphRow {
    GraphRow {
        tick: (t * 10.0) as u64,
        t,
        configured_links: configured,
        delivered_links: delivered,
        lambda2_configured: 2.0,
        lambda2_delivered: if components > 1 { 0.0 } else { 1.0 },
        components,
        jointly_connected: components == 1,
        disagreement_m2: Some(d),
        disagreement_robots: 5,
        faults: String::new(),
    }
}

#[test]
fn run_metrics_come_from_the_graph_rows_after_rms_from() {
    let graph =
        [graph_row(0.5, 4, 4, 1, 9.0), graph_row(1.0, 4, 2, 2, 1.0), graph_row(1.5, 4, 4, 1, 3.0)];
    let m = RunMetrics::of(Some(0.1), 1.0, &graph);
    assert_eq!(m.values[0], Some(0.1));
    assert_eq!(m.values[1], Some(2.0), "disagreement from t = 1 s only");
    assert_eq!(m.values[2], Some(2.0 / 3.0));
    assert_eq!(m.values[3], Some(10.0 / 12.0));
    assert_eq!(m.values[4], Some(1.0 / 3.0));
    assert_eq!(m.values[5], Some(2.0 / 3.0));
    let row = SweepRow::of(vec![toml::Value::Float(0.2)], &[&m, &m], 3);
    assert_eq!((row.completed, row.failed), (2, 1));
    assert_eq!(row.stats[1], Some((2.0, 0.0)));
}
