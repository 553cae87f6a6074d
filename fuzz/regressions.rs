//! The stable side of the fuzz targets, included by each crate's `tests/fuzz_regressions.rs`
//! (`#[path]`): runs a target's entry over its committed corpus (`fuzz/corpus/<target>/`) and
//! over the inputs that once failed (`<crate>/tests/fixtures/fuzz/<target>/`), so that CI keeps
//! exercising both without nightly or cargo-fuzz. A failure names every input that panicked.

use std::path::{Path, PathBuf};

/// Every file of `dir`, sorted; none when it does not exist.
fn files(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut out: Vec<PathBuf> =
        entries.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.is_file()).collect();
    out.sort();
    out
}

/// Runs `entry` on every corpus and regression input of `target`; `manifest_dir` is the
/// including crate's `CARGO_MANIFEST_DIR`. Panics, naming the inputs, if any input panicked or
/// the corpus is empty (a renamed target must not pass by running nothing).
pub fn check(manifest_dir: &str, target: &str, entry: fn(&[u8])) {
    let crate_dir = Path::new(manifest_dir);
    let Some(root) = crate_dir.ancestors().find(|d| d.join("fuzz/corpus").is_dir()) else {
        panic!("no fuzz/corpus above {}", crate_dir.display())
    };
    let corpus = files(&root.join("fuzz/corpus").join(target));
    assert!(!corpus.is_empty(), "fuzz/corpus/{target} is empty or missing");
    let fixed = files(&crate_dir.join("tests/fixtures/fuzz").join(target));
    let mut failed = Vec::new();
    for path in corpus.iter().chain(&fixed) {
        let data = match std::fs::read(path) {
            Ok(d) => d,
            Err(e) => panic!("{}: {e}", path.display()),
        };
        if std::panic::catch_unwind(|| entry(&data)).is_err() {
            failed.push(path.display().to_string());
        }
    }
    assert!(failed.is_empty(), "{target}: {} input(s) panicked: {failed:#?}", failed.len());
    eprintln!("{target}: {} corpus and {} regression inputs", corpus.len(), fixed.len());
}
