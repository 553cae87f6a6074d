//! The medium between robots (`[network.links]`) end to end, in lockstep: a delay becomes
//! exactly ⌈d / T_s⌉ ticks of staleness, a disc cuts exactly the links longer than R, a
//! partition between two groups takes λ₂ of the delivered graph to 0 for its window and the
//! team reconverges after it, and every model is byte-identical for a seed, whether each robot
//! has a process of its own or several share one (`[agent] robots_per_process`).

mod common;

use common::{Run, exp01_with, five_robot_config, read_csv};
use std::collections::HashMap;
use std::path::Path;

/// A config with `[network.links]` (and what follows it) appended, `ticks` long.
fn with_links(base: &str, ticks: u64, links: &str) -> String {
    let text = base.replacen("ticks = 1000 ", &format!("ticks = {ticks} "), 1);
    assert_ne!(text, base, "the tick count is set");
    format!("{text}\n[network.links]\n{links}\n")
}

fn column<'a>(header: &[String], row: &'a [String], name: &str) -> &'a str {
    let c = header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
    &row[c]
}

fn run_ok(config: &str) -> common::Finished {
    let done = Run::new(config).finish();
    assert!(done.status.success(), "run failed: {}", done.stderr);
    done
}

/// (robot, tick) → true (x, y, z), from truth.csv.
fn truth(out: &Path) -> HashMap<(String, u64), [f64; 3]> {
    let (h, rows) = read_csv(&out.join("truth.csv"));
    rows.iter()
        .map(|r| {
            let f = |c: &str| column(&h, r, c).parse::<f64>().unwrap();
            let key = (column(&h, r, "robot").to_owned(), column(&h, r, "tick").parse().unwrap());
            (key, [f("x"), f("y"), f("z")])
        })
        .collect()
}

#[test]
fn a_delay_of_d_is_exactly_ceil_d_over_ts_ticks_of_staleness() {
    // T_s = 35 ms: 50 ms is 2 ticks (1.43 rounded up), 70 ms exactly 2, 71 ms 3.
    for (delay, ticks_old) in [("0.05", 2u64), ("0.07", 2), ("0.071", 3)] {
        let done = run_ok(&with_links(&exp01_with(&[]), 120, &format!("delay_s = {delay}")));
        let (h, rows) = read_csv(&done.out.join("log.csv"));
        for row in &rows {
            let k: u64 = column(&h, row, "tick").parse().unwrap();
            let other = if column(&h, row, "robot") == "r1" { "r2" } else { "r1" };
            let heard = column(&h, row, "heard");
            // The message of tick m arrives at m + 1 + s: none has before tick s + 1.
            if k > ticks_old {
                assert_eq!(heard, format!("{other}:{ticks_old}"), "delay {delay}, tick {k}");
                assert_eq!(column(&h, row, "neighbours_stale"), "0");
            } else {
                assert_eq!(heard, "", "delay {delay}, tick {k}: nothing can have arrived");
            }
        }
        let stats: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(done.out.join("agent-r1.stats.json")).unwrap(),
        )
        .unwrap();
        let medium = &stats["links"]["medium"]["total"];
        assert_eq!(medium["lost"], 0);
        assert!(medium["delayed"].as_u64().unwrap() >= 115, "{medium}");
    }
}

#[test]
fn the_disc_cuts_exactly_the_links_longer_than_r() {
    let r = 1.2;
    let done =
        run_ok(&with_links(&five_robot_config(), 150, &format!("range = {{ disc_m = {r} }}")));
    let truth = truth(&done.out);
    let (h, rows) = read_csv(&done.out.join("log.csv"));
    let (mut kept, mut cut) = (0, 0);
    let neighbours: HashMap<&str, Vec<&str>> = HashMap::from([
        ("r1", vec!["r3", "r4", "r5"]),
        ("r2", vec!["r3", "r5"]),
        ("r3", vec!["r1", "r2", "r5"]),
        ("r4", vec!["r1", "r5"]),
        ("r5", vec!["r1", "r2", "r3", "r4"]),
    ]);
    for row in &rows {
        let k: u64 = column(&h, row, "tick").parse().unwrap();
        if k == 0 {
            continue;
        }
        let me = column(&h, row, "robot");
        let fresh: Vec<&str> = column(&h, row, "heard")
            .split_whitespace()
            .filter_map(|e| e.strip_suffix(":0"))
            .collect();
        for j in &neighbours[me] {
            let (a, b) = (truth[&(me.to_owned(), k - 1)], truth[&(j.to_string(), k - 1)]);
            let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
            // The message of k − 1 arrives at k exactly when the two were within R at k − 1.
            assert_eq!(fresh.contains(j), d <= r, "{me} <- {j} at tick {k}: d = {d}");
            if d <= r { kept += 1 } else { cut += 1 }
        }
    }
    assert!(kept > 100 && cut > 100, "both sides of R exercised: {kept} kept, {cut} cut");
}

#[test]
fn a_partition_takes_lambda2_to_zero_for_its_window_and_the_team_reconverges() {
    // A partition fault from 8 s to 16 s, then r5 isolated from 20 s to 22 s.
    let faults = r#"
[[faults]]
kind = "partition"
groups = [["r1", "r2"], ["r3", "r4", "r5"]]
from_s = 8.0
for_s = 8.0

[[faults]]
kind = "isolate"
robot = "r5"
from_s = 20.0
for_s = 2.0
"#;
    let base = five_robot_config().replacen("ticks = 1000 ", "ticks = 800 ", 1);
    let done = run_ok(&format!("{base}\n{faults}"));
    let (h, rows) = read_csv(&done.out.join("graph.csv"));
    let at = |row: &[String], c: &str| column(&h, row, c).parse::<f64>().unwrap();
    let mut end_disagreement = Vec::new();
    // The hold time (agent.neighbour_timeout_s = 0.2 s) keeps the last states a moment.
    let (partition, isolation) = (8.0..16.0, 20.0..22.0);
    for row in &rows {
        let t = at(row, "t");
        let l2 = at(row, "lambda2_delivered");
        let faults = column(&h, row, "faults");
        let expected = match (partition.contains(&t), isolation.contains(&t)) {
            (true, _) => "partition[0]",
            (_, true) => "isolate[1]",
            _ => "",
        };
        // Ticks are 35 ms: a fault's first and last tick may round to either side of a time.
        if [8.0, 16.0, 20.0, 22.0].iter().all(|edge| (t - edge).abs() > 0.04) {
            assert_eq!(faults, expected, "t = {t}");
        }
        if (8.25..16.0).contains(&t) {
            assert_eq!(l2, 0.0, "t = {t}: the partition's graph is split");
            // r1 and r2 are no neighbours in L1: the left side is two components itself.
            assert_eq!(column(&h, row, "components"), "3", "t = {t}");
        } else if (20.25..22.0).contains(&t) {
            assert_eq!(l2, 0.0, "t = {t}: r5 alone");
            assert_eq!(column(&h, row, "components"), "2", "t = {t}");
        } else if t > 0.1 && !(8.0..16.05).contains(&t) && !(20.0..22.05).contains(&t) {
            assert!(l2 > 0.1, "t = {t}: λ₂ = {l2} outside the faults");
            assert!((l2 - at(row, "lambda2_configured")).abs() < 1e-9, "t = {t}: all delivered");
        }
        if t > 26.0 {
            end_disagreement.push(at(row, "disagreement_m2"));
        }
    }
    assert!(!end_disagreement.is_empty());
    let mean = end_disagreement.iter().sum::<f64>() / end_disagreement.len() as f64;
    assert!(mean < 0.05, "the team reconverged: mean disagreement {mean} m² over the last 2 s");
    let stats: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(done.out.join("agent-r5.stats.json")).unwrap(),
    )
    .unwrap();
    // r5 hears r1, r2 (cut 8 s) and r3, r4 (cut 2 s): 2·229 + 4·57 ticks, give or take rounding.
    let cut = stats["links"]["medium"]["total"]["cut_by_fault"].as_u64().unwrap();
    assert!((680..=700).contains(&cut), "r5's messages cut by faults: {cut}");
    // Each fault's end is an event of reconvergence.csv, answered within the run.
    let (h, rows) = read_csv(&done.out.join("reconvergence.csv"));
    let events: Vec<&str> = rows.iter().map(|r| column(&h, r, "event")).collect();
    assert_eq!(events, ["partition[0] healed", "isolate[1] healed"]);
    let report = std::fs::read_to_string(done.out.join("report.md")).unwrap();
    assert!(report.contains("## The graph that delivered"), "{report}");
    assert!(
        report.contains(
            "Faults: partition[0] (ticks 229 ≤ k < 458), isolate[1] (ticks 571 ≤ k < 628)."
        )
    );
    assert!(report.contains("| partition[0] healed | "), "{report}");
    for row in &rows {
        let took: f64 = column(&h, row, "took_s").parse().expect("it reconverged");
        assert!((0.0..5.0).contains(&took), "{row:?}");
    }
}

#[test]
fn a_link_schedule_switches_the_whole_model_at_its_tick() {
    let links = r#"
loss = 1.0
[[network.links.schedule]]
from_tick = 40
"#;
    let done = run_ok(&with_links(&exp01_with(&[]), 100, links));
    let (h, rows) = read_csv(&done.out.join("log.csv"));
    for row in &rows {
        let k: u64 = column(&h, row, "tick").parse().unwrap();
        let heard = !column(&h, row, "heard").is_empty();
        // Messages sent from tick 40 on arrive from tick 41 on.
        assert_eq!(heard, k > 40, "tick {k}");
    }
}

#[test]
fn every_model_is_byte_identical_for_a_seed() {
    let links = r#"
loss = { good_to_bad = 0.05, bad_to_good = 0.3, loss_good = 0.02 }
delay_s = 0.03
jitter = { law = "normal", scale_s = 0.02 }
rate_hz = 20.0
range = { d50_m = 1.5, width_m = 0.3 }
"#;
    let config = with_links(&five_robot_config(), 200, links);
    let a = run_ok(&config);
    let b = run_ok(&config);
    let other = run_ok(&config.replacen("seed = 1", "seed = 2", 1));
    // Robots hosted two to a process hear exactly what they hear in processes of their own.
    let hosted_config = config.replacen("robots_per_process = 1 ", "robots_per_process = 2 ", 1);
    assert_ne!(hosted_config, config, "the config hosts robots");
    let hosted = run_ok(&hosted_config);
    let processes: Vec<String> = serde_json::from_str::<Vec<serde_json::Value>>(
        &std::fs::read_to_string(hosted.out.join("processes.json")).unwrap(),
    )
    .unwrap()
    .iter()
    .map(|p| p["process"].as_str().unwrap().to_owned())
    .collect();
    assert_eq!(processes, ["agents-r1-r2", "agents-r3-r4", "agent-r5", "sim"]);
    let drop_measured = |path: &Path| {
        let (h, rows) = read_csv(path);
        let iter = h.iter().position(|c| c == "iter_us").unwrap();
        let rows: Vec<Vec<String>> = rows
            .into_iter()
            .map(|mut r| {
                r.remove(iter);
                r
            })
            .collect();
        rows
    };
    assert_eq!(drop_measured(&a.out.join("log.csv")), drop_measured(&b.out.join("log.csv")));
    assert_eq!(drop_measured(&a.out.join("log.csv")), drop_measured(&hosted.out.join("log.csv")));
    assert_eq!(
        std::fs::read(a.out.join("graph.csv")).unwrap(),
        std::fs::read(b.out.join("graph.csv")).unwrap()
    );
    let heard = |path: &Path| {
        let (h, rows) = read_csv(path);
        rows.iter().map(|r| column(&h, r, "heard").to_owned()).collect::<Vec<_>>()
    };
    assert_ne!(heard(&a.out.join("log.csv")), heard(&other.out.join("log.csv")));
    // Every law acted: some messages were lost, limited, out of range and delayed.
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.out.join("agent-r5.stats.json")).unwrap())
            .unwrap();
    let total = &stats["links"]["medium"]["total"];
    for field in ["lost", "rate_limited", "out_of_range", "delayed", "delivered"] {
        assert!(total[field].as_u64().unwrap() > 0, "{field}: {total}");
    }
}

#[test]
fn realtime_delays_and_drops_for_real_on_the_receiving_side() {
    // 50 Hz: a 100 ms delay is five ticks; a neighbour's state is fused until 0.2 s old.
    let base = exp01_with(&[("clock = \"lockstep\" ", "clock = \"realtime\" ")]);
    let links = "loss = 0.3\ndelay_s = 0.1\n";
    let done = run_ok(&with_links(&base, 250, links));
    let (h, rows) = read_csv(&done.out.join("log.csv"));
    let mut ages = Vec::new();
    for row in rows.iter().filter(|r| column(&h, r, "robot") == "r1") {
        let k: u64 = column(&h, row, "tick").parse().unwrap();
        if k < 50 {
            continue; // the start: the first states are still on their way
        }
        for heard in column(&h, row, "heard").split_whitespace() {
            ages.push(heard.rsplit_once(':').unwrap().1.parse::<u64>().unwrap());
        }
    }
    ages.sort_unstable();
    assert!(ages.len() > 150, "r1 heard r2 on most ticks: {}", ages.len());
    // The newest state that arrived is about five ticks old (more when the next ones were
    // lost); never fresher than the delay allows, whatever the scheduling.
    let median = ages[ages.len() / 2];
    assert!((4..=7).contains(&median), "median age {median} ticks");
    assert!(ages[0] >= 3, "a state younger than the delay: {} ticks", ages[0]);
    let stats: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(done.out.join("agent-r1.stats.json")).unwrap(),
    )
    .unwrap();
    let total = &stats["links"]["medium"]["total"];
    let (offered, lost) = (total["offered"].as_u64().unwrap(), total["lost"].as_u64().unwrap());
    let p = lost as f64 / offered as f64;
    // 99 % binomial interval around 0.3 (offered ≥ 200 here).
    let half = 2.576 * (0.3f64 * 0.7 / offered as f64).sqrt();
    assert!(offered >= 200 && (p - 0.3).abs() <= half, "lost {lost} of {offered}");
}

/// Every tick each robot logged, from log.csv.
fn logged_ticks(out: &Path) -> HashMap<String, Vec<u64>> {
    let (h, rows) = read_csv(&out.join("log.csv"));
    let mut ticks: HashMap<String, Vec<u64>> = HashMap::new();
    for row in &rows {
        let k = column(&h, row, "tick").parse().unwrap();
        ticks.entry(column(&h, row, "robot").to_owned()).or_default().push(k);
    }
    ticks
}

#[test]
fn a_crashed_agent_leaves_at_its_tick_and_a_paused_one_skips_its_window_deterministically() {
    let faults = "[[faults]]\nkind = \"crash\"\nrobot = \"r3\"\nfrom_tick = 150\n\n\
                  [[faults]]\nkind = \"pause\"\nrobot = \"r5\"\nfrom_tick = 100\nfor_ticks = 40\n";
    let base = five_robot_config().replacen("ticks = 1000 ", "ticks = 300 ", 1);
    let config = format!("{base}\n{faults}");
    let a = run_ok(&config);
    let b = run_ok(&config);
    let without_timing = |out: &Path| {
        let (h, rows) = read_csv(&out.join("log.csv"));
        let iter = h.iter().position(|c| c == "iter_us").unwrap();
        rows.into_iter()
            .map(|mut r| {
                r.remove(iter);
                r
            })
            .collect::<Vec<_>>()
    };
    assert_eq!(without_timing(&a.out), without_timing(&b.out), "byte-identical under faults");
    let ticks = logged_ticks(&a.out);
    assert_eq!(ticks["r3"], (0..150).collect::<Vec<u64>>(), "r3 runs no tick from its crash");
    let r5: Vec<u64> = (0..300).filter(|k| !(100..140).contains(k)).collect();
    assert_eq!(ticks["r5"], r5, "r5 skips exactly its pause");
    for r in ["r1", "r2", "r4"] {
        assert_eq!(ticks[r].len(), 300, "{r} flies every tick");
    }
    // The world flies r3 to the end (its drone on the neutral rc after half a second).
    let truth = truth(&a.out);
    assert!((150..300).all(|k| truth.contains_key(&("r3".to_owned(), k))));
    // Nobody waits for, or hears, a silent robot past the hold time (0.2 s: 5 ticks).
    let (h, rows) = read_csv(&a.out.join("log.csv"));
    let heard = |robot: &str, k: u64| {
        rows.iter().filter(|r| column(&h, r, "tick") == k.to_string()).any(|r| {
            column(&h, r, "heard").split_whitespace().any(|e| e.starts_with(&format!("{robot}:")))
        })
    };
    assert!(heard("r3", 149) && heard("r5", 99), "both are heard before their faults");
    assert!((157..300).all(|k| !heard("r3", k)), "r3 heard after its crash");
    assert!((107..140).all(|k| !heard("r5", k)), "r5 heard while paused");
    assert!(heard("r5", 142), "r5 heard again after its pause");
    // The plan is in graph.csv; the disagreement is over the robots whose agents run.
    let (h, rows) = read_csv(&a.out.join("graph.csv"));
    let at = |k: u64, c: &str| {
        let row = rows.iter().find(|r| column(&h, r, "tick") == k.to_string()).unwrap();
        column(&h, row, c).to_owned()
    };
    assert_eq!((at(50, "faults"), at(50, "disagreement_robots")), ("".into(), "5".into()));
    assert_eq!(
        (at(120, "faults"), at(120, "disagreement_robots")),
        ("pause[1]".into(), "4".into())
    );
    assert_eq!(
        (at(200, "faults"), at(200, "disagreement_robots")),
        ("crash[0]".into(), "4".into())
    );
    let (h, rows) = read_csv(&a.out.join("reconvergence.csv"));
    let events: Vec<&str> = rows.iter().map(|r| column(&h, r, "event")).collect();
    assert_eq!(events, ["pause[1] healed", "crash[0]"]);
    // Planned absences make no run partial, and the silent ticks are counted.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.out.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["partial"], false, "{}", summary["missing"]);
    let silent: u64 = ["r1", "r2", "r4"]
        .iter()
        .map(|r| {
            let s: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(a.out.join(format!("agent-{r}.stats.json"))).unwrap(),
            )
            .unwrap();
            s["links"]["medium"]["total"]["silent"].as_u64().unwrap()
        })
        .sum();
    assert!(silent > 150, "ticks a neighbour was silent: {silent}");
}

#[test]
fn in_realtime_a_crash_kills_the_agent_and_a_pause_stops_and_continues_it() {
    let faults = "[[faults]]\nkind = \"crash\"\nrobot = \"r3\"\nfrom_tick = 100\n\n\
                  [[faults]]\nkind = \"pause\"\nrobot = \"r5\"\nfrom_tick = 60\nfor_ticks = 50\n";
    let base = five_robot_config().replacen("ticks = 1000 ", "ticks = 250 ", 1).replacen(
        "clock = \"lockstep\" ",
        "clock = \"realtime\" ",
        1,
    );
    let done = run_ok(&format!("{base}\n{faults}"));
    for line in [
        "crash[0]: killed agent-r3 (a planned crash)",
        "pause[1]: stopped agent-r5 (SIGSTOP)",
        "pause[1]: continued agent-r5 (SIGCONT)",
    ] {
        assert!(done.stderr.contains(line), "{line:?} in {}", done.stderr);
    }
    let ticks = logged_ticks(&done.out);
    let last = *ticks["r3"].iter().max().unwrap();
    assert!((90..=115).contains(&last), "r3 killed about tick 100: its last tick {last}");
    assert!(!done.out.join("agent-r3.stats.json").exists(), "a killed agent writes no stats");
    assert!(ticks["r5"].iter().max().unwrap() + 2 >= 250, "r5 flew on after its pause");
}

#[test]
fn in_realtime_a_skew_past_the_stamp_window_cuts_a_robot_off_and_one_within_it_does_not() {
    // For 2 s, r2's clock is 8 s ahead (past the 5 s stamp window) and r4's 1 s behind.
    let faults = "[[faults]]\nkind = \"skew\"\nrobot = \"r2\"\noffset_s = 8.0\nfrom_tick = 60\nfor_ticks = 100\n\n\
                  [[faults]]\nkind = \"skew\"\nrobot = \"r4\"\noffset_s = -1.0\nfrom_tick = 60\nfor_ticks = 100\n";
    let base = five_robot_config().replacen("ticks = 1000 ", "ticks = 250 ", 1).replacen(
        "clock = \"lockstep\" ",
        "clock = \"realtime\" ",
        1,
    );
    let done = run_ok(&format!("{base}\n{faults}"));
    let (h, rows) = read_csv(&done.out.join("log.csv"));
    // Per tick window, the share of logged rows in which `who` heard `whom` (or anybody).
    let share = |who: Option<&str>, whom: Option<&str>, ticks: std::ops::Range<u64>| {
        let picked: Vec<&Vec<String>> = rows
            .iter()
            .filter(|r| ticks.contains(&column(&h, r, "tick").parse::<u64>().unwrap()))
            .filter(|r| who.is_none_or(|w| column(&h, r, "robot") == w))
            .filter(|r| whom.is_none_or(|w| column(&h, r, "robot") != w))
            .collect();
        let hits = picked
            .iter()
            .filter(|r| {
                column(&h, r, "heard")
                    .split_whitespace()
                    .any(|e| whom.is_none_or(|w| e.starts_with(&format!("{w}:"))))
            })
            .count();
        hits as f64 / picked.len().max(1) as f64
    };
    // Past the window (and the hold time after its start) r2 is cut off both ways...
    assert_eq!(share(None, Some("r2"), 80..155), 0.0, "r2's states were accepted while skewed");
    assert_eq!(share(Some("r2"), None, 80..155), 0.0, "r2 accepted states while skewed");
    // (On L1, r3 hears r2 and r1 hears r4.)
    assert!(share(Some("r3"), Some("r2"), 185..245) > 0.9, "r2 heard again after its skew");
    // ...and 1 s within it changes nothing.
    assert!(share(Some("r1"), Some("r4"), 80..155) > 0.9, "r4's states refused at a 1 s skew");
    let bad_stamps = |robot: &str| {
        let s: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(done.out.join(format!("agent-{robot}.stats.json"))).unwrap(),
        )
        .unwrap();
        s["dropped"]["counts"]["bad_stamp"].as_u64().unwrap_or(0)
    };
    assert!(bad_stamps("r2") > 50, "r2 refused its neighbours' stamps: {}", bad_stamps("r2"));
    assert!(bad_stamps("r3") > 50, "r3 refused r2's stamps: {}", bad_stamps("r3"));
}

/// Realtime, open bus: r2's agent stopped for 8 s (SIGSTOP) once the team has converged. On
/// waking it refuses the inputs queued meanwhile and goes on at the clock's tick, instead of
/// flying its backlog of stale states and commands out in a burst; its stats record the gap.
/// While it stood still its drone flew on uncommanded (nothing bounds that), but 8 s after it
/// woke the formation on ground truth is within 0.1 m of the unpaused run's.
#[test]
fn in_realtime_an_agent_stopped_for_8_s_drops_its_backlog_and_goes_on_at_the_clocks_tick() {
    let realtime = [
        ("clock = \"lockstep\"", "clock = \"realtime\""),
        ("ticks = 1000", "ticks = 1100"),
        ("rms_from_s = 10.0", "rms_from_s = 18.0"),
    ];
    let clean = run_ok(&exp01_with(&realtime));
    let pause = "[[faults]]\nkind = \"pause\"\nrobot = \"r2\"\nfrom_tick = 100\nfor_ticks = 400\n";
    let done = run_ok(&format!("{}\n{pause}", exp01_with(&realtime)));
    assert!(done.stderr.contains("pause[0]: stopped agent-r2 (SIGSTOP)"), "{}", done.stderr);
    let stats: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(done.out.join("agent-r2.stats.json")).unwrap(),
    )
    .unwrap();
    let gaps = stats["stood_still"].as_array().unwrap();
    assert_eq!(gaps.len(), 1, "one gap: {gaps:?}");
    let (at, resumed) =
        (gaps[0]["at_tick"].as_u64().unwrap(), gaps[0]["resumed_at_tick"].as_u64().unwrap());
    assert!(gaps[0]["for_s"].as_f64().unwrap() > 7.0, "{gaps:?}");
    assert!((90..=115).contains(&at) && (480..=520).contains(&resumed), "{gaps:?}");
    assert!(
        stats["dropped"]["counts"]["backlog"].as_u64().unwrap_or(0) > 100,
        "the queue is refused: {}",
        stats["dropped"]
    );
    // No tick of the backlog was run: r2's log jumps from the pause to the clock's tick.
    let ticks = logged_ticks(&done.out);
    assert!(!ticks["r2"].iter().any(|k| (at + 2..resumed).contains(k)), "a backlog tick ran");
    assert!(ticks["r2"].iter().filter(|&&k| k >= resumed).count() > 200, "r2 flew on");
    let rms = |d: &common::Finished| {
        let s = common::summary(d);
        s["formation"]["pairs"]["r2-r1"]["truth"]["rms_m"].as_f64().unwrap()
    };
    let (paused, unpaused) = (rms(&done), rms(&clean));
    assert!(
        (paused - unpaused).abs() <= 0.1,
        "truth formation RMS {paused:.3} m paused, {unpaused:.3} m not"
    );
}

/// Realtime: the same stop, but of nobody's planning (a SIGSTOP from outside, 3 s): the run
/// completes, is reported "degraded" with r2's missed ticks, and exits 3, not 0.
#[test]
fn in_realtime_an_unplanned_stop_of_an_agent_makes_the_run_degraded_with_its_own_exit_code() {
    use nix::sys::signal::Signal;
    use std::time::Duration;
    let config = exp01_with(&[
        ("clock = \"lockstep\"", "clock = \"realtime\""),
        ("ticks = 1000", "ticks = 600"),
        ("rms_from_s = 10.0", "rms_from_s = 4.0"),
    ]);
    let run = Run::new(&config);
    let mut child = common::spawn_run(&run);
    assert!(
        common::wait_rows(&run.out().join("agent-r2.csv"), 100, Duration::from_secs(60)),
        "r2 flies"
    );
    let pid = common::pid_of(&run, "agent-r2");
    common::kill_pid(pid, Signal::SIGSTOP);
    std::thread::sleep(Duration::from_secs(3));
    common::kill_pid(pid, Signal::SIGCONT);
    let done = run.wait(&mut child);
    let stats = std::fs::read_to_string(done.out.join("agent-r2.stats.json")).unwrap_or_default();
    assert_eq!(done.status.code(), Some(3), "degraded: {}\n{stats}", done.stderr);
    let s = common::summary(&done);
    let outcome = s["run"]["outcome"].as_str().unwrap().to_owned();
    assert!(outcome.starts_with("degraded: r2 missed "), "{outcome}");
    assert!(outcome.contains("max_missed_fraction = 0.01"), "{outcome}");
    assert!(done.stderr.contains(&format!("warning: {}: {outcome}", done.out.display())));
    let missed: u64 = outcome["degraded: r2 missed ".len()..]
        .split_whitespace()
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap();
    assert!((130..=170).contains(&missed), "3 s at 50 Hz: {outcome}");
}
