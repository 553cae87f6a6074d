//! `advswarm play`: a recording back on the bus.
//!
//! Timed (`--rate R`, by the recorded receive times, or `--max`), every selected key as it was;
//! or in lockstep (`--lockstep`), the world's seat: tick k's recorded world and attacker
//! messages (clock, topology, camera or detections, vio, truth, the attacked streams and the
//! attack log), then a wait for every robot's `cmd` of tick k, as the simulator waits. Fresh
//! agents listening then compute, tick for tick, what the recorded ones did: their logs are
//! the original's (tests/record.rs). `advswarm run CONFIG --play FILE` launches them so.
//!
//! Payloads go out verbatim, headers and run nonce included: agents must be started with the
//! recording's `--run-id` (`run --play` reads it from the file).

use crate::sim::command::accept_command;
use advswarm_bus::record::read::{Reading, Recorded};
use advswarm_bus::{self as bus, Inbound, Outlet, SessionSpec};
use advswarm_experiment::rundir::{self, RunDir};
use advswarm_experiment::runlog::{RowWriter, TruthRow};
use advswarm_experiment::stats::DropCounts;
use advswarm_experiment::stats::DropReason;
use advswarm_experiment::stats::SimStats;
use advswarm_experiment::{Experiment, NetworkMode};
use advswarm_protocol::{
    Clock, Key, RobotId, Selector, SwarmName, Topic, Topology, Truth, decode, decode_header,
};
use anyhow::Context;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use zenoh::key_expr::KeyExpr;

/// Lockstep: the tick is said again when a command is missing this long (as the simulator).
const RESEND_AFTER: Duration = Duration::from_secs(1);
/// How long the player waits for the agents' tokens.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(30);

/// The topics a lockstep play puts on the bus: what the world and the attacker published.
pub const WORLD_TOPICS: [Topic; 9] = [
    Topic::Clock,
    Topic::Topology,
    Topic::Camera,
    Topic::Detections,
    Topic::Vio,
    Topic::Truth,
    Topic::DetectionsAttacked,
    Topic::CameraAttacked,
    Topic::AttackLog,
];

/// Arguments of `advswarm play`.
#[derive(Debug, Clone, clap::Args)]
pub struct PlayArgs {
    /// The recording (`advswarm record`, `run --record`).
    pub file: PathBuf,
    /// Pace: R times the recorded speed, by the recorded receive times (default 1).
    #[arg(long, conflicts_with_all = ["max", "lockstep"])]
    pub rate: Option<f64>,
    /// As fast as the bus takes them.
    #[arg(long, conflicts_with = "lockstep")]
    pub max: bool,
    /// Tick by tick, waiting for every robot's `cmd` of each tick: the simulator's seat.
    #[arg(long)]
    pub lockstep: bool,
    /// Only the keys matching this expression (default: every recorded key; in lockstep the
    /// world's and the attacker's, never what agents publish).
    #[arg(long)]
    pub keys: Option<String>,
    /// An experiment file: `[network]` (where to connect), the robots and swarm for
    /// `--lockstep` (default: the recorded topology's), the stall timeout.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Zenoh endpoint to connect to (repeatable), overriding `network.connect`.
    #[arg(long)]
    pub connect: Vec<String>,
    /// Zenoh mode (default: the config's, else client).
    #[arg(long, value_enum)]
    pub mode: Option<NetworkMode>,
    /// Lockstep: where `truth.csv` (from the recorded truth) and `sim.stats.json` go.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Accepted for the launcher's sake; the recording's own nonce is what goes out.
    #[arg(long, hide = true)]
    pub run_id: Option<u64>,
    /// Accepted for the launcher's sake (a recording has no random draws left).
    #[arg(long, hide = true)]
    pub seed: Option<u64>,
}

/// The run nonce a recording's messages carry (the first header's).
pub fn run_of(file: &Path) -> anyhow::Result<u64> {
    let mut reading = Reading::open(file)?;
    reading
        .find_map(|m| decode_header(&m.data).ok().map(|h| h.run))
        .with_context(|| format!("{}: no message of ours in it", file.display()))
}

/// Runs `advswarm play`.
pub async fn run(args: &PlayArgs) -> anyhow::Result<()> {
    // The arguments and the file before the bus: a refusal should not wait on a router.
    if let Some(r) = args.rate {
        anyhow::ensure!(r.is_finite() && r > 0.0, "--rate must be a positive number, not {r}");
    }
    drop(Reading::open(&args.file)?);
    let exp = args.config.as_deref().map(Experiment::load).transpose()?;
    let spec = session_spec(args, exp.as_ref());
    let session = bus::open(&spec).await?;
    let filter = match &args.keys {
        Some(k) => Some(
            KeyExpr::try_from(k.clone())
                .map_err(|e| anyhow::anyhow!("--keys {k:?} is not a key expression: {e}"))?,
        ),
        None => None,
    };
    let mut player = Player { session: &session, outlets: HashMap::new(), sent: 0 };
    let result = if args.lockstep {
        player.lockstep(args, exp.as_ref(), filter.as_ref()).await
    } else {
        let pace = if args.max { None } else { Some(args.rate.unwrap_or(1.0)) };
        player.timed(&args.file, pace, filter.as_ref()).await
    };
    if let Err(e) = session.close().await {
        tracing::warn!("closing the Zenoh session: {e}");
    }
    result
}

fn session_spec(args: &PlayArgs, exp: Option<&Experiment>) -> SessionSpec {
    let network = exp.map(|e| &e.network);
    let zenoh_config = network.and_then(|n| n.zenoh_config.as_ref().map(PathBuf::from));
    let mode = args.mode.or_else(|| {
        zenoh_config.is_none().then(|| network.map_or(NetworkMode::Client, |n| n.mode))
    });
    SessionSpec {
        connect: if args.connect.is_empty() {
            network.map(|n| n.connect.clone()).unwrap_or_default()
        } else {
            args.connect.clone()
        },
        listen: Vec::new(),
        lease_ms: network.and_then(|n| n.lease_ms),
        mode: mode.map(|m| m.as_str().to_owned()),
        zenoh_config,
        identity: None,
        shared_memory: network.map(|n| n.shared_memory),
    }
}

struct Player<'a> {
    session: &'a zenoh::Session,
    outlets: HashMap<String, Outlet>,
    sent: u64,
}

impl Player<'_> {
    /// Publishes one recorded payload on its key, as it was.
    async fn send(&mut self, m: &Recorded) -> anyhow::Result<()> {
        if !self.outlets.contains_key(&m.key) {
            let key = KeyExpr::try_from(m.key.clone())
                .map_err(|e| anyhow::anyhow!("recorded key {:?}: {e}", m.key))?;
            self.outlets.insert(m.key.clone(), Outlet::declare(self.session, key).await?);
        }
        if let Some(outlet) = self.outlets.get(&m.key) {
            outlet.send_bytes(m.data.clone()).await?;
            self.sent += 1;
        }
        Ok(())
    }

    /// Every selected message at its recorded time over `pace` (None: no waiting).
    async fn timed(
        &mut self,
        file: &Path,
        pace: Option<f64>,
        filter: Option<&KeyExpr<'static>>,
    ) -> anyhow::Result<()> {
        let mut reading = Reading::open(file)?;
        let started = Instant::now();
        let mut first: Option<u64> = None;
        let mut derived = 0u64;
        for m in reading.by_ref() {
            // Foxglove's channels ("/scene", "/r1/image"...) are views of the samples, not
            // samples: never put on the bus.
            if KeyExpr::try_from(m.key.as_str()).is_err() {
                derived += 1;
                continue;
            }
            if !selected(&m.key, filter) {
                continue;
            }
            if let Some(rate) = pace {
                let t0 = *first.get_or_insert(m.log_time);
                let due = Duration::from_nanos(m.log_time.saturating_sub(t0)).div_f64(rate);
                if let Some(wait) = due.checked_sub(started.elapsed()) {
                    tokio::time::sleep(wait).await;
                }
            }
            self.send(&m).await?;
        }
        if let Some(why) = &reading.ended_early {
            eprintln!("play: {} ends early ({why}): played what came before", file.display());
        }
        eprintln!(
            "played {} messages in {:.2} s ({derived} on Foxglove's channels left out)",
            self.sent,
            started.elapsed().as_secs_f64()
        );
        Ok(())
    }

    /// The simulator's lockstep with the recording for a world.
    async fn lockstep(
        &mut self,
        args: &PlayArgs,
        exp: Option<&Experiment>,
        filter: Option<&KeyExpr<'static>>,
    ) -> anyhow::Result<()> {
        let (swarm, robots) = match exp {
            Some(e) => (e.swarm().clone(), e.robot_ids().to_vec()),
            None => recorded_team(&args.file)?,
        };
        let stall = match exp {
            Some(e) => advswarm_experiment::config::duration(
                "agent.stall_timeout_s",
                e.agent.stall_timeout_s,
            )?,
            None => Duration::from_secs(20),
        };
        let world = |key: &str| {
            Key::parse(key).is_ok_and(|k| k.swarm() == &swarm && WORLD_TOPICS.contains(&k.topic()))
        };
        let (tx, mut rx) = mpsc::unbounded_channel::<Inbound<()>>();
        let _cmds = bus::subscribe(
            self.session,
            Selector::every_robot(swarm.clone(), Topic::Cmd)?.to_key_expr(),
            (),
            tx,
        )
        .await?;
        let names: Vec<String> = robots.iter().map(|r| r.as_str().to_owned()).collect();
        advswarm_bus::process::wait_for_tokens(self.session, &swarm, &names, STARTUP_TIMEOUT)
            .await
            .map_err(|missing| anyhow::anyhow!("agents never came up: {missing:?}"))?;
        let mut truth = match &args.out {
            Some(out) => Some(RowWriter::create(&RunDir::new(out).truth_csv())?),
            None => None,
        };
        // The agents answer with the recording's nonce, which the world's messages carry.
        let run = run_of(&args.file)?;
        let mut reading = Reading::open(&args.file)?;
        let mut drops = DropCounts::default();
        let (mut resends, mut ticks) = (0u64, 0u64);
        let mut pending: Option<(u64, Recorded)> = None;
        let mut t_of_tick = 0.0;
        let started = Instant::now();
        let mut done = false;
        while !done {
            // Tick k: every message up to the first of a later tick.
            let mut batch: Vec<Recorded> = Vec::new();
            let mut k: Option<u64> = None;
            let mut stop = false;
            loop {
                let (tick, m) = match pending.take() {
                    Some(p) => p,
                    None => match reading.next() {
                        Some(m) => {
                            if !world(&m.key) || !selected(&m.key, filter) {
                                continue;
                            }
                            (decode_header(&m.data).map_or(k.unwrap_or(0), |h| h.tick), m)
                        }
                        None => {
                            done = true;
                            break;
                        }
                    },
                };
                match k {
                    Some(current) if tick > current => {
                        pending = Some((tick, m));
                        break;
                    }
                    None => k = Some(tick),
                    Some(_) => {}
                }
                if let Some(c) =
                    m.key.ends_with("/clock").then(|| decode::<Clock>(&m.data).ok()).flatten()
                {
                    t_of_tick = c.t_s;
                    stop |= c.stop;
                }
                if let (Some(log), true) = (truth.as_mut(), m.key.ends_with("/truth"))
                    && let Ok(t) = decode::<Truth>(&m.data)
                {
                    let robot = t.header.robot.as_str();
                    log.append(&TruthRow::new(
                        robot,
                        t.header.tick,
                        t_of_tick,
                        t.position,
                        t.velocity,
                    ))?;
                }
                self.send(&m).await?;
                batch.push(m);
            }
            let Some(k) = k else { break };
            if stop {
                break;
            }
            ticks += 1;
            // Every robot's command of tick k before tick k + 1.
            let mut got = vec![false; robots.len()];
            let waiting_since = Instant::now();
            while got.iter().any(|g| !g) {
                match tokio::time::timeout(RESEND_AFTER, rx.recv()).await {
                    Ok(Some(inbound)) => match accept_command(&inbound, run, &robots, &mut drops) {
                        Some((i, cmd)) if cmd.header.tick == k => {
                            if got[i] {
                                drops.count(DropReason::DuplicateTick, &inbound.key);
                            }
                            got[i] = true;
                        }
                        Some(_) => drops.count(DropReason::StaleTick, &inbound.key),
                        None => {}
                    },
                    Ok(None) => anyhow::bail!("command channel closed"),
                    Err(_) => {
                        if waiting_since.elapsed() > stall {
                            let missing: Vec<&str> = (0..robots.len())
                                .filter(|i| !got[*i])
                                .map(|i| robots[i].as_str())
                                .collect();
                            anyhow::bail!("tick {k}: no command from {missing:?} for {stall:?}");
                        }
                        resends += 1;
                        for m in &batch {
                            self.send(m).await?;
                        }
                    }
                }
            }
        }
        // The stop tick, and whatever came after it, went out with the last batch; say it
        // twice more as the simulator does (duplicates are harmless).
        let loop_s = started.elapsed().as_secs_f64();
        if let Some(why) = &reading.ended_early {
            eprintln!("play: {} ends early ({why}): played what came before", args.file.display());
        }
        if let Some(out) = &args.out {
            let stats = SimStats {
                dropped: drops,
                resends,
                loop_s,
                ticks_per_s: if loop_s > 0.0 { ticks as f64 / loop_s } else { 0.0 },
                perception: "recording".into(),
                peak_rss_mib: advswarm_bus::process::peak_rss_mib(),
                ..SimStats::default()
            };
            rundir::write_json(&RunDir::new(out).sim_stats(), &stats)?;
        }
        eprintln!("played {ticks} ticks ({} messages) in lockstep in {loop_s:.2} s", self.sent);
        Ok(())
    }
}

/// Whether a recorded key is among those to play.
fn selected(key: &str, filter: Option<&KeyExpr<'static>>) -> bool {
    filter.is_none_or(|f| KeyExpr::try_from(key).is_ok_and(|k| f.intersects(&k)))
}

/// The swarm and robots of the first recorded topology.
fn recorded_team(file: &Path) -> anyhow::Result<(SwarmName, Vec<RobotId>)> {
    let mut reading = Reading::open(file)?;
    reading
        .find_map(|m| {
            (Key::parse(&m.key).ok()?.topic() == Topic::Topology)
                .then(|| decode::<Topology>(&m.data).ok())
                .flatten()
        })
        .map(|t| (t.header.swarm.clone(), t.robots.clone()))
        .with_context(|| {
            format!("{}: no topology recorded; give --config for the team", file.display())
        })
}
