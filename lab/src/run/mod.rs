//! `advswarm run CONFIG`: one experiment end to end. The launcher is the Zenoh router (no daemon
//! to start), spawns the simulator and one agent per robot as separate OS processes of this same
//! binary, shows progress, and when they are done joins their logs into `log.csv` and writes
//! `summary.json`, `report.md` and the plots.
//!
//! The run's outcome is the truth about every process: a child that dies, stops before the stop
//! tick or outstays it fails the run (exit status non-zero, `run.outcome` naming the process,
//! its tick and the signal; `verdict.rs`), whether the others flew on (realtime) or not.

mod binary;
pub mod fly;
mod lab;
pub(crate) mod process;
mod supervise;
mod tee;
mod verdict;

use crate::report::{self, ReportInput, RobotInfo};
use advswarm_bus::security::{self, Identity};
use advswarm_bus::{self as bus, Inbound};
use advswarm_experiment::Experiment;
use advswarm_experiment::atomic::{self, write_atomic, write_atomic_with};
use advswarm_experiment::outcome::{Cause, Failure, Outcome};
use advswarm_experiment::role::Role as SecurityRole;
use advswarm_experiment::role::Role;
use advswarm_experiment::rundir::{self, RunDir};
use advswarm_experiment::runlog::{self, LogRow, TruthRow};
use advswarm_experiment::stats::RunStats;
use advswarm_experiment::summary::MissingLog;
use advswarm_experiment::summary::Summary;
use anyhow::Context;
pub use binary::{ChildExecutable, child_executable, running_as_advswarm, set_child_executable};
use process::Child;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};
use supervise::{Ended, Supervisor, Watch};
use tokio::sync::mpsc;
use verdict::Verdict;

/// Arguments of `advswarm run`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// Experiment file (TOML), e.g. configs/paper/exp01.toml.
    pub config: PathBuf,
    /// Seed, overriding `experiment.seed`.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output directory (default: out/<experiment name>). Existing run files in it are replaced.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Record every sample of the run into `run.mcap` in the output directory (the launcher's
    /// router hears them all; docs/recording.md).
    #[arg(long)]
    pub record: bool,
    /// No simulator: a recording of a lockstep run (`--record`) takes the world's seat, tick by
    /// tick, for fresh agents (and no attacker: its outputs are recorded). The agents' logs
    /// are then the recorded run's.
    #[arg(long, value_name = "FILE.mcap")]
    pub play: Option<PathBuf>,
}

/// Arguments of `advswarm report`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, clap::Args)]
pub struct ReportArgs {
    /// The experiment file the processes ran with.
    #[arg(long)]
    pub config: PathBuf,
    /// The directory holding the processes' files (truth.csv, agent-<robot>.csv, *.stats.json),
    /// gathered from every host; log.csv, summary.json, report.md and plots/ are written there.
    #[arg(long)]
    pub out: PathBuf,
    /// The seed the run used (for the report), overriding `experiment.seed`.
    #[arg(long)]
    pub seed: Option<u64>,
}

/// Runs `advswarm report`: the launcher's last step, for runs started by hand across hosts.
/// Nothing is known of how those processes ended, but their logs tell whether they reached the
/// stop tick: one that did not fails the report (non-zero exit, named in `run.outcome`).
pub fn report(args: &ReportArgs) -> anyhow::Result<ExitCode> {
    let exp = Experiment::load(&args.config)?;
    let seed = args.seed.unwrap_or(exp.experiment.seed);
    let run = RunDir::new(&args.out);
    let mut verdict = Verdict::default();
    for failure in verdict::from_logs(&run, &exp) {
        verdict.add(failure);
    }
    let (outcome, failures) = verdict.outcome(None, Outcome::ByHand);
    let run_stats = RunStats {
        outcome: outcome.clone(),
        failures,
        stats: process::collect_stats(&run, &exp),
        ..RunStats::default()
    };
    let summary = gather_and_report(&exp, &run, seed, &args.config, run_stats)?;
    eprintln!("{summary}");
    eprintln!("wrote {}/log.csv, summary.json, report.md, plots/", args.out.display());
    if outcome.is_failure() {
        eprintln!("error: {}: {outcome}", args.out.display());
        return Ok(ExitCode::FAILURE);
    }
    Ok(ExitCode::SUCCESS)
}

/// Runs `advswarm run`.
pub fn run(args: &RunArgs) -> anyhow::Result<ExitCode> {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .context("cannot start the async runtime")?;
    // Children are spawned from this thread alone (the future block_on runs here): their
    // parent-death signal is tied to the thread that spawned them (process::die_with_launcher).
    let launch = match &args.play {
        Some(file) => Launch::Play { recording: file.clone() },
        None => Launch::Simulate,
    };
    let done = runtime.block_on(execute_as(
        &args.config,
        args.seed,
        args.out.clone(),
        true,
        launch,
        args.record,
    ))?;
    Ok(if done.completed { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

/// How a run ended.
pub struct Executed {
    /// Whether every process did its part (false: a failure or an interrupt, reported; the
    /// summary's `run.outcome` says which).
    pub completed: bool,
    /// Wall time of the whole run, s.
    pub wall_s: f64,
}

/// Runs one experiment: the launcher's whole job. `verbose` prints the banner, progress and
/// headline; otherwise only failures are printed (for `advswarm reproduce`).
pub async fn execute(
    config_path: &Path,
    seed: Option<u64>,
    out: Option<PathBuf>,
    verbose: bool,
) -> anyhow::Result<Executed> {
    execute_as(config_path, seed, out, verbose, Launch::Simulate, false).await
}

/// What a launch runs the agents against.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Launch {
    /// `advswarm run`: the simulator's world (and its virtual Tellos, with `[tello]`).
    Simulate,
    /// `advswarm fly`: real drones at `robots[i].tello`, a coordinator for the clock and σ(t),
    /// and the ground truth from a motion-capture file, if one is given.
    Fly {
        /// `--truth`: poses by UNIX time ([`crate::tello::PoseRow`]).
        truth: Option<PathBuf>,
        /// `--preflight-only`: every drone's checks, and nobody takes off.
        preflight_only: bool,
    },
    /// `advswarm run --play`: a recorded lockstep run in the world's seat (`advswarm play
    /// --lockstep`, under the simulator's process name), its run nonce, no attacker.
    Play {
        /// The recording.
        recording: PathBuf,
    },
}

/// [`execute`] for either kind of launch.
pub async fn execute_as(
    config_path: &Path,
    seed: Option<u64>,
    out: Option<PathBuf>,
    verbose: bool,
    launch: Launch,
    record: bool,
) -> anyhow::Result<Executed> {
    let started = Instant::now();
    let exp = Experiment::load(config_path)?;
    let real = exp.tello.as_ref().is_some_and(|t| !t.virtual_drones);
    match &launch {
        // The simulator's world is not the room a real drone flies in.
        Launch::Simulate => anyhow::ensure!(
            !real,
            "{}: [tello] virtual = false flies real drones: use advswarm fly (docs/hardware.md)",
            config_path.display()
        ),
        Launch::Play { recording } => {
            anyhow::ensure!(
                exp.experiment.clock == advswarm_experiment::ClockKind::Lockstep
                    && exp.tello.is_none()
                    && exp.netlab.is_none()
                    && !exp.security.mode.is_secure(),
                "{}: --play replays lockstep runs of the simulator on an open bus (no [tello], \
                 [netlab] or [security])",
                config_path.display()
            );
            anyhow::ensure!(
                recording.is_file(),
                "--play {}: no such recording",
                recording.display()
            );
        }
        Launch::Fly { .. } => fly::check(&exp, config_path)?,
    }
    let seed = seed.unwrap_or(exp.experiment.seed);
    let out = out.unwrap_or_else(|| Path::new("out").join(&exp.experiment.name));
    let run = RunDir::new(&out);
    // A recording's nonce is the run's: its payloads go out verbatim.
    let run_id = match &launch {
        Launch::Play { recording } => {
            let same = |a: &Path, b: &Path| {
                std::fs::canonicalize(a)
                    .ok()
                    .is_some_and(|a| std::fs::canonicalize(b).ok() == Some(a))
            };
            anyhow::ensure!(
                !same(recording, &run.mcap()),
                "--play {}: that is the output directory's own recording; give another --out",
                recording.display()
            );
            advswarm_nodes::play::run_of(recording)?
        }
        _ => run_nonce(),
    };
    prepare_out_dir(&run, &exp)?;
    let config = run.config();
    let text = std::fs::read(config_path)
        .with_context(|| format!("cannot read {}", config_path.display()))?;
    write_atomic(&config, &text)?;

    let listen = process::resolve_listen(&exp.network.listen)?;
    // With [netlab]: namespaces, veths and the lab's routers first; the agents reach this
    // router over a Unix socket, which crosses namespaces.
    // Credentials before the lab: its routers take the rules too.
    let credentials = secure_bus(&exp, &run, &listen)?;
    let mut lab = match &exp.netlab {
        Some(spec) => Some(lab::LabRun::start(spec, &exp, &out, credentials.as_deref())?),
        None => None,
    };
    let mut endpoints = vec![listen.clone()];
    if let Some(l) = &lab {
        endpoints.push(l.world_endpoint());
    }
    let router_identity = credentials.as_ref().map(|dir| Identity {
        mode: exp.security.mode,
        dir: dir.clone(),
        role: SecurityRole::Router(None),
        swarm: exp.swarm().as_str().to_owned(),
    });
    let session = match bus::open_router(&endpoints, exp.network.lease_ms, router_identity).await {
        Ok(s) => s,
        Err(e) => {
            if let Some(l) = lab.take() {
                l.stop().await;
            }
            return Err(e);
        }
    };
    let connect = if exp.network.connect.is_empty() {
        vec![listen.clone()]
    } else {
        exp.network.connect.clone()
    };
    // The launcher's router hears every sample of the run: the recorder subscribes to them all
    // before any process starts.
    let recording = if record {
        let keys = advswarm_bus::record::default_keys(Some(exp.swarm()));
        let mut metadata = advswarm_bus::record::metadata(Some(&exp), Some(config_path), &keys);
        metadata.insert("seed".into(), seed.to_string());
        metadata.insert("run_id".into(), run_id.to_string());
        let options = advswarm_bus::record::RecorderOptions {
            metadata,
            when_idle: true,
            ..Default::default()
        };
        let recorder = advswarm_bus::record::Recorder::create(&run.mcap(), options)?;
        let subscriber = advswarm_bus::record::subscribe(&session, &keys, recorder.sink()).await?;
        Some((recorder, subscriber))
    } else {
        None
    };
    let (tx, mut clock_rx) = mpsc::unbounded_channel::<Inbound<()>>();
    let swarm = exp.swarm().clone();
    let _clock = bus::subscribe(
        &session,
        advswarm_protocol::Key::clock(swarm.clone()).to_key_expr(),
        (),
        tx,
    )
    .await?;

    if verbose {
        eprintln!(
            "advswarm {} {}: {} robots, {} ticks, {}, seed {seed}, router {}{}, output {}",
            if matches!(launch, Launch::Fly { .. }) { "fly" } else { "run" },
            exp.experiment.name,
            exp.robots.len(),
            exp.experiment.ticks,
            exp.experiment.clock.as_str(),
            exp.security.mode.endpoint(&listen),
            match &credentials {
                Some(dir) => format!(" ({} bus, credentials {})", exp.security.mode, dir.display()),
                None => String::new(),
            },
            out.display()
        );
    }
    let tello = process::virtual_tello_addresses(&exp)?;
    let common = process::CommonArgs {
        config: config.clone(),
        seed,
        run_id,
        out: out.clone(),
        connect,
        tello,
        credentials,
    };
    // Before any process starts: whoever joins the run from outside reads its nonce here.
    let identity = advswarm_experiment::stats::RunIdentity { run_id: common.run_id, seed };
    rundir::write_json(&run.run_json(), &identity)?;
    let mut children = Vec::new();
    let mut watch = Watch { run: common.run_id, ..Watch::default() };
    let mut verdict = Verdict::default();
    let spawned = spawn_children(&exp, &common, lab.as_mut(), &mut children, &run, &launch);
    let ended = match spawned {
        Ok(()) => {
            let mut sup = Supervisor {
                exp: &exp,
                run: &run,
                watch: &mut watch,
                verdict: &mut verdict,
                verbose,
                progress: None,
            };
            sup.supervise(&mut children, &mut clock_rx, lab.as_mut()).await
        }
        Err(e) => Err(e),
    };
    let ended = ended.unwrap_or_else(|e| {
        verdict.add(Failure::new(
            "launcher",
            watch.tick,
            Cause::Error { message: format!("{e:#}") },
        ));
        Ended::Failed
    });
    // Drones in the air get a landing's time; a second signal meanwhile cuts their motors.
    let grace = exp.tello.as_ref().map_or(process::STOP_GRACE, |t| {
        Duration::try_from_secs_f64(t.link.manoeuvre_timeout_s + 5.0).unwrap_or(process::STOP_GRACE)
    });
    process::stop_all_within(&mut children, grace, supervise::launcher_signal()).await;
    let netlab = match lab {
        Some(l) => Some(l.stop().await),
        None => None,
    };
    if let Some((recorder, subscriber)) = recording {
        // Every process has exited: what they sent last is at most in flight.
        recorder
            .settle(advswarm_bus::record::RUN_SETTLE_QUIET, advswarm_bus::record::SETTLE_MAX)
            .await;
        drop(subscriber);
        let stats = recorder.finish()?;
        rundir::write_json(&run.recorder_stats(), &stats)?;
        if verbose {
            eprintln!("{}", advswarm_bus::record::summary_line(&stats, started.elapsed()));
        }
    }
    if let Err(e) = session.close().await {
        tracing::warn!("closing the router session: {e}");
    }
    // Every process has exited: their logs are final. An interrupted run stopped them on
    // purpose, so its short logs are no one's failure.
    while let Ok(m) = clock_rx.try_recv() {
        watch.hear(&m.payload.to_bytes());
    }
    if let Ended::Done = ended
        && !watch.stopped
    {
        let owner = Role::clock_owner(&exp);
        let tick = verdict::tick_of(&run, &exp, &owner, watch.tick);
        verdict.add(Failure::new(owner.name(), tick, Cause::NoStopTick));
    }
    let interrupted = match &ended {
        Ended::Interrupted(signal) => Some(*signal),
        Ended::Done | Ended::Failed => {
            for failure in verdict::from_logs(&run, &exp) {
                verdict.add(failure);
            }
            None
        }
    };
    let (outcome, failures) = verdict.outcome(interrupted, Outcome::Completed);
    let wall_s = started.elapsed().as_secs_f64();
    let run_stats = RunStats {
        run_id: Some(common.run_id),
        wall_s: Some(wall_s),
        outcome: outcome.clone(),
        failures,
        processes: Some(children.iter().map(Child::status).collect()),
        stats: process::collect_stats(&run, &exp),
        // A launched run always has the key, null without a lab.
        netlab: Some(netlab),
    };
    // A flight that never left the ground has no logs to report: its preflight is the result.
    if let Launch::Fly { .. } = &launch
        && let Some(grounded) = fly::grounded(&run, &exp)
    {
        return Ok(Executed { completed: grounded, wall_s });
    }
    if let Launch::Fly { truth: Some(path), .. } = &launch
        && let Err(e) = fly::truth_from(path, &run, &exp)
    {
        eprintln!("warning: {}: no ground truth for the report: {e:#}", path.display());
    }
    let summary = match gather_and_report(&exp, &run, seed, config_path, run_stats) {
        Ok(summary) => summary,
        Err(e) => {
            // The run's own failure first: a full disk usually fails a process before it fails
            // the report, and that process's error is the one to read.
            if !outcome.is_completed() {
                eprintln!("error: {}: {outcome}", out.display());
            }
            return Err(e);
        }
    };
    if verbose {
        eprintln!("{summary}");
        eprintln!(
            "wrote {}/log.csv, summary.json, report.md, plots/ in {wall_s:.2} s",
            out.display()
        );
    }
    if !outcome.is_completed() {
        eprintln!("error: {}: {outcome}", out.display());
    }
    Ok(Executed { completed: outcome.is_completed(), wall_s })
}

/// The credentials directory of a run on a secure bus (None on an open one): the experiment's
/// `security.credentials`, checked for every role now so that a bad one stops the run before
/// anything starts; else new ones in the run directory, valid for the router's `listen` host.
fn secure_bus(exp: &Experiment, run: &RunDir, listen: &str) -> anyhow::Result<Option<PathBuf>> {
    let mode = exp.security.mode;
    if !mode.is_secure() {
        return Ok(None);
    }
    let dir = match &exp.security.credentials {
        Some(dir) => {
            let dir = std::path::absolute(dir)
                .with_context(|| format!("security.credentials {dir:?}"))?;
            let layout = security::layout::Layout::new(&dir);
            for role in SecurityRole::all(exp) {
                layout.check(exp.swarm().as_str(), &role, mode).with_context(|| {
                    format!("[security] mode = {:?}: role {role} cannot join", mode.as_str())
                })?;
            }
            dir
        }
        None => {
            let dir = std::path::absolute(run.credentials())
                .context("the run's credentials directory")?;
            // The router's certificate must name the address the others connect to.
            let host = listen
                .split_once('/')
                .and_then(|(_, a)| a.rsplit_once(':'))
                .map(|(h, _)| h.trim_matches(['[', ']']).to_owned())
                .filter(|h| !h.is_empty());
            let mut router_hosts: Vec<String> = host.into_iter().collect();
            if let Some(spec) = &exp.netlab {
                let addresses = crate::netlab::Lab::router_addresses(spec)?;
                router_hosts.extend(addresses.iter().map(|a| a.to_string()));
            }
            let plan = security::credentials::Plan { days: security::PER_RUN_DAYS, router_hosts };
            security::credentials::make(exp, &dir, &plan).with_context(|| {
                format!("cannot make the run's credentials in {}", dir.display())
            })?;
            dir
        }
    };
    Ok(Some(dir))
}

/// Spawns the agents (in their lab namespaces with [netlab]), the attacker and the simulator,
/// and writes `processes.json` (which pid is which, for whoever watches the run).
fn spawn_children(
    exp: &Experiment,
    common: &process::CommonArgs,
    mut lab: Option<&mut lab::LabRun>,
    children: &mut Vec<Child>,
    run: &RunDir,
    launch: &Launch,
) -> anyhow::Result<()> {
    if let Some(l) = lab.as_deref_mut() {
        l.follow(exp, 0, 0.0)?; // the links of the graph at tick 0
    }
    for (i, robot) in exp.robots.iter().enumerate() {
        let role = Role::Agent(exp.robot_id(i).clone());
        children.push(match lab.as_deref() {
            Some(l) => {
                let ns = l.netns(&robot.name);
                let common =
                    process::CommonArgs { connect: vec![l.world_endpoint()], ..common.clone() };
                Child::spawn_in(role, &common, ns.as_deref(), &l.agent_args(&robot.name)?)?
            }
            None => Child::spawn(role, common)?,
        });
    }
    if let Launch::Play { recording } = launch {
        // The attacker's outputs are in the recording.
        children.push(Child::spawn_player(common, recording)?);
        return write_processes(run, children, lab.as_deref());
    }
    if !exp.attack_targets().is_empty() {
        children.push(Child::spawn(Role::Attacker, common)?);
    }
    let extra = match launch {
        Launch::Fly { preflight_only: true, .. } => vec!["--preflight-only".to_owned()],
        _ => Vec::new(),
    };
    children.push(Child::spawn_in(Role::clock_owner(exp), common, None, &extra)?);
    write_processes(run, children, lab.as_deref())
}

/// Writes `processes.json`: every process running for the run, the lab's too. Written once the
/// children are spawned, and again when the lab restarts a router, so that whoever watches the
/// run (or makes sure none of it is left) knows the new router's pid rather than the dead one's.
fn write_processes(
    run: &RunDir,
    children: &[Child],
    lab: Option<&lab::LabRun>,
) -> anyhow::Result<()> {
    let mut pids: Vec<_> = children.iter().map(Child::status).collect();
    if let Some(l) = lab {
        pids.extend(l.children.iter().map(Child::status));
    }
    rundir::write_json(&run.processes_json(), &pids)
}

/// Removes the files an earlier run left in `run` (only ours), so no stale log is merged.
fn prepare_out_dir(run: &RunDir, exp: &Experiment) -> anyhow::Result<()> {
    std::fs::create_dir_all(run.logs())
        .with_context(|| format!("cannot create {}", run.root().display()))?;
    // Process logs are appended to (a restarted lab router keeps its history): start empty.
    if let Ok(entries) = std::fs::read_dir(run.logs()) {
        for e in entries.flatten() {
            if e.path().extension().is_some_and(|x| x == "log") {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
    let mut stale = vec![
        run.truth_csv(),
        run.log_csv(),
        run.summary_json(),
        run.report_md(),
        run.sim_stats(),
        run.attacker_stats(),
        run.coordinator_stats(),
        run.preflight_json(),
        run.mcap(),
        run.recorder_stats(),
    ];
    // The temporary files of an earlier run's writers killed mid-write, beside every file that
    // is written whole (the others are replaced anyway).
    let plots = report::FIGURES
        .iter()
        .flat_map(|f| ["png", "svg"].map(|x| run.plots().join(format!("{f}.{x}"))));
    for whole in [run.config(), run.processes_json()].into_iter().chain(stale.clone()).chain(plots)
    {
        atomic::remove_stale_temps(&whole)?;
    }
    for r in &exp.robots {
        atomic::remove_stale_temps(&run.agent_stats(&r.name))?;
        stale.push(run.agent_csv(&r.name));
        stale.push(run.agent_stats(&r.name));
        stale.push(run.attack_csv(&r.name));
        // A run without image models must not leave an earlier one's camera log to be read
        // as its own (compare-attacks reads it whenever it exists).
        stale.push(run.image_attack_csv(&r.name));
    }
    for path in stale {
        if path.exists() {
            std::fs::remove_file(&path)
                .with_context(|| format!("cannot remove {}", path.display()))?;
        }
    }
    Ok(())
}

/// Joins the logs into `log.csv` and writes the report; returns a one-paragraph summary.
fn gather_and_report(
    exp: &Experiment,
    out: &RunDir,
    seed: u64,
    config: &Path,
    run: RunStats,
) -> anyhow::Result<String> {
    let mut rows: Vec<LogRow> = Vec::new();
    for r in &exp.robots {
        let path = out.agent_csv(&r.name);
        if path.exists() {
            rows.extend(runlog::read_rows::<LogRow>(&path)?);
        } else {
            tracing::warn!("no log from agent {}", r.name);
        }
    }
    let truth_path = out.truth_csv();
    let truth: Vec<TruthRow> =
        if truth_path.exists() { runlog::read_rows(&truth_path)? } else { Vec::new() };
    runlog::fill_truth(&mut rows, &truth);
    rows.sort_by(|a, b| {
        a.tick.cmp(&b.tick).then_with(|| {
            let ia = exp.robot_index(&a.robot);
            let ib = exp.robot_index(&b.robot);
            ia.cmp(&ib)
        })
    });
    // Whole and atomic: a full disk leaves no half log.csv for a later `advswarm report`.
    write_atomic_with(&out.log_csv(), |w| {
        let mut log = csv::Writer::from_writer(w);
        for row in &rows {
            log.serialize(row)?;
        }
        Ok(log.flush()?)
    })?;
    let robots: Vec<RobotInfo> =
        exp.robots.iter().map(|r| RobotInfo { name: r.name.clone(), offset: r.offset }).collect();
    let input = ReportInput {
        experiment: &exp.experiment.name,
        description: &exp.experiment.description,
        config_path: &config.display().to_string(),
        seed,
        clock: exp.experiment.clock.as_str(),
        robots: &robots,
        rows: &rows,
        truth: &truth,
        expected_ticks: Some(exp.experiment.ticks),
        frame_ticks: exp.frame_ticks(),
        rms_from_s: exp.experiment.rms_from_s,
        schedule: Some(exp.schedule()),
        run,
    };
    let summary = report::write_report(out.root(), &input)?;
    Ok(headline(&summary))
}

/// A few lines for the terminal: per robot the paper's table columns, per pair the formation RMS.
fn headline(summary: &Summary) -> String {
    let num = |x: Option<f64>| x.map_or("-".to_owned(), |f| format!("{f:.4}"));
    let mut lines = Vec::new();
    for r in &summary.per_robot {
        lines.push(format!(
            "  {}: missed {}, sup ||P||_2 {}, sum ||P||_2 {}, position RMS vs truth {} m",
            r.name,
            r.missed,
            num(r.p_norm.sup),
            num(r.p_norm.sum),
            num(r.position_error.rms_xy_m),
        ));
    }
    for (pair, p) in &summary.formation.pairs {
        lines.push(format!(
            // `{:?}`: "10.0 s", as the README shows it.
            "  formation RMS {pair} (t >= {:?} s): estimate {} m, truth {} m",
            summary.rms_from_s,
            num(p.estimate.rms_m),
            num(p.truth.and_then(|t| t.rms_m)),
        ));
    }
    if summary.partial {
        let what: Vec<String> = summary
            .missing
            .iter()
            .map(|m| {
                let log = match m.log {
                    MissingLog::Agent => "agent log",
                    MissingLog::Truth => "truth",
                };
                format!("{} {log} lacks {} ticks", m.robot, m.count)
            })
            .collect();
        let what = if what.is_empty() { "no tick missing".to_owned() } else { what.join(", ") };
        lines.push(format!("  partial: {} ({what})", summary.run.outcome));
    }
    lines.join("\n")
}

/// A fresh nonce for one run: never 0 (the value of processes started by hand without
/// `--run-id`), different from run to run and from host to host, so that a stray process of an
/// older run, or a second run on the same router, is refused rather than merged.
fn run_nonce() -> u64 {
    rand::random::<u64>() | 1
}
