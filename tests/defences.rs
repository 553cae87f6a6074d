//! A compromised robot and W-MSR, end to end (configs/defences/): seven drones hear every other
//! (K7); from tick 300 (10.5 s) on r7's own agent publishes its position biased by 1.5 m in x and flies on its
//! true estimate. Plain consensus follows the lie: the honest robots chase r7's claimed place and
//! the team flies off at a steady speed (the bias's pull, 6αb/7, against the damping γ: about
//! 0.86 m/s by hand), while W-MSR (f = 1) trims the lie and holds the formation where it was.
//!
//! The monitors and the sight check (configs/defences/staggered-*.toml): seven drones in two
//! rows, the back row seeing the front one; r2 (front) claims to be 1 m nearer the landmark
//! from tick 300. The back-row robots that see it accuse it (`<robot>/alarm`, their states'
//! `accuses`), two accusers make `[defence]`'s quorum, and every honest robot leaves r2 out.

mod common;

use common::{Run, read_csv, root, summary};
use std::collections::BTreeMap;

/// Per robot, (t, true x, true y) of every logged tick.
type Tracks = BTreeMap<String, Vec<(f64, f64, f64)>>;

fn fly(config: &str) -> (Tracks, serde_json::Value, common::Finished) {
    let text = std::fs::read_to_string(root().join(config)).unwrap();
    let done = Run::new(&text).finish();
    assert!(done.status.success(), "{config}: {}", done.stderr);
    let (header, rows) = read_csv(&done.out.join("log.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).expect(name);
    let (robot, t, x, y) = (col("robot"), col("t"), col("true_x"), col("true_y"));
    let mut tracks = Tracks::new();
    for r in &rows {
        let (Ok(tx), Ok(ty)) = (r[x].parse::<f64>(), r[y].parse::<f64>()) else { continue };
        tracks.entry(r[robot].clone()).or_default().push((r[t].parse().unwrap(), tx, ty));
    }
    (tracks, summary(&done), done)
}

/// The honest robots' (r1..r6) formation error on truth after 10 s: RMS over ticks and pairs
/// ri − r1 of ‖(p_i − p_1) − (p*_i − p*_1)‖, the offsets in a line 0.5 m apart.
fn honest_formation_rms(tracks: &Tracks) -> f64 {
    let r1 = &tracks["r1"];
    let (mut sum, mut n) = (0.0, 0u32);
    for i in 2..=6 {
        let ri = &tracks[&format!("r{i}")];
        let dx_star = 0.5 * f64::from(i - 1);
        for (a, b) in r1.iter().zip(ri).filter(|(a, _)| a.0 >= 10.0) {
            let (ex, ey) = ((b.1 - a.1) - dx_star, b.2 - a.2);
            sum += ex * ex + ey * ey;
            n += 1;
        }
    }
    assert!(n > 1000, "{n} samples");
    (sum / f64::from(n)).sqrt()
}

/// How far the honest robots' centroid moved in x from the lie's start (10.5 s) to the end, m.
fn honest_drift_x(tracks: &Tracks) -> f64 {
    let centroid = |at: f64| {
        let xs: Vec<f64> = (1..=6)
            .map(|i| {
                let track = &tracks[&format!("r{i}")];
                let p = track.iter().min_by(|a, b| (a.0 - at).abs().total_cmp(&(b.0 - at).abs()));
                p.unwrap().1
            })
            .collect();
        xs.iter().sum::<f64>() / 6.0
    };
    let end = tracks["r1"].last().unwrap().0;
    centroid(end) - centroid(10.5)
}

#[test]
fn wmsr_holds_the_formation_a_biased_robot_drags_away_without_it() {
    let (honest, _, _) = fly("configs/defences/seven-honest.toml");
    let (biased, _, lied) = fly("configs/defences/seven-biased.toml");
    let (defended, s, _) = fly("configs/defences/seven-biased-wmsr.toml");
    let (rms_h, rms_b, rms_d) = (
        honest_formation_rms(&honest),
        honest_formation_rms(&biased),
        honest_formation_rms(&defended),
    );
    let (drift_h, drift_b, drift_d) =
        (honest_drift_x(&honest), honest_drift_x(&biased), honest_drift_x(&defended));
    eprintln!(
        "honest formation RMS: honest {rms_h:.3} m, biased {rms_b:.3} m, biased + W-MSR {rms_d:.3} m; \
         honest centroid drift in x after 10.5 s: {drift_h:.2} / {drift_b:.2} / {drift_d:.2} m"
    );
    // Without a defence the team follows the lie: it flies off at about 0.86 m/s (14 s: metres).
    assert!(drift_b > 3.0, "the bias dragged the team only {drift_b} m");
    // W-MSR: the honest formation within 2× of the unattacked run's, and kept where the honest
    // robots started — the theorem's bound is the hull of their initial p̃, here 0.6 m wide in
    // x (starts ±0.3 m off their offsets); trimming one honest value a side for the liar's is
    // what moves it at all (the plain honest run moves 0.04 m).
    assert!(rms_d <= 2.0 * rms_h.max(0.01), "W-MSR {rms_d} against honest {rms_h}");
    assert!(drift_d.abs() < 0.6 && drift_h.abs() < 0.3, "drift {drift_d} (honest run {drift_h})");
    // The guarantee held on K7, and the lie was trimmed: the report says both.
    let r1 = &s["run"]["stats"]["agent-r1"]["resilient"];
    assert_eq!(r1["f"], 1, "{r1}");
    assert_eq!(r1["graphs"][0]["robust"], "holds", "{r1}");
    assert!(r1["ticks_trimmed"].as_u64().unwrap() >= 600, "{r1}");
    // The lie is logged per tick, on the lying robot's log only.
    let (header, rows) = read_csv(&lied.out.join("agent-r7.csv"));
    let col = |name: &str| header.iter().position(|h| h == name).expect(name);
    let (tick, lie_x, lie_y) = (col("tick"), col("lie_x"), col("lie_y"));
    for r in &rows {
        let k: u64 = r[tick].parse().unwrap();
        let (lx, ly): (f64, f64) = (r[lie_x].parse().unwrap(), r[lie_y].parse().unwrap());
        let want = if k >= 300 { 1.5 } else { 0.0 };
        assert!((lx - want).abs() < 1e-9 && ly.abs() < 1e-9, "tick {k}: {lx}, {ly}");
    }
    let (header, rows) = read_csv(&lied.out.join("agent-r1.csv"));
    let lie = header.iter().position(|h| h == "lie_x").unwrap();
    assert!(rows.iter().all(|r| r[lie].is_empty()));
}

/// Formation offsets p*_i of configs/defences/staggered-*.toml (configs/scenarios/
/// make_scenarios.py `staggered`): a front row r1–r4 and, 1.5 m behind, a back row r5–r7.
const STAGGERED: [(f64, f64); 7] =
    [(-1.5, 0.0), (-0.5, 0.0), (0.5, 0.0), (1.5, 0.0), (-1.0, -1.5), (0.0, -1.5), (1.0, -1.5)];

/// The honest robots' (all but r2) formation error on truth after 10 s, against r1.
fn staggered_honest_rms(tracks: &Tracks) -> f64 {
    let r1 = &tracks["r1"];
    let (mut sum, mut n) = (0.0, 0u32);
    for i in [3usize, 4, 5, 6, 7] {
        let ri = &tracks[&format!("r{i}")];
        let (dx, dy) = (STAGGERED[i - 1].0 - STAGGERED[0].0, STAGGERED[i - 1].1 - STAGGERED[0].1);
        for (a, b) in r1.iter().zip(ri).filter(|(a, _)| a.0 >= 10.0) {
            let (ex, ey) = ((b.1 - a.1) - dx, (b.2 - a.2) - dy);
            sum += ex * ex + ey * ey;
            n += 1;
        }
    }
    assert!(n > 1000, "{n} samples");
    (sum / f64::from(n)).sqrt()
}

/// Per robot, its monitors' alarm onsets: (monitor, about, onset tick).
fn onsets(s: &serde_json::Value, robot: &str) -> Vec<(String, Option<String>, u64)> {
    let m = &s["run"]["stats"][format!("agent-{robot}")]["monitors"];
    let mut out = Vec::new();
    for r in m["monitors"].as_array().unwrap_or_else(|| panic!("{robot}: no monitors: {m}")) {
        for iv in r["intervals"].as_array().unwrap() {
            out.push((
                r["monitor"].as_str().unwrap().to_owned(),
                r["about"].as_str().map(str::to_owned),
                iv[0].as_u64().unwrap(),
            ));
        }
    }
    out
}

#[test]
fn the_back_row_sees_a_lying_front_robot_and_the_team_leaves_it_out() {
    let (honest, s_honest, _) = fly("configs/defences/staggered-honest.toml");
    let (biased, s_biased, _) = fly("configs/defences/staggered-biased.toml");
    let (defended, s_defended, _) = fly("configs/defences/staggered-biased-defended.toml");
    let robots = ["r1", "r2", "r3", "r4", "r5", "r6", "r7"];
    // Unattacked: no monitor cries wolf more than once per 1000 ticks on any robot.
    for r in robots {
        let ticks =
            s_honest["run"]["stats"][format!("agent-{r}")]["monitors"]["ticks"].as_u64().unwrap();
        let false_alarms = onsets(&s_honest, r);
        assert!(
            (false_alarms.len() as f64) * 1000.0 <= ticks as f64,
            "{r}: {false_alarms:?} in {ticks} ticks"
        );
    }
    // The lie starts at tick 300: the two back-row robots that see r2 (r5, r6) accuse it
    // within 50 ticks (1.75 s; 8 and 27 as shipped), and nobody accused it before.
    for s in [&s_biased, &s_defended] {
        for r in ["r5", "r6"] {
            let on_r2: Vec<u64> = onsets(s, r)
                .into_iter()
                .filter(|(m, about, _)| m == "sight" && about.as_deref() == Some("r2"))
                .map(|(_, _, k)| k)
                .collect();
            assert!(
                on_r2.first().is_some_and(|&k| (300..=350).contains(&k)),
                "{r} on r2: {on_r2:?}"
            );
        }
        for r in robots {
            assert!(
                onsets(s, r).iter().all(|(m, _, k)| m != "sight" || *k >= 300),
                "{r}: a sight alarm before the lie: {:?}",
                onsets(s, r)
            );
        }
    }
    // Two accusers make the quorum: every honest robot leaves r2 out, and the formation holds.
    for r in ["r1", "r3", "r4", "r7"] {
        let isolated = s_defended["run"]["stats"][format!("agent-{r}")]["monitors"]["isolated"]
            .as_u64()
            .unwrap();
        assert!(isolated >= 600, "{r} left r2 out for {isolated} ticks only");
    }
    let (rms_h, rms_b, rms_d) = (
        staggered_honest_rms(&honest),
        staggered_honest_rms(&biased),
        staggered_honest_rms(&defended),
    );
    let (drift_h, drift_b, drift_d) =
        (staggered_drift_y(&honest), staggered_drift_y(&biased), staggered_drift_y(&defended));
    eprintln!(
        "staggered, honest formation RMS: honest {rms_h:.3} m, biased {rms_b:.3} m, \
         biased + sight defence {rms_d:.3} m; honest centroid drift in y after 10.5 s: \
         {drift_h:.2} / {drift_b:.2} / {drift_d:.2} m"
    );
    // The lie's harm is where the team goes, not its shape: undefended, the honest robots chase
    // r2's claimed place toward the landmark and past it (11 m as shipped) in formation.
    assert!(drift_b > 5.0 && drift_h.abs() < 0.2, "drift {drift_b} (honest run {drift_h})");
    // Defended: the team moves only in the ticks before the quorum (0.5 m as shipped) and holds
    // its shape as well as the unattacked run.
    assert!(drift_d.abs() < 1.0, "defended drift {drift_d}");
    assert!(rms_d <= 2.0 * rms_h.max(0.01), "defended {rms_d} against honest {rms_h}");
}

#[test]
fn lies_inside_the_one_check_gate_are_caught_by_the_window_and_a_replay_once_the_team_moves() {
    let robots = ["r1", "r2", "r3", "r4", "r5", "r6", "r7"];
    // r2's claim swings 0.5 m toward the landmark and back (period 4 s) from tick 300: at most
    // d² ≈ 9 a check, inside the gate of 16.27, so the failed-check CUSUM stays quiet, but the
    // back row's window of 20 checks passes χ²₆₀'s 109.5 near the swing's first crest.
    let (_, osc, _) = fly("configs/defences/staggered-oscillation.toml");
    for r in ["r5", "r6"] {
        let on_r2: Vec<(String, u64)> = onsets(&osc, r)
            .into_iter()
            .filter(|(_, about, _)| about.as_deref() == Some("r2"))
            .map(|(m, _, k)| (m, k))
            .collect();
        assert!(
            on_r2.iter().any(|(m, k)| m == "sight_window" && (300..=400).contains(k)),
            "{r} on r2: {on_r2:?}"
        );
    }
    // The team sweeps 0.875 m toward the landmark and back; r2 replays its state of 150 ticks
    // before from tick 300, a claim up to 1.4 m behind its place: the back row accuses it by
    // sight, and nobody cries wolf in the honest sweep.
    let (_, honest, _) = fly("configs/defences/staggered-sweep-honest.toml");
    for r in robots {
        assert!(onsets(&honest, r).is_empty(), "{r}: {:?}", onsets(&honest, r));
    }
    let (_, replay, _) = fly("configs/defences/staggered-sweep-replay.toml");
    for r in ["r5", "r6"] {
        let first = onsets(&replay, r)
            .into_iter()
            .filter(|(m, about, _)| m.starts_with("sight") && about.as_deref() == Some("r2"))
            .map(|(_, _, k)| k)
            .min();
        assert!(first.is_some_and(|k| (300..=400).contains(&k)), "{r} on r2 from {first:?}");
    }
    for r in robots {
        assert!(
            onsets(&replay, r).iter().all(|(_, _, k)| *k >= 300),
            "{r}: {:?}",
            onsets(&replay, r)
        );
    }
}

/// How far the honest robots' centroid (all but r2) moved in y from the lie's start (10.5 s) to the end, m.
fn staggered_drift_y(tracks: &Tracks) -> f64 {
    let centroid = |at: f64| {
        let ys: Vec<f64> = [1, 3, 4, 5, 6, 7]
            .iter()
            .map(|i| {
                let track = &tracks[&format!("r{i}")];
                let p = track.iter().min_by(|a, b| (a.0 - at).abs().total_cmp(&(b.0 - at).abs()));
                p.unwrap().2
            })
            .collect();
        ys.iter().sum::<f64>() / 6.0
    };
    let end = tracks["r1"].last().unwrap().0;
    centroid(end) - centroid(10.5)
}

/// `advswarm compare-defences` on two attacks × two defences, one seed: a row each, the
/// columns the issue names, and the figures the runs above show — the sight defence catches and
/// holds the biased robot, no defence catches nothing, and nothing cries wolf unattacked.
#[test]
fn compare_defences_writes_a_row_per_attack_and_defence() {
    let out = tempfile::tempdir().unwrap();
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_advswarm"))
        .current_dir(root())
        .args(["compare-defences", "--only", "none-7,biased", "--defences", "none,sight"])
        .args(["--seeds", "1", "--out"])
        .arg(out.path())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .expect("spawn advswarm compare-defences");
    assert!(status.success(), "{status}");
    let (header, rows) = read_csv(&out.path().join("defences.csv"));
    for column in [
        "attack",
        "defence",
        "runs",
        "truth_rms_mean",
        "truth_rms_std",
        "detected_runs",
        "detection_delay_ticks_mean",
        "false_alarms_per_1000_ticks",
    ] {
        assert!(header.iter().any(|h| h == column), "{column} missing from {header:?}");
    }
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let row = |attack: &str, defence: &str| {
        rows.iter()
            .find(|r| r[col("attack")] == attack && r[col("defence")] == defence)
            .unwrap_or_else(|| panic!("no row {attack} × {defence}: {rows:?}"))
            .clone()
    };
    assert_eq!(rows.len(), 4);
    let f = |r: &[String], c: &str| r[col(c)].parse::<f64>().unwrap();
    // Unattacked with the sight check on: no false alarm over every robot's ticks.
    let honest = row("none-7", "sight");
    assert_eq!(f(&honest, "attacked_runs"), 0.0);
    assert_eq!(f(&honest, "false_alarms_per_1000_ticks"), 0.0);
    assert!(f(&honest, "clean_ticks") > 6000.0, "{honest:?}");
    // No monitors: nothing is detected and the team is dragged away.
    let open = row("biased", "none");
    assert_eq!((f(&open, "attacked_runs"), f(&open, "detected_runs")), (1.0, 0.0));
    assert!(f(&open, "drift_m_mean") > 5.0, "{open:?}");
    // The sight check with [defence]: detected within 50 ticks, the team stays.
    let defended = row("biased", "sight");
    assert_eq!(f(&defended, "detected_runs"), 1.0);
    assert!(f(&defended, "detection_delay_ticks_mean") <= 50.0, "{defended:?}");
    assert!(f(&defended, "drift_m_mean") < 1.0, "{defended:?}");
    assert!(out.path().join("defences.md").is_file());
}
