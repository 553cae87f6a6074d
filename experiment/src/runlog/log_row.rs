//! One robot at one tick ([`LogRow`]), in named parts: what the filter believed, how sure it
//! was, which box it took, what it commanded, which links it used, what it lied and feared,
//! and the truth beside it. On disk it is one flat CSV line of 45 columns (`Record`, private),
//! the same bytes as ever: the parts only change how a program reads it.

use serde::{Deserialize, Serialize};

/// One robot at one tick: what its agent knew at the end of tick k, and the truth beside it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Record", into = "Record")]
pub struct LogRow {
    /// Robot name.
    pub robot: String,
    /// Tick k.
    pub tick: u64,
    /// Simulation (lockstep) or wall (realtime) time of the tick, s.
    pub t: f64,
    /// The filter's estimate after tick k.
    pub estimate: Estimate,
    /// How sure it was: P_k and what depends on it.
    pub uncertainty: Uncertainty,
    /// The tick's boxes and the one it took.
    pub association: Association,
    /// What the robot was commanded (eq. ctrl_pr, then the tilt and rc mapping).
    pub command: Control,
    /// The neighbours that entered eq. ctrl_pr, and the graph of σ(t) used.
    pub links: LinkUse,
    /// Time of the agent's computation for this tick (estimation and coordination), µs.
    pub iter_us: f64,
    /// Lockstep under `[agent] overload_s_per_box`: the loop was still busy with an earlier
    /// frame, so this tick holds that tick's estimate and command (no frame processed).
    pub busy: bool,
    /// `[attack.compromised]` on this robot: what it added to the position it published.
    pub lie: Lie,
    /// The monitors' alarms in force after this tick (`misses`, `gated`, `sight:r2`, …), in
    /// the monitors' order; empty when none (`[monitor]`).
    pub alarms: Vec<String>,
    /// The ground truth, filled in by the launcher from `truth.csv`.
    pub truth: Truth,
}

/// The filter's estimate: position robot minus landmark and velocity, world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Estimate {
    /// Position x, m.
    pub x: f64,
    /// Position y, m.
    pub y: f64,
    /// Position z, m.
    pub z: f64,
    /// Velocity x in W (the filter's v − v_ref plus v_ref), m/s.
    pub vx: f64,
    /// Velocity y, m/s.
    pub vy: f64,
    /// Velocity z, m/s.
    pub vz: f64,
}

/// How sure the filter was: the diagonal of P_k, its norm and what depends on it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Uncertainty {
    /// Position variance x, m².
    pub x: f64,
    /// Position variance y, m².
    pub y: f64,
    /// Position variance z, m².
    pub z: f64,
    /// Velocity variance x, (m/s)².
    pub vx: f64,
    /// Velocity variance y, (m/s)².
    pub vy: f64,
    /// Velocity variance z, (m/s)².
    pub vz: f64,
    /// ‖P_k‖₂.
    pub norm2: f64,
    /// Whether P_k is positive definite.
    pub positive_definite: bool,
    /// Observability ratio Tr(W_AD)/Tr(W_SD) so far (eq. obs_quality).
    pub obs_ratio: f64,
}

/// The tick's boxes and the one the gate took (eq. kalman_filter's β̄_k).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Association {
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
}

/// What the robot was commanded: tilt and vertical speed, and the Tello rc percentages.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Control {
    /// Tilt, pitch, rad.
    pub tilt_pitch: f64,
    /// Tilt, roll, rad.
    pub tilt_roll: f64,
    /// Vertical speed, m/s.
    pub vertical_speed: f64,
    /// rc roll, percent.
    pub rc_roll: i8,
    /// rc pitch, percent.
    pub rc_pitch: i8,
    /// rc throttle, percent.
    pub rc_throttle: i8,
    /// rc yaw, percent.
    pub rc_yaw: i8,
}

/// The neighbours of eq. ctrl_pr this tick.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LinkUse {
    /// Neighbours whose state entered the consensus law.
    pub used: u32,
    /// Neighbours the topology gave but whose data was missing or too old (a_ij set to 0).
    pub stale: u32,
    /// With `[coordination] resilient`: neighbour values W-MSR trimmed, x and y together.
    pub trimmed: u32,
    /// First tick of the graph of σ(t) used (the `topology` message's tick); None when none
    /// was published.
    pub topology_tick: Option<u64>,
    /// The neighbours whose state this tick received (the links that delivered: the effective
    /// a_ij > 0, before any defence left one out), each with its age.
    pub heard: Vec<Heard>,
}

/// A neighbour's state that reached this robot for a tick.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Heard {
    /// The neighbour.
    pub robot: String,
    /// How many ticks older than the tick before it the state was (0: the state of k − 1;
    /// a message delayed by d is ⌈d / T_s⌉ old in lockstep).
    pub age_ticks: u64,
}

impl Heard {
    /// The log's `heard` column: `r2:0 r5:3`.
    pub fn column(heard: &[Heard]) -> String {
        let parts: Vec<String> =
            heard.iter().map(|h| format!("{}:{}", h.robot, h.age_ticks)).collect();
        parts.join(" ")
    }

    /// The `heard` column read back; an entry that is not `name:age` is an error naming it.
    pub fn parse_column(text: &str) -> Result<Vec<Heard>, String> {
        text.split_whitespace()
            .map(|part| {
                let (robot, age) = part
                    .rsplit_once(':')
                    .ok_or_else(|| format!("heard: {part:?} is not name:age"))?;
                let age_ticks = age
                    .parse()
                    .map_err(|_| format!("heard: {part:?}: the age is no tick count"))?;
                Ok(Heard { robot: robot.to_owned(), age_ticks })
            })
            .collect()
    }
}

/// `[attack.compromised]`: what a compromised robot added to the position it published (the
/// lie its neighbours heard), m; None for an honest robot.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Lie {
    /// Added to x, m.
    pub x: Option<f64>,
    /// Added to y, m.
    pub y: Option<f64>,
}

/// The ground truth beside the estimate: robot minus landmark, world frame; None in the
/// agent's own file and where the simulator logged no truth for the tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Truth {
    /// Position x, m.
    pub x: Option<f64>,
    /// Position y, m.
    pub y: Option<f64>,
    /// Position z, m.
    pub z: Option<f64>,
    /// Velocity x, m/s.
    pub vx: Option<f64>,
    /// Velocity y, m/s.
    pub vy: Option<f64>,
    /// Velocity z, m/s.
    pub vz: Option<f64>,
}

impl LogRow {
    /// The alarms as the CSV column has them: space-separated, empty when none.
    pub fn alarms_text(&self) -> String {
        self.alarms.join(" ")
    }
}

/// A [`LogRow`] as its CSV line has it: one column per field, in this order (the header).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Record {
    /// Robot name.
    robot: String,
    /// Tick k.
    tick: u64,
    /// Simulation (lockstep) or wall (realtime) time of the tick, s.
    t: f64,
    /// Estimated position, robot minus landmark, world frame, m.
    est_x: f64,
    /// See `est_x`.
    est_y: f64,
    /// See `est_x`.
    est_z: f64,
    /// Estimated velocity in W (the filter's v − v_ref plus v_ref), m/s.
    est_vx: f64,
    /// See `est_vx`.
    est_vy: f64,
    /// See `est_vx`.
    est_vz: f64,
    /// Diagonal of P_k: position variances, m².
    p_x: f64,
    /// See `p_x`.
    p_y: f64,
    /// See `p_x`.
    p_z: f64,
    /// Diagonal of P_k: velocity variances, (m/s)².
    p_vx: f64,
    /// See `p_vx`.
    p_vy: f64,
    /// See `p_vx`.
    p_vz: f64,
    /// ‖P_k‖₂.
    p_norm2: f64,
    /// Whether a position was associated this tick (β̄_k = 1).
    accepted: bool,
    /// Index in the frame's boxes of the associated one (the attacker appends its spurious
    /// boxes after the real ones, so an index past them means a spurious box got through).
    accepted_box: Option<u32>,
    /// Boxes received this tick.
    candidates: u32,
    /// Boxes rejected this tick, all reasons together.
    rejected: u32,
    /// Normalised innovation squared of the accepted position.
    nis: Option<f64>,
    /// Observability ratio Tr(W_AD)/Tr(W_SD) so far (eq. obs_quality).
    obs_ratio: f64,
    /// Whether P_k is positive definite.
    positive_definite: bool,
    /// Commanded tilt, pitch, rad.
    tilt_pitch: f64,
    /// Commanded tilt, roll, rad.
    tilt_roll: f64,
    /// Commanded vertical speed, m/s.
    vertical_speed: f64,
    /// Tello rc roll, percent.
    rc_roll: i8,
    /// Tello rc pitch, percent.
    rc_pitch: i8,
    /// Tello rc throttle, percent.
    rc_throttle: i8,
    /// Tello rc yaw, percent.
    rc_yaw: i8,
    /// Neighbours whose state entered the consensus law this tick.
    neighbours_used: u32,
    /// Neighbours the topology gave but whose data was missing or too old (a_ij set to 0).
    neighbours_stale: u32,
    /// With `[coordination] resilient`: neighbour values W-MSR trimmed, x and y together.
    #[serde(default)]
    neighbours_trimmed: u32,
    /// First tick of the graph of σ(t) this tick used (the `topology` message's tick); empty
    /// when none was published.
    #[serde(default)]
    topology_tick: Option<u64>,
    /// The neighbours whose state this tick received, `name:age_ticks` separated by spaces.
    #[serde(default)]
    heard: String,
    /// Time of the agent's computation for this tick (estimation and coordination), µs.
    iter_us: f64,
    /// Lockstep under `[agent] overload_s_per_box`: the loop was still busy with an earlier
    /// frame, so this tick holds that tick's estimate and command (no frame processed).
    #[serde(default)]
    busy: bool,
    /// `[attack.compromised]` on this robot: what it added to the x position it published
    /// (the lie its neighbours heard), m; empty for an honest robot.
    #[serde(default)]
    lie_x: Option<f64>,
    /// See `lie_x`.
    #[serde(default)]
    lie_y: Option<f64>,
    /// The monitors' alarms in force after this tick, space-separated (`misses gated
    /// sight:r2`); empty when none.
    #[serde(default)]
    alarms: String,
    /// True position, robot minus landmark, W, m: filled in by the launcher from `truth.csv`,
    /// empty in the agent's own file and where the simulator logged no truth for the tick.
    true_x: Option<f64>,
    /// See `true_x`.
    true_y: Option<f64>,
    /// See `true_x`.
    true_z: Option<f64>,
    /// True velocity, W, m/s (as `true_x`).
    true_vx: Option<f64>,
    /// See `true_vx`.
    true_vy: Option<f64>,
    /// See `true_vx`.
    true_vz: Option<f64>,
}

impl TryFrom<Record> for LogRow {
    type Error = String;

    fn try_from(r: Record) -> Result<Self, String> {
        let heard = Heard::parse_column(&r.heard)?;
        Ok(LogRow {
            robot: r.robot,
            tick: r.tick,
            t: r.t,
            estimate: Estimate {
                x: r.est_x,
                y: r.est_y,
                z: r.est_z,
                vx: r.est_vx,
                vy: r.est_vy,
                vz: r.est_vz,
            },
            uncertainty: Uncertainty {
                x: r.p_x,
                y: r.p_y,
                z: r.p_z,
                vx: r.p_vx,
                vy: r.p_vy,
                vz: r.p_vz,
                norm2: r.p_norm2,
                positive_definite: r.positive_definite,
                obs_ratio: r.obs_ratio,
            },
            association: Association {
                accepted: r.accepted,
                accepted_box: r.accepted_box,
                candidates: r.candidates,
                rejected: r.rejected,
                nis: r.nis,
            },
            command: Control {
                tilt_pitch: r.tilt_pitch,
                tilt_roll: r.tilt_roll,
                vertical_speed: r.vertical_speed,
                rc_roll: r.rc_roll,
                rc_pitch: r.rc_pitch,
                rc_throttle: r.rc_throttle,
                rc_yaw: r.rc_yaw,
            },
            links: LinkUse {
                used: r.neighbours_used,
                stale: r.neighbours_stale,
                trimmed: r.neighbours_trimmed,
                topology_tick: r.topology_tick,
                heard,
            },
            iter_us: r.iter_us,
            busy: r.busy,
            lie: Lie { x: r.lie_x, y: r.lie_y },
            alarms: r.alarms.split_whitespace().map(str::to_owned).collect(),
            truth: Truth {
                x: r.true_x,
                y: r.true_y,
                z: r.true_z,
                vx: r.true_vx,
                vy: r.true_vy,
                vz: r.true_vz,
            },
        })
    }
}

impl From<LogRow> for Record {
    fn from(row: LogRow) -> Self {
        let alarms = row.alarms_text();
        let LogRow {
            robot, tick, t, estimate: e, uncertainty: u, association: a, command: c, ..
        } = row;
        let (l, lie, truth) = (row.links, row.lie, row.truth);
        Record {
            robot,
            tick,
            t,
            est_x: e.x,
            est_y: e.y,
            est_z: e.z,
            est_vx: e.vx,
            est_vy: e.vy,
            est_vz: e.vz,
            p_x: u.x,
            p_y: u.y,
            p_z: u.z,
            p_vx: u.vx,
            p_vy: u.vy,
            p_vz: u.vz,
            p_norm2: u.norm2,
            accepted: a.accepted,
            accepted_box: a.accepted_box,
            candidates: a.candidates,
            rejected: a.rejected,
            nis: a.nis,
            obs_ratio: u.obs_ratio,
            positive_definite: u.positive_definite,
            tilt_pitch: c.tilt_pitch,
            tilt_roll: c.tilt_roll,
            vertical_speed: c.vertical_speed,
            rc_roll: c.rc_roll,
            rc_pitch: c.rc_pitch,
            rc_throttle: c.rc_throttle,
            rc_yaw: c.rc_yaw,
            neighbours_used: l.used,
            neighbours_stale: l.stale,
            neighbours_trimmed: l.trimmed,
            topology_tick: l.topology_tick,
            heard: Heard::column(&l.heard),
            iter_us: row.iter_us,
            busy: row.busy,
            lie_x: lie.x,
            lie_y: lie.y,
            alarms,
            true_x: truth.x,
            true_y: truth.y,
            true_z: truth.z,
            true_vx: truth.vx,
            true_vy: truth.vy,
            true_vz: truth.vz,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Heard;

    #[test]
    fn the_heard_column_reads_back_and_a_bad_entry_is_an_error_naming_it() {
        let heard = vec![
            Heard { robot: "r2".into(), age_ticks: 0 },
            Heard { robot: "r10".into(), age_ticks: 3 },
        ];
        assert_eq!(Heard::column(&heard), "r2:0 r10:3");
        assert_eq!(Heard::parse_column("r2:0 r10:3"), Ok(heard));
        assert_eq!(Heard::parse_column(""), Ok(Vec::new()));
        assert!(Heard::parse_column("r2").unwrap_err().contains("\"r2\" is not name:age"));
        assert!(Heard::parse_column("r2:-1").unwrap_err().contains("no tick count"));
    }
}
