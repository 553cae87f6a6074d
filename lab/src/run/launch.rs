//! One launch end to end ([`execute_as`]): the checks of what is launched, the output
//! directory, the bus (the launcher's router, the lab's, credentials), the children and their
//! supervision, the verdict on every process, and the report.

use super::process::{self, Child};
use super::scribe::Scribe;
use super::supervise::{self, Ended, RunWatch, Supervisor};
use super::verdict::{self, Verdict};
use super::{Executed, Launch, fly, gather, lab, outside};
use crate::report;
use advswarm_bus::record::{Recorder, RecorderOptions};
use advswarm_bus::security::{self, Identity};
use advswarm_bus::{self as bus, Inbound};
use advswarm_experiment::Experiment;
use advswarm_experiment::atomic::{self, write_atomic};
use advswarm_experiment::outcome::{Cause, Failure, Outcome};
use advswarm_experiment::role::Role;
use advswarm_experiment::rundir::{self, RunDir};
use advswarm_experiment::stats::RunStats;
use anyhow::Context;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// [`super::execute`] for either kind of launch.
pub async fn execute_as(
    config_path: &Path,
    seed: Option<u64>,
    out: Option<PathBuf>,
    verbose: bool,
    launch: Launch,
    record: bool,
) -> anyhow::Result<Executed> {
    let started = Instant::now();
    let mut exp = Experiment::load(config_path)?;
    let mut text = std::fs::read(config_path)
        .with_context(|| format!("cannot read {}", config_path.display()))?;
    if matches!(launch, Launch::Play { .. }) && exp.security.mode.is_secure() {
        // The player takes the world's seat and the attacker's: it puts every recorded key,
        // which no one role of an authenticated bus may.
        eprintln!(
            "--play: the player puts every recorded key, which no role of an authenticated bus \
             may: this replay runs on an open bus on this host ([security] mode = \"none\" in \
             the run's config.toml)"
        );
        let mut config = exp.into_config();
        config.security.mode = advswarm_experiment::security::SecurityMode::None;
        text = toml::to_string(&config).context("the replay's config")?.into_bytes();
        exp = Experiment::from_config(config)?;
    }
    check_launch(&exp, config_path, &launch)?;
    let seed = seed.unwrap_or(exp.experiment.seed);
    let out = out.unwrap_or_else(|| Path::new("out").join(&exp.experiment.name));
    let run = RunDir::new(&out);
    let run_id = run_id_of(&launch, &run)?;
    prepare_out_dir(&run, &exp)?;
    let config = run.config();
    write_atomic(&config, &text)?;

    let mut bus = RunBus::open(&exp, &run, &out).await?;
    // The launcher's router hears every sample of the run: the recorder subscribes to them all
    // before any process starts.
    let recording = match record {
        true => Some(start_recording(&exp, config_path, seed, run_id, &run, &bus.session).await?),
        false => None,
    };
    let (tx, mut clock_rx) = mpsc::unbounded_channel::<Inbound<()>>();
    let clock_key = advswarm_protocol::Key::clock(exp.swarm().clone()).to_key_expr();
    let _clock = bus::subscribe(&bus.session, clock_key, (), tx).await?;
    if verbose {
        eprintln!("{}", banner(&exp, &launch, seed, &bus, &out));
    }
    let common = process::CommonArgs {
        config: config.clone(),
        seed,
        run_id,
        out: out.clone(),
        connect: bus.connect.clone(),
        tello: process::virtual_tello_addresses(&exp)?,
        credentials: bus.credentials.clone(),
    };
    // Before any process starts: whoever joins the run from outside reads its nonce here, and
    // an agent of another program everything else it needs.
    let join = outside::join_info(&exp, &common);
    let scribe = Scribe::start(&exp, &run, &bus.session, run_id).await?;
    let mut outsiders = outside::Outsiders::watch(&exp, &bus.session, run_id).await?;
    let identity =
        advswarm_experiment::stats::RunIdentity { run_id: common.run_id, seed, join: join.clone() };
    rundir::write_json(&run.run_json(), &identity)?;
    if let Some(j) = &join {
        let lines = outside::join_lines(j, &exp, &run.run_json());
        if !lines.is_empty() {
            eprintln!("{lines}");
        }
    }
    let mut children = Vec::new();
    let mut watch = RunWatch { run: common.run_id, ..RunWatch::default() };
    let mut verdict = Verdict::default();
    let spawned = spawn_agents(&exp, &common, bus.lab.as_mut(), &mut children, &launch);
    let ended = match spawned {
        Ok(()) => match outsiders.wait(&exp, &mut children, supervise::launcher_signal()).await {
            Ok(None) => {
                match spawn_world(&exp, &common, bus.lab.as_ref(), &mut children, &run, &launch) {
                    Ok(()) => {
                        let mut sup = Supervisor {
                            exp: &exp,
                            run: &run,
                            watch: &mut watch,
                            verdict: &mut verdict,
                            verbose,
                            progress: None,
                            agent_faults: Vec::new(),
                            outsiders: &mut outsiders,
                        };
                        sup.supervise(&mut children, &mut clock_rx, bus.lab.as_mut()).await
                    }
                    Err(e) => Err(e),
                }
            }
            Ok(Some(failure)) => {
                eprintln!("{failure}");
                verdict.add(failure);
                Ok(Ended::Failed)
            }
            Err(signal) => Ok(Ended::Interrupted(signal)),
        },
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
    if let Some(scribe) = scribe {
        // Before the verdict: an outside agent's log is the scribe's unless it kept its own.
        for line in scribe.finish(&run).await? {
            eprintln!("{line}");
        }
    }
    let netlab = bus.close(recording, &run, verbose.then_some(started)).await?;
    // Every process has exited: their logs are final. An interrupted run stopped them on
    // purpose, so its short logs are no one's failure.
    while let Ok(m) = clock_rx.try_recv() {
        watch.hear(&m.payload.to_bytes());
    }
    let (outcome, failures) = judge(&exp, &run, &ended, &watch, verdict);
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
        return Ok(Executed { completed: grounded, degraded: false, wall_s });
    }
    if let Launch::Fly { truth: Some(path), .. } = &launch
        && let Err(e) = fly::truth_from(path, &run, &exp)
    {
        eprintln!("warning: {}: no ground truth for the report: {e:#}", path.display());
    }
    let summary = match gather::gather_and_report(&exp, &run, seed, config_path, run_stats) {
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
    if outcome.is_degraded() {
        eprintln!("warning: {}: {outcome}", out.display());
    } else if !outcome.is_completed() {
        eprintln!("error: {}: {outcome}", out.display());
    }
    Ok(Executed::of(&outcome, wall_s))
}

/// What the launch asks is possible with this experiment: the simulator's world for virtual
/// drones only, a recording in the world's seat of a lockstep run on an open bus, a flight's
/// own checks.
fn check_launch(exp: &Experiment, config_path: &Path, launch: &Launch) -> anyhow::Result<()> {
    super::resources::check(exp).with_context(|| format!("{}", config_path.display()))?;
    let real = exp.tello.as_ref().is_some_and(|t| !t.virtual_drones);
    match launch {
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
        Launch::Fly { .. } => fly::check(exp, config_path)?,
    }
    Ok(())
}

/// The run's nonce: a fresh one, or a recording's (its payloads go out verbatim).
fn run_id_of(launch: &Launch, run: &RunDir) -> anyhow::Result<u64> {
    let Launch::Play { recording } = launch else { return Ok(run_nonce()) };
    let same = |a: &Path, b: &Path| {
        std::fs::canonicalize(a).ok().is_some_and(|a| std::fs::canonicalize(b).ok() == Some(a))
    };
    anyhow::ensure!(
        !same(recording, &run.mcap()),
        "--play {}: that is the output directory's own recording; give another --out",
        recording.display()
    );
    advswarm_bus::record::read::run_of(recording)
}

/// The bus of a run: the launcher's router session, the network lab's routers and links when
/// there is one, and what the children are told to connect with.
struct RunBus {
    session: zenoh::Session,
    lab: Option<lab::LabRun>,
    /// The launcher router's endpoint.
    listen: String,
    /// What every child connects to.
    connect: Vec<String>,
    /// The credentials directory on a secure bus.
    credentials: Option<PathBuf>,
}

impl RunBus {
    /// Credentials first (the lab's routers take the rules too), then with `[netlab]` the
    /// namespaces, veths and the lab's routers (the agents reach this router over a Unix
    /// socket, which crosses namespaces), then the launcher's router.
    async fn open(exp: &Experiment, run: &RunDir, out: &Path) -> anyhow::Result<Self> {
        let listen = process::resolve_listen(&exp.network.listen)?;
        let credentials = secure_bus(exp, run, &listen)?;
        let mut lab = match &exp.netlab {
            Some(spec) => Some(lab::LabRun::start(spec, exp, out, credentials.as_deref())?),
            None => None,
        };
        let mut endpoints = vec![listen.clone()];
        if let Some(l) = &lab {
            endpoints.push(l.world_endpoint());
        }
        let router_identity = credentials.as_ref().map(|dir| Identity {
            mode: exp.security.mode,
            dir: dir.clone(),
            role: Role::Router(None),
            swarm: exp.swarm().as_str().to_owned(),
        });
        let session =
            match bus::open_router(&endpoints, exp.network.lease_ms, router_identity).await {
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
        Ok(RunBus { session, lab, listen, connect, credentials })
    }

    /// After every child has exited: the lab down (its stats), the recording settled and
    /// closed (its stats file; its line printed when `started` is given), the session closed.
    async fn close(
        self,
        recording: Option<(Recorder, zenoh::pubsub::Subscriber<()>)>,
        run: &RunDir,
        started: Option<Instant>,
    ) -> anyhow::Result<Option<advswarm_experiment::stats::NetlabStats>> {
        let netlab = match self.lab {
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
            if let Some(started) = started {
                eprintln!("{}", advswarm_bus::record::summary_line(&stats, started.elapsed()));
            }
        }
        if let Err(e) = self.session.close().await {
            tracing::warn!("closing the router session: {e}");
        }
        Ok(netlab)
    }
}

/// `run --record`: a recorder on every key of the run, subscribed before any process starts.
async fn start_recording(
    exp: &Experiment,
    config_path: &Path,
    seed: u64,
    run_id: u64,
    run: &RunDir,
    session: &zenoh::Session,
) -> anyhow::Result<(Recorder, zenoh::pubsub::Subscriber<()>)> {
    let keys = advswarm_bus::record::default_keys(Some(exp.swarm()));
    let mut metadata = advswarm_bus::record::metadata(Some(exp), Some(config_path), &keys);
    metadata.insert("seed".into(), seed.to_string());
    metadata.insert("run_id".into(), run_id.to_string());
    let options = RecorderOptions { metadata, when_idle: true, ..Default::default() };
    let recorder = Recorder::create(&run.mcap(), options)?;
    let subscriber = advswarm_bus::record::subscribe(session, &keys, recorder.sink()).await?;
    Ok((recorder, subscriber))
}

/// The line a verbose launch starts with: what runs, on which bus, into which directory.
fn banner(exp: &Experiment, launch: &Launch, seed: u64, bus: &RunBus, out: &Path) -> String {
    format!(
        "advswarm {} {}: {} robots, {} ticks, {}, seed {seed}, router {}{}, output {}",
        if matches!(launch, Launch::Fly { .. }) { "fly" } else { "run" },
        exp.experiment.name,
        exp.robots.len(),
        exp.experiment.ticks,
        exp.experiment.clock.as_str(),
        exp.security.mode.endpoint(&bus.listen),
        match &bus.credentials {
            Some(dir) => format!(" ({} bus, credentials {})", exp.security.mode, dir.display()),
            None => String::new(),
        },
        out.display()
    )
}

/// The verdict once every process has exited: the clock's owner must have said the stop tick,
/// and (unless the run was interrupted) every log must reach it.
fn judge(
    exp: &Experiment,
    run: &RunDir,
    ended: &Ended,
    watch: &RunWatch,
    mut verdict: Verdict,
) -> (Outcome, Vec<Failure>) {
    if let Ended::Done = ended
        && !watch.stopped
    {
        let owner = Role::clock_owner(exp);
        let tick = verdict::tick_of(run, exp, &owner, watch.tick);
        verdict.add(Failure::new(owner.name(), tick, Cause::NoStopTick));
    }
    let interrupted = match ended {
        Ended::Interrupted(signal) => Some(*signal),
        Ended::Done | Ended::Failed => {
            for failure in verdict::from_logs(run, exp) {
                verdict.add(failure);
            }
            None
        }
    };
    let (outcome, failures) = verdict.outcome(interrupted, Outcome::Completed);
    match verdict::degraded(run, exp) {
        Some(reason) if outcome.is_completed() => (Outcome::Degraded { reason }, failures),
        _ => (outcome, failures),
    }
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
            for role in Role::all(exp) {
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

/// Spawns the agents (in their lab namespaces with [netlab]; a robot's own program where
/// `[[robots]] agent` names one, none for an external one) and the attacker.
fn spawn_agents(
    exp: &Experiment,
    common: &process::CommonArgs,
    mut lab: Option<&mut lab::LabRun>,
    children: &mut Vec<Child>,
    launch: &Launch,
) -> anyhow::Result<()> {
    use advswarm_experiment::robots::AgentProgram;
    if let Some(l) = lab.as_deref_mut() {
        l.follow(exp, 0, 0.0)?; // the links of the graph at tick 0
    }
    let hosts = exp.agent.robots_per_process > 1; // refused with [netlab]
    for robots in exp.agent_processes().into_iter().filter(|_| hosts) {
        let ids: Vec<_> = robots.iter().map(|&i| exp.robot_id(i).clone()).collect();
        children.push(Child::spawn_host(&ids, common)?);
    }
    for (i, robot) in exp.robots.iter().enumerate() {
        let id = exp.robot_id(i);
        let role = Role::Agent(id.clone());
        match &robot.agent {
            AgentProgram::Builtin if hosts => {}
            AgentProgram::Builtin => children.push(match lab.as_deref() {
                Some(l) => {
                    let ns = l.netns(&robot.name);
                    let common =
                        process::CommonArgs { connect: vec![l.world_endpoint()], ..common.clone() };
                    Child::spawn_in(role, &common, ns.as_deref(), &l.agent_args(&robot.name)?)?
                }
                None => Child::spawn(role, common)?,
            }),
            AgentProgram::Command(argv) => children.push(Child::spawn_program(id, argv, common)?),
            AgentProgram::External => {}
        }
    }
    if !matches!(launch, Launch::Play { .. }) && !exp.attack_targets().is_empty() {
        children.push(Child::spawn(Role::Attacker, common)?);
    }
    Ok(())
}

/// Once every agent is there: the world's process (the simulator, a recording's player, or a
/// flight's coordinator), then `processes.json` (which pid is which, for whoever watches the
/// run).
fn spawn_world(
    exp: &Experiment,
    common: &process::CommonArgs,
    lab: Option<&lab::LabRun>,
    children: &mut Vec<Child>,
    run: &RunDir,
    launch: &Launch,
) -> anyhow::Result<()> {
    match launch {
        // The attacker's outputs are in the recording.
        Launch::Play { recording } => children.push(Child::spawn_player(common, recording)?),
        _ => {
            let extra = match launch {
                Launch::Fly { preflight_only: true, .. } => vec!["--preflight-only".to_owned()],
                _ => Vec::new(),
            };
            children.push(Child::spawn_in(Role::clock_owner(exp), common, None, &extra)?);
        }
    }
    supervise::write_processes(run, children, lab)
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
        stale.push(run.bus_csv(&r.name));
        stale.push(run.bus_stats(&r.name));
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

/// A fresh nonce for one run: never 0 (the value of processes started by hand without
/// `--run-id`), different from run to run and from host to host, so that a stray process of an
/// older run, or a second run on the same router, is refused rather than merged.
fn run_nonce() -> u64 {
    rand::random::<u64>() | 1
}
