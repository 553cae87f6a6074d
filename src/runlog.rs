//! Per-iteration run logs: the rows the processes append while a run goes on, and the merged
//! table the report is made from.
//!
//! Each agent appends one [`LogRow`] per tick to `agent-<robot>.csv`, its `true_*` columns empty
//! (an agent never sees the truth); the simulator appends one [`TruthRow`] per robot per tick to
//! `truth.csv`. Rows are flushed as they are written, so a process killed mid-run loses at most
//! the tick it was writing. After the run the launcher fills the truth in on (robot, tick) and
//! writes `log.csv`, one [`LogRow`] per robot per tick. All files are CSV with a header line; an
//! empty cell is a missing value (no truth for that tick, no NIS on a missed measurement).

use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

/// One robot at one tick: what its agent knew at the end of tick k, and the truth beside it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogRow {
    /// Robot name.
    pub robot: String,
    /// Tick k.
    pub tick: u64,
    /// Simulation (lockstep) or wall (realtime) time of the tick, s.
    pub t: f64,
    /// Estimated position, robot minus landmark, world frame, m.
    pub est_x: f64,
    /// See `est_x`.
    pub est_y: f64,
    /// See `est_x`.
    pub est_z: f64,
    /// Estimated velocity in W (the filter's v − v_ref plus v_ref), m/s.
    pub est_vx: f64,
    /// See `est_vx`.
    pub est_vy: f64,
    /// See `est_vx`.
    pub est_vz: f64,
    /// Diagonal of P_k: position variances, m².
    pub p_x: f64,
    /// See `p_x`.
    pub p_y: f64,
    /// See `p_x`.
    pub p_z: f64,
    /// Diagonal of P_k: velocity variances, (m/s)².
    pub p_vx: f64,
    /// See `p_vx`.
    pub p_vy: f64,
    /// See `p_vx`.
    pub p_vz: f64,
    /// ‖P_k‖₂.
    pub p_norm2: f64,
    /// Whether a position was associated this tick (β̄_k = 1).
    pub accepted: bool,
    /// Index in the frame's boxes of the associated one (the attacker appends its spurious
    /// boxes after the real ones, so an index past them means a spurious box got through).
    pub accepted_box: Option<u32>,
    /// Boxes received this tick.
    pub candidates: u32,
    /// Boxes rejected this tick, all reasons together.
    pub rejected: u32,
    /// Normalised innovation squared of the accepted position.
    pub nis: Option<f64>,
    /// Observability ratio Tr(W_AD)/Tr(W_SD) so far (eq. obs_quality).
    pub obs_ratio: f64,
    /// Whether P_k is positive definite.
    pub positive_definite: bool,
    /// Commanded tilt, pitch, rad.
    pub tilt_pitch: f64,
    /// Commanded tilt, roll, rad.
    pub tilt_roll: f64,
    /// Commanded vertical speed, m/s.
    pub vertical_speed: f64,
    /// Tello rc roll, percent.
    pub rc_roll: i8,
    /// Tello rc pitch, percent.
    pub rc_pitch: i8,
    /// Tello rc throttle, percent.
    pub rc_throttle: i8,
    /// Tello rc yaw, percent.
    pub rc_yaw: i8,
    /// Neighbours whose state entered the consensus law this tick.
    pub neighbours_used: u32,
    /// Neighbours the topology gave but whose data was missing or too old (a_ij set to 0).
    pub neighbours_stale: u32,
    /// First tick of the graph of σ(t) this tick used (the `topology` message's tick); empty
    /// when none was published.
    #[serde(default)]
    pub topology_tick: Option<u64>,
    /// Time of the agent's computation for this tick (estimation and coordination), µs.
    pub iter_us: f64,
    /// True position, robot minus landmark, W, m: filled in by the launcher from `truth.csv`,
    /// empty in the agent's own file and where the simulator logged no truth for the tick.
    pub true_x: Option<f64>,
    /// See `true_x`.
    pub true_y: Option<f64>,
    /// See `true_x`.
    pub true_z: Option<f64>,
    /// True velocity, W, m/s (as `true_x`).
    pub true_vx: Option<f64>,
    /// See `true_vx`.
    pub true_vy: Option<f64>,
    /// See `true_vx`.
    pub true_vz: Option<f64>,
}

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

/// Appends rows to a CSV file, flushing each one so that a killed process keeps what it wrote.
pub struct RowWriter {
    inner: csv::Writer<BufWriter<File>>,
}

impl RowWriter {
    /// Creates (truncates) `path` and writes the header of `T` with the first row.
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(Self { inner: csv::Writer::from_writer(BufWriter::new(file)) })
    }

    /// Writes one row and flushes it to the operating system.
    pub fn append<T: Serialize>(&mut self, row: &T) -> anyhow::Result<()> {
        self.inner.serialize(row)?;
        self.inner.flush()?;
        Ok(())
    }
}

/// Reads every row of a CSV file written by [`RowWriter`]. A torn last line (the writer was
/// killed mid-row) is dropped with a warning; any other bad row is an error naming its line.
pub fn read_rows<T: for<'de> Deserialize<'de>>(path: &Path) -> anyhow::Result<Vec<T>> {
    let mut reader = csv::ReaderBuilder::new()
        .flexible(true)
        .from_path(path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let records: Vec<_> = reader.records().collect();
    let headers = reader.headers()?.clone();
    let mut rows = Vec::with_capacity(records.len());
    let last = records.len().saturating_sub(1);
    for (i, record) in records.into_iter().enumerate() {
        let parsed = record.map_err(anyhow::Error::from).and_then(|r| {
            if r.len() != headers.len() {
                anyhow::bail!("{} fields, expected {}", r.len(), headers.len());
            }
            Ok(r.deserialize::<T>(Some(&headers))?)
        });
        match parsed {
            Ok(row) => rows.push(row),
            Err(e) if i == last => {
                tracing::warn!("{}: dropping a torn last row: {e}", path.display());
            }
            Err(e) => anyhow::bail!("{}:{}: {e}", path.display(), i + 2),
        }
    }
    Ok(rows)
}

/// Fills in the truth of every row from the simulator's rows, matched on (robot, tick).
pub fn fill_truth(rows: &mut [LogRow], truth: &[TruthRow]) {
    let index: HashMap<(&str, u64), &TruthRow> =
        truth.iter().map(|t| ((t.robot.as_str(), t.tick), t)).collect();
    for row in rows {
        let t = index.get(&(row.robot.as_str(), row.tick)).copied();
        row.true_x = t.map(|t| t.x);
        row.true_y = t.map(|t| t.y);
        row.true_z = t.map(|t| t.z);
        row.true_vx = t.map(|t| t.vx);
        row.true_vy = t.map(|t| t.vy);
        row.true_vz = t.map(|t| t.vz);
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
