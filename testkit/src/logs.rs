//! A run's CSV logs as a test watches them.

use std::path::Path;
use std::time::{Duration, Instant};

/// Waits (at most `timeout`) until the CSV log at `path` has at least `rows` data rows (the
/// header not counted); whether it got there. A log that does not exist yet has none.
pub fn wait_rows(path: &Path, rows: usize, timeout: Duration) -> bool {
    let started = Instant::now();
    loop {
        if count_rows(path) >= rows {
            return true;
        }
        if started.elapsed() >= timeout {
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The data rows of the CSV log at `path` so far (0 when it does not exist).
pub fn count_rows(path: &Path) -> usize {
    std::fs::read_to_string(path).map_or(0, |text| text.lines().count().saturating_sub(1))
}

/// The header and rows of a CSV log, split on commas (our logs have no quoted fields).
///
/// # Errors
/// When the file cannot be read.
pub fn read_csv(path: &Path) -> std::io::Result<(Vec<String>, Vec<Vec<String>>)> {
    let text = std::fs::read_to_string(path)?;
    let mut lines = text.lines();
    let header = lines.next().unwrap_or_default().split(',').map(str::to_owned).collect();
    let rows = lines.map(|l| l.split(',').map(str::to_owned).collect()).collect();
    Ok((header, rows))
}
