//! Behaviour pinned across refactors: the lockstep `log.csv` (every column but the measured
//! `iter_us`) and the attack CSVs of Exp. 1, 8 and 16 on the oracle camera and of the
//! five-drone switching scenario must equal, value for value, the files that
//! scripts/record-behaviour recorded at the commit named in tests/fixtures/behaviour/RECORDED_AT.
//! A change that means to alter behaviour re-records them and says why in its commit.

mod common;

use common::{ORACLE, Run, root};
use flate2::read::GzDecoder;
use std::io::Read;
use std::path::Path;

/// Columns not compared: `iter_us` is measured, not computed (it differs from run to run).
const MEASURED: &[&str] = &["iter_us"];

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
/// Columns added since the recording are new information, not changed behaviour: they are
/// not compared, and a recorded column that is gone fails.
fn assert_same_table(recorded: &[u8], now: &Path, what: &str) {
    let now_bytes = std::fs::read(now).unwrap_or_else(|e| panic!("{}: {e}", now.display()));
    let (header, old) = table(recorded, what);
    let (new_header, new) = table(&now_bytes, what);
    let column_now: Vec<usize> = header
        .iter()
        .map(|h| {
            new_header
                .iter()
                .position(|n| n == h)
                .unwrap_or_else(|| panic!("{what}: recorded column {h} is gone"))
        })
        .collect();
    assert_eq!(old.len(), new.len(), "{what}: {} rows recorded, {} now", old.len(), new.len());
    let compared: Vec<usize> =
        (0..header.len()).filter(|&c| !MEASURED.contains(&header[c].as_str())).collect();
    for (row, (a, b)) in old.iter().zip(&new).enumerate() {
        for &c in &compared {
            assert_eq!(
                a[c], b[column_now[c]],
                "{what}: row {row} (robot {}, tick {}), column {}: recorded {}, now {}",
                a[0], a[1], header[c], a[c], b[column_now[c]]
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
