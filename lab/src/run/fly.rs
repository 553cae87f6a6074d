//! `advswarm fly CONFIG`: the formation on real Tellos. The launcher is the Zenoh router (or
//! joins a deployment's, `[network]`), starts one agent per drone — each connects to its Tello
//! at `robots[i].tello`, takes off, decodes its H.264 video, detects, estimates and flies its rc
//! — the attacker when `[attack]` is given, and the coordinator, which publishes the run's
//! clock and σ(t) once every drone is in the air and stops the run (every drone lands) at the
//! end, on a signal, or when an agent is lost. The report is `advswarm run`'s, from the logs: a
//! flight measures its estimates, their covariance, missed measurements and the attack's
//! accounting; where the formation truly was comes only from outside, a motion-capture file
//! (`--truth`, CSV of UNIX time and position per robot, as `advswarm virtual-tello --truth`
//! writes), mapped onto the run's ticks by the coordinator's clock.

use super::{Executed, Launch, execute_as};
use advswarm_experiment::Experiment;
use advswarm_experiment::rundir::RunDir;
use advswarm_experiment::runlog::PoseRow;
use advswarm_experiment::runlog::{self, TruthRow};
use advswarm_experiment::stats::CoordinatorStats;
use anyhow::Context;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `advswarm fly`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct FlyArgs {
    /// The flight's experiment file: `[tello] virtual = false`, every robot's `tello` address,
    /// `[perception] source = "detector"` (configs/flight/two-tellos.toml is the template).
    pub config: PathBuf,
    /// Output directory (default: out/<experiment name>). Existing run files in it are replaced.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Ground truth for the report: a CSV with columns unix_s, robot, x, y, z (m, robot minus
    /// landmark in the world frame; optional qw, qx, qy, qz), e.g. from motion capture.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Seed of the run's random draws (the attacker's), overriding `experiment.seed`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Connect to every drone and run its preflight (SDK, battery, state, video, the landmark
    /// in view), print what each found, and take nobody off. Exit status 0 when all passed.
    #[arg(long)]
    pub preflight_only: bool,
    /// Record every sample of the flight (camera frames, detections, states...) into
    /// `run.mcap` in the output directory: the only way to re-run the estimator and the
    /// defences on real perception later (`advswarm replay --mcap`; docs/recording.md).
    #[arg(long)]
    pub record: bool,
}

/// Runs `advswarm fly`.
pub fn fly(args: &FlyArgs) -> anyhow::Result<ExitCode> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    let launch = Launch::Fly { truth: args.truth.clone(), preflight_only: args.preflight_only };
    let done: Executed = runtime.block_on(execute_as(
        &args.config,
        args.seed,
        args.out.clone(),
        true,
        launch,
        args.record,
    ))?;
    Ok(done.exit_code())
}

/// What a flight needs of its config beyond what every run is checked for.
pub(super) fn check(exp: &Experiment, path: &Path) -> anyhow::Result<()> {
    let at = || path.display().to_string();
    let Some(t) = &exp.tello else {
        anyhow::bail!("{}: advswarm fly flies Tellos: the config needs a [tello] section", at());
    };
    anyhow::ensure!(
        !t.virtual_drones,
        "{}: [tello] virtual = true: the simulator's drones are flown by advswarm run; a flight \
         needs virtual = false and every robot's address",
        at()
    );
    // Nothing but the drones' own cameras sees the landmark in a flight.
    anyhow::ensure!(
        exp.perception.uses_detector(),
        "{}: [perception] source = \"oracle\" needs the simulator: a flight detects on the \
         drones' video (source = \"detector\", [tello] video = true)",
        at()
    );
    Ok(())
}

/// A flight that never took off (no-go, or a preflight only): prints every drone's preflight
/// and returns whether it is a success — every drone ready, for a preflight only. `None`: the
/// team took off (or the coordinator left no stats), and the flight's report follows.
pub(super) fn grounded(run: &RunDir, exp: &Experiment) -> Option<bool> {
    let stats: CoordinatorStats =
        advswarm_experiment::rundir::read_json(&run.coordinator_stats()).ok()?;
    if stats.took_off {
        return None;
    }
    let preflights: Vec<advswarm_protocol::Preflight> =
        advswarm_experiment::rundir::read_json(&run.preflight_json()).unwrap_or_default();
    eprintln!("preflight of {} ({} drones):", exp.experiment.name, exp.robots.len());
    for p in &preflights {
        eprint!(
            "{}",
            advswarm_experiment::preflight::describe(p.header.robot.as_str(), &p.drone, &p.checks)
        );
    }
    let all_ready =
        !preflights.is_empty() && preflights.iter().all(advswarm_protocol::Preflight::passed);
    let why = if stats.ended_by.is_empty() { "the coordinator stopped" } else { &stats.ended_by };
    if all_ready && stats.ended_by == "preflight only" {
        eprintln!(
            "every drone is ready; nobody took off (--preflight-only). {}",
            run.preflight_json().display()
        );
        return Some(true);
    }
    eprintln!("nobody took off: {why}. Fix what is marked FAILED and run again.");
    Some(false)
}

/// Writes the run's `truth.csv` from a pose file by UNIX time: each robot's position at each
/// tick's time on the run's clock (the coordinator's origin), interpolated between the poses
/// around it (any capture rate, no aliasing against the clock's); a tick with no pose within
/// [`MAX_POSE_GAP_S`] on either side has none. Rows of robots not in the experiment, and rows
/// with non-finite numbers, are left out.
pub(super) fn truth_from(path: &Path, run: &RunDir, exp: &Experiment) -> anyhow::Result<()> {
    let stats: CoordinatorStats = advswarm_experiment::rundir::read_json(&run.coordinator_stats())
        .context("the coordinator's clock origin (coordinator.stats.json)")?;
    anyhow::ensure!(stats.start_unix_ns > 0, "the run's clock never started");
    let poses: Vec<PoseRow> = runlog::read_rows(path)?;
    let rows = truth_rows(&poses, exp, stats.start_unix_ns);
    anyhow::ensure!(
        !rows.is_empty(),
        "no pose of a robot of {} during the run",
        exp.experiment.name
    );
    advswarm_experiment::atomic::write_atomic_with(&run.truth_csv(), |w| {
        let mut out = csv::Writer::from_writer(w);
        for row in &rows {
            out.serialize(row)?;
        }
        Ok(out.flush()?)
    })
}

/// The longest time between two poses that a tick between them is interpolated across, s.
pub const MAX_POSE_GAP_S: f64 = 0.25;

/// The poses as truth rows of the run's ticks (see [`truth_from`]), robot by robot.
fn truth_rows(poses: &[PoseRow], exp: &Experiment, start_unix_ns: u64) -> Vec<TruthRow> {
    let dt = exp.tick_s();
    let start_s = start_unix_ns as f64 * 1e-9;
    let mut per_robot: BTreeMap<usize, Vec<(f64, [f64; 3])>> = BTreeMap::new();
    for p in poses {
        let Some(i) = exp.robot_index(&p.robot) else { continue };
        if [p.unix_s, p.x, p.y, p.z].iter().all(|v| v.is_finite()) {
            per_robot.entry(i).or_default().push((p.unix_s - start_s, [p.x, p.y, p.z]));
        }
    }
    let mut out = Vec::new();
    for (i, mut track) in per_robot {
        track.sort_by(|a, b| a.0.total_cmp(&b.0));
        let robot = exp.robots[i].name.clone();
        let mut j = 0;
        for k in 0..exp.experiment.ticks {
            let t = k as f64 * dt;
            // The last pose at or before t, and the one after it.
            while j + 1 < track.len() && track[j + 1].0 <= t {
                j += 1;
            }
            let (Some(&(ta, a)), Some(&(tb, b))) = (track.get(j), track.get(j + 1)) else { break };
            if ta > t || tb - ta > MAX_POSE_GAP_S || tb <= ta {
                continue;
            }
            let w = (t - ta) / (tb - ta);
            let at = |c: usize| a[c] + w * (b[c] - a[c]);
            let v = |c: usize| (b[c] - a[c]) / (tb - ta);
            out.push(TruthRow {
                robot: robot.clone(),
                tick: k,
                t,
                x: at(0),
                y: at(1),
                z: at(2),
                vx: v(0),
                vy: v(1),
                vz: v(2),
            });
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(unix_s: f64, robot: &str, x: f64) -> PoseRow {
        PoseRow {
            unix_s,
            robot: robot.into(),
            x,
            y: -3.0,
            z: 0.7,
            qw: None,
            qx: None,
            qy: None,
            qz: None,
        }
    }

    #[test]
    fn poses_by_unix_time_are_interpolated_onto_the_ticks_of_the_run_clock() {
        let config = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
            .join("configs/scenarios/tello-virtual.toml");
        let exp = Experiment::load(&config).expect("config");
        // 50 Hz: tick k at k / 50 s on the run's clock, which starts at UNIX 1000 s. r1 moves
        // along x at 1 m/s, captured every 30 ms from before the start; r2 is seen twice, far
        // apart; r9 is no robot of ours; a NaN row is unusable.
        let start_ns = 1_000_000_000_000;
        let mut poses: Vec<PoseRow> = (0..11)
            .map(|n| pose(999.99 + 0.03 * n as f64, "r1", -0.01 + 0.03 * n as f64))
            .collect();
        poses.push(pose(f64::NAN, "r1", 0.0));
        poses.push(pose(1000.0, "r2", -0.9));
        poses.push(pose(1001.0, "r2", -0.9));
        poses.push(pose(1000.0, "r9", 0.0));
        poses.reverse(); // any order
        let rows = truth_rows(&poses, &exp, start_ns);
        assert!(
            rows.iter().all(|r| r.robot == "r1"),
            "r2's poses are too far apart to interpolate"
        );
        // Ticks 0..=14 lie inside r1's poses (the last at 0.29 s): x = t, vx = 1.
        let ticks: Vec<u64> = rows.iter().map(|r| r.tick).collect();
        assert_eq!(ticks, (0..=14).collect::<Vec<_>>());
        for r in &rows {
            assert!((r.x - r.t).abs() < 1e-9 && (r.vx - 1.0).abs() < 1e-9, "{r:?}");
            assert!((r.t - r.tick as f64 / 50.0).abs() < 1e-12 && r.y == -3.0);
        }
    }
}
