//! Per-iteration run logs: the rows the processes append while a run goes on, and the merged
//! table the report is made from.
//!
//! Each agent appends one [`LogRow`] per tick to `agent-<robot>.csv`, its `true_*` columns empty
//! (an agent never sees the truth); the simulator appends one [`TruthRow`] per robot per tick to
//! `truth.csv`. Rows reach the operating system as they are written ([`RowWriter`]), so a process
//! killed mid-run loses at most the tick it was writing, and a full disk is an error naming the
//! file, never a half row. After the run the launcher fills the truth in on (robot, tick) and
//! writes `log.csv` (whole, atomically), one [`LogRow`] per robot per tick. All files are CSV with a header line; an
//! empty cell is a missing value (no truth for that tick, no NIS on a missed measurement).

mod graph;
mod log_row;

pub use graph::{GraphRow, Reconvergence, graph_rows, reconvergence};
pub use log_row::{
    Association, Control, Estimate, Heard, Lie, LinkUse, LogRow, Truth, Uncertainty,
};

use crate::stats::ImageAttackStatus;
use advswarm_attacker::ImageOutcome;
use advswarm_protocol::RobotId;
use anyhow::Context;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The simulator's ground truth of one robot at tick k (metrics only; no agent reads it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthRow {
    /// Robot name.
    pub robot: String,
    /// Tick k.
    pub tick: u64,
    /// Simulation time, s.
    pub t: f64,
    /// True position, robot minus landmark, world frame, m.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// See `x`.
    pub z: f64,
    /// True velocity, world frame, m/s.
    pub vx: f64,
    /// See `vx`.
    pub vy: f64,
    /// See `vx`.
    pub vz: f64,
}

impl TruthRow {
    /// Robot `robot`'s row of tick k at time `t`, from its true position and velocity.
    pub fn new(robot: &str, tick: u64, t: f64, position: [f64; 3], velocity: [f64; 3]) -> Self {
        let ([x, y, z], [vx, vy, vz]) = (position, velocity);
        Self { robot: robot.to_owned(), tick, t, x, y, z, vx, vy, vz }
    }
}

/// Appends rows to a CSV file (a per-tick log: it cannot be renamed into place each tick, as the
/// whole-file outputs of [`crate::atomic`] are).
///
/// Each row, with the header before the first, is encoded in memory and handed to the operating
/// system in one `write`: nothing is buffered in the process, so a process killed between ticks
/// keeps every row it finished and there is nothing left to flush at exit. A write that fails (a
/// full disk) is an error naming the file, with the OS error; the writer then cuts the file back
/// to its last whole row, so that no half row is left for readers (shrinking needs no space), and
/// refuses further rows, since the process is going down with that error anyway.
pub struct RowWriter {
    path: PathBuf,
    file: File,
    /// Bytes of whole rows (and the header) in the file: where a failed write is cut back to.
    len: u64,
    /// Whether no row has been written yet, so the next one brings the header.
    first: bool,
    /// Set by a failed write.
    failed: bool,
}

impl RowWriter {
    /// Creates (truncates) `path`; the header of `T` is written with the first row.
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(Self { path: path.to_owned(), file, len: 0, first: true, failed: false })
    }

    /// Writes one row to the operating system; the error names the file.
    pub fn append<T: Serialize>(&mut self, row: &T) -> anyhow::Result<()> {
        anyhow::ensure!(
            !self.failed,
            "cannot write {}: an earlier write to it failed",
            self.path.display()
        );
        let mut encoder = csv::WriterBuilder::new()
            .has_headers(self.first)
            .buffer_capacity(1024)
            .from_writer(Vec::new());
        encoder
            .serialize(row)
            .with_context(|| format!("cannot encode a row of {}", self.path.display()))?;
        // Writing into a Vec cannot fail.
        let bytes = encoder.into_inner().map_err(|e| anyhow::anyhow!("{}", e.error()))?;
        if let Err(e) = self.file.write_all(&bytes) {
            self.failed = true;
            // Best effort: where even this fails, `read_rows` drops the torn line, naming it.
            let _ = self.file.set_len(self.len);
            return Err(e).with_context(|| format!("cannot write {}", self.path.display()));
        }
        self.len += bytes.len() as u64;
        self.first = false;
        Ok(())
    }
}

/// Reads every row of a CSV log written by [`RowWriter`]. A last line without its line end is
/// torn (its writer was killed, or its disk filled, mid-row, and the row could not be cut back):
/// it is dropped with a warning naming the file and line, since even a torn row with the right
/// number of fields may hold a cut-off number. Any other bad row is an error naming its line.
pub fn read_rows<T: DeserializeOwned>(path: &Path) -> anyhow::Result<Vec<T>> {
    read_csv(path, true)
}

/// Writes `rows` as a whole CSV file with a header line, atomically (a full disk leaves no
/// half file for a later reader).
pub fn write_rows<T: Serialize>(path: &Path, rows: &[T]) -> anyhow::Result<()> {
    crate::atomic::write_atomic_with(path, |w| {
        let mut csv = csv::Writer::from_writer(w);
        for row in rows {
            csv.serialize(row)?;
        }
        Ok(csv.flush()?)
    })
}

/// Reads every row of a hand-written CSV table (a config such as `paper-tables.csv`): the last
/// line needs no line end, and every bad row is an error naming its line.
pub fn read_table<T: DeserializeOwned>(path: &Path) -> anyhow::Result<Vec<T>> {
    read_csv(path, false)
}

fn read_csv<T: DeserializeOwned>(path: &Path, log: bool) -> anyhow::Result<Vec<T>> {
    let mut bytes =
        std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
    if log && bytes.last().is_some_and(|&b| b != b'\n') {
        let whole = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        let line = bytes[..whole].iter().filter(|&&b| b == b'\n').count() + 1;
        tracing::warn!(
            "{}:{line}: dropping a torn last line (its writer stopped mid-row)",
            path.display()
        );
        bytes.truncate(whole);
    }
    let mut reader = csv::ReaderBuilder::new().flexible(true).from_reader(bytes.as_slice());
    let headers =
        reader.headers().with_context(|| format!("{}:1: bad header", path.display()))?.clone();
    let mut rows = Vec::new();
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, csv::Position::line);
            anyhow::Error::new(e).context(format!("{}:{line}", path.display()))
        })?;
        let line = record.position().map_or(0, csv::Position::line);
        anyhow::ensure!(
            record.len() == headers.len(),
            "{}:{line}: {} fields, expected {}",
            path.display(),
            record.len(),
            headers.len()
        );
        rows.push(
            record
                .deserialize::<T>(Some(&headers))
                .with_context(|| format!("{}:{line}", path.display()))?,
        );
    }
    Ok(rows)
}

/// Fills in the truth of every row from the simulator's rows, matched on (robot, tick).
pub fn fill_truth(rows: &mut [LogRow], truth: &[TruthRow]) {
    let index: HashMap<(&str, u64), &TruthRow> =
        truth.iter().map(|t| ((t.robot.as_str(), t.tick), t)).collect();
    for row in rows {
        let t = index.get(&(row.robot.as_str(), row.tick)).copied();
        row.truth.x = t.map(|t| t.x);
        row.truth.y = t.map(|t| t.y);
        row.truth.z = t.map(|t| t.z);
        row.truth.vx = t.map(|t| t.vx);
        row.truth.vy = t.map(|t| t.vy);
        row.truth.vz = t.map(|t| t.vz);
    }
}

/// What the attacker did to one target at one tick (`attack-<robot>.csv`), from its attack log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttackRow {
    /// The attacked robot.
    pub robot: String,
    /// Tick k of the tampered frame.
    pub tick: u64,
    /// β_k: misclassification active this tick.
    pub misclassification_active: bool,
    /// Target-class boxes relabelled.
    pub relabelled: u32,
    /// Target-class boxes removed.
    pub removed: u32,
    /// Spurious boxes appended (after the real ones).
    pub spurious_added: u32,
    /// Boxes received from the simulator.
    pub boxes_in: u32,
    /// Boxes published to the agent.
    pub boxes_out: u32,
    /// The message was lost (realtime: not sent; lockstep: sent empty).
    pub lost: bool,
    /// Delay drawn for the message, s (realtime: applied; lockstep: logged only).
    pub delay_s: f64,
}

/// What the image models did to one target's camera frame at one tick
/// (`image-attack-<robot>.csv`, one row per frame answered, resends excluded).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImageAttackRow {
    /// The attacked robot.
    pub robot: String,
    /// Tick k of the frame.
    pub tick: u64,
    /// What became of the frame (all but `attacked` pass it on byte for byte).
    pub status: ImageAttackStatus,
    /// The image models active this tick, in application order, joined by `+`
    /// (`perturbation+paste+occlusion+noise`); empty when none.
    pub models: String,
    /// Pixels with at least one channel changed, input to output (before re-encoding).
    pub pixels_changed: u64,
    /// L∞ of the change, 0–255 units.
    pub linf: u8,
    /// L2 of the change over every channel of every pixel, 0–255 units.
    pub l2: f64,
    /// Copies of the target pasted.
    pub pasted: u32,
    /// Pasted copies skipped as degenerate.
    pub paste_skipped: u32,
    /// Fraction of the target's box the occlusion covered (0 when none).
    pub occluded_fraction: f64,
    /// Occlusion or paste was active but the oracle boxes had no usable target box.
    pub no_target: bool,
    /// Why the image was rejected (empty otherwise).
    pub reason: String,
}

impl ImageAttackRow {
    /// A row of `robot`'s frame at tick k with `status` and nothing changed yet.
    pub fn new(robot: &RobotId, tick: u64, status: ImageAttackStatus) -> Self {
        Self {
            robot: robot.as_str().to_owned(),
            tick,
            status,
            models: String::new(),
            pixels_changed: 0,
            linf: 0,
            l2: 0.0,
            pasted: 0,
            paste_skipped: 0,
            occluded_fraction: 0.0,
            no_target: false,
            reason: String::new(),
        }
    }

    /// The row with what the image models did (`o`) filled in.
    pub fn with_outcome(mut self, o: &ImageOutcome) -> Self {
        self.models = o.active.names();
        self.pixels_changed = o.total.pixels_changed;
        self.linf = o.total.linf;
        self.l2 = o.total.l2();
        self.pasted = o.pasted();
        self.paste_skipped = o.paste.as_ref().map_or(0, |p| p.skipped);
        self.occluded_fraction = o.occlusion.as_ref().map_or(0.0, |r| r.covered_fraction);
        self.no_target = o.no_target();
        self
    }
}

/// One drone's true pose at one instant (`virtual-tello --truth`, and the ground-truth file
/// `advswarm fly --truth` reads: motion capture gives the same columns).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PoseRow {
    /// UNIX time, s.
    pub unix_s: f64,
    /// The robot's name (the config's).
    pub robot: String,
    /// Position, robot minus landmark, world frame (FLU, landmark at the origin), m.
    pub x: f64,
    /// See `x`.
    pub y: f64,
    /// See `x`.
    pub z: f64,
    /// Attitude quaternion W←B, w first (empty when the source has none).
    pub qw: Option<f64>,
    /// See `qw`.
    pub qx: Option<f64>,
    /// See `qw`.
    pub qy: Option<f64>,
    /// See `qw`.
    pub qz: Option<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testfs::TinyTmpfs;

    fn truth(tick: u64) -> TruthRow {
        let (x, y, z, vx, vy, vz) = (1.5, -2.25, 0.7, 0.1, 0.2, 0.3);
        TruthRow { robot: "r1".into(), tick, t: tick as f64 * 0.05, x, y, z, vx, vy, vz }
    }

    #[test]
    fn a_full_disk_is_an_error_naming_the_file_and_no_row_follows_it() {
        let full = Path::new("/dev/full");
        if !full.exists() {
            eprintln!("skipped: no /dev/full");
            return;
        }
        let mut w = RowWriter::create(full).unwrap();
        let err = format!("{:#}", w.append(&truth(0)).unwrap_err());
        assert!(err.contains("cannot write /dev/full: No space left on device"), "{err}");
        let err = format!("{:#}", w.append(&truth(1)).unwrap_err());
        assert!(err.contains("/dev/full") && err.contains("earlier write"), "{err}");
    }

    #[test]
    fn a_log_filling_its_disk_ends_on_a_whole_row() {
        let Some(fs) = TinyTmpfs::mount("16k") else { return };
        let path = fs.path().join("truth.csv");
        let mut w = RowWriter::create(&path).unwrap();
        let mut written = 0;
        let err = loop {
            match w.append(&truth(written)) {
                Ok(()) => written += 1,
                Err(e) => break format!("{e:#}"),
            }
            assert!(written < 10_000, "16 KiB never filled up");
        };
        assert!(err.contains(&path.display().to_string()), "{err}");
        assert!(err.contains("No space left on device"), "{err}");
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.ends_with('\n'), "cut back to the last whole row");
        let rows: Vec<TruthRow> = read_rows(&path).unwrap();
        assert_eq!(rows.len() as u64, written);
        assert_eq!(rows.last(), Some(&truth(written - 1)));
    }

    #[test]
    fn a_torn_last_line_is_dropped_and_a_bad_row_before_it_is_an_error_naming_its_line() {
        let dir = tempfile::TempDir::new().unwrap();
        let path = dir.path().join("truth.csv");
        let mut w = RowWriter::create(&path).unwrap();
        for k in 0..3 {
            w.append(&truth(k)).unwrap();
        }
        let whole = std::fs::read_to_string(&path).unwrap();
        // Cut inside the last number: the field count is right, the value is not.
        std::fs::write(&path, &whole[..whole.len() - 2]).unwrap();
        let rows: Vec<TruthRow> = read_rows(&path).unwrap();
        assert_eq!(rows, [truth(0), truth(1)]);

        let bad = whole.replacen("r1,1,", "r1,one,", 1);
        std::fs::write(&path, bad).unwrap();
        let err = format!("{:#}", read_rows::<TruthRow>(&path).unwrap_err());
        assert!(err.contains("truth.csv:3"), "names the line: {err}");
        let short = whole.replacen(",0.3\n", "\n", 1);
        std::fs::write(&path, short).unwrap();
        let err = format!("{:#}", read_rows::<TruthRow>(&path).unwrap_err());
        assert!(err.contains("truth.csv:2: 8 fields, expected 9"), "{err}");
    }

    #[test]
    fn a_hand_written_table_needs_no_last_line_end() {
        let dir = tempfile::TempDir::new().unwrap();
        let path = dir.path().join("paper-tables.csv");
        std::fs::write(&path, "robot,tick,t,x,y,z,vx,vy,vz\nr1,0,0,1.5,-2.25,0.7,0.1,0.2,0.3")
            .unwrap();
        let rows: Vec<TruthRow> = read_table(&path).unwrap();
        assert_eq!(rows, [truth(0)]);
    }
}
