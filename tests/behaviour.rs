//! Behaviour pinned across refactors: the lockstep `log.csv` (every column but the measured
//! `iter_us`) and the attack CSVs of Exp. 1, 8 and 16 on the oracle camera and of the
//! five-drone switching scenario must equal, value for value, the files that
//! scripts/record-behaviour recorded at the commit named in tests/fixtures/behaviour/RECORDED_AT
//! (the commit before issue 13's re-layering). A change that means to alter behaviour
//! re-records them and says why. A column added since is inserted into the recorded files with
//! the value every row of those runs has (`busy` = false: issue 16's overload model is off;
//! `neighbours_trimmed` = 0 and `lie_x`, `lie_y` empty: issue 19's W-MSR and compromised robot
//! are off), so the recorded values of the other columns stay the ones recorded. The monitors'
//! `alarms` column was inserted empty and is not compared: it observes the run (no `[defence]`
//! acts on it in these configs), and what it says is pinned by tests/defences.rs.

mod common;

use common::{ORACLE, Run, root};
use flate2::read::GzDecoder;
use std::io::Read;
use std::path::Path;

/// Columns not compared: `iter_us` is measured, not computed (it differs from run to run);
/// `alarms` came after the recording (see the module docs).
const MEASURED: &[&str] = &["iter_us", "alarms"];

fn fixture(name: &str) -> Vec<u8> {
    let path = root().join("tests/fixtures/behaviour").join(name);
    let file = std::fs::File::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut text = Vec::new();
    GzDecoder::new(file).read_to_end(&mut text).expect("fixture is gzip");
    text
}

fn table(bytes: &[u8], what: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let mut reader = csv::Reader::from_reader(bytes);
    let header: Vec<String> = reader
        .headers()
        .unwrap_or_else(|e| panic!("{what}: {e}"))
        .iter()
        .map(str::to_owned)
        .collect();
    let rows = reader
        .records()
        .map(|r| r.unwrap_or_else(|e| panic!("{what}: {e}")).iter().map(str::to_owned).collect())
        .collect();
    (header, rows)
}

/// Asserts that `now` has the recorded table's columns and values, measured columns aside.
fn assert_same_table(recorded: &[u8], now: &Path, what: &str) {
    let now_bytes = std::fs::read(now).unwrap_or_else(|e| panic!("{}: {e}", now.display()));
    let (header, old) = table(recorded, what);
    let (new_header, new) = table(&now_bytes, what);
    assert_eq!(header, new_header, "{what}: columns changed");
    assert_eq!(old.len(), new.len(), "{what}: {} rows recorded, {} now", old.len(), new.len());
    let compared: Vec<usize> =
        (0..header.len()).filter(|&c| !MEASURED.contains(&header[c].as_str())).collect();
    for (row, (a, b)) in old.iter().zip(&new).enumerate() {
        for &c in &compared {
            assert_eq!(
                a[c], b[c],
                "{what}: row {row} (robot {}, tick {}), column {}: recorded {}, now {}",
                a[0], a[1], header[c], a[c], b[c]
            );
        }
    }
}

/// Runs a config (on the oracle camera) and compares its files with the recorded ones.
fn check(name: &str, config: &str, attacked: &[&str]) {
    let text = std::fs::read_to_string(root().join(config)).expect("config");
    let text = text.replace("source = \"detector\"", ORACLE);
    let done = Run::new(&text).finish();
    assert!(done.status.success(), "{name}: {}", done.stderr);
    assert_same_table(&fixture(&format!("{name}.log.csv.gz")), &done.out.join("log.csv"), name);
    for robot in attacked {
        let file = format!("attack-{robot}.csv");
        assert_same_table(
            &fixture(&format!("{name}.{file}.gz")),
            &done.out.join(&file),
            &format!("{name} {file}"),
        );
    }
}

#[test]
fn exp01_is_unchanged() {
    check("exp01", "configs/paper/exp01.toml", &[]);
}

#[test]
fn exp08_and_its_attack_log_are_unchanged() {
    check("exp08", "configs/paper/exp08.toml", &["r2"]);
}

#[test]
fn exp16_and_its_attack_log_are_unchanged() {
    check("exp16", "configs/paper/exp16.toml", &["r2"]);
}

#[test]
fn five_drone_switching_is_unchanged() {
    check("five-drone-switching", "configs/scenarios/five-drone-switching.toml", &[]);
}
