//! A compromised robot and W-MSR, end to end (configs/defences/): seven drones hear every other
//! (K7); from 6 s on r7's own agent publishes its position biased by 1.5 m in x and flies on its
//! true estimate. Plain consensus follows the lie: the honest robots chase r7's claimed place and
//! the team flies off at a steady speed (the bias's pull, 6αb/7, against the damping γ: about
//! 0.86 m/s by hand), while W-MSR (f = 1) trims the lie and holds the formation where it was.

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

/// How far the honest robots' centroid moved in x from 6 s (the lie starts) to the end, m.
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
    centroid(end) - centroid(6.0)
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
         honest centroid drift in x after 6 s: {drift_h:.2} / {drift_b:.2} / {drift_d:.2} m"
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
