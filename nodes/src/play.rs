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
use advswarm_bus::record::read::run_of;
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
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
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
        mode: mode.map(Into::into),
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
        eprintln!(
            "played {} messages in {:.2} s ({derived} on Foxglove's channels left out)",
            self.sent,
            started.elapsed().as_secs_f64()
        );
        // A damaged recording is played as far as it goes, and said to be damaged.
        match &reading.ended_early {
            Some(why) => anyhow::bail!(
                "{} is damaged ({why}): played the {} messages before it",
                file.display(),
                self.sent
            ),
            None => Ok(()),
        }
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
        let (tx, mut rx) = mpsc::unbounded_channel::<Inbound<()>>();
        let _cmds = bus::subscribe(
            self.session,
            Selector::every_robot(swarm.clone(), Topic::Cmd)?.to_key_expr(),
            (),
            tx,
        )
        .await?;
        // The agents answer with the recording's nonce, which the world's messages carry, and
        // declare their tokens in its run.
        let run = run_of(&args.file)?;
        let names: Vec<String> = robots.iter().map(|r| r.as_str().to_owned()).collect();
        advswarm_bus::process::wait_for_tokens(self.session, &swarm, run, &names, STARTUP_TIMEOUT)
            .await
            .map_err(|missing| anyhow::anyhow!("agents never came up: {missing:?}"))?;
        let truth = match &args.out {
            Some(out) => Some(RowWriter::create(&RunDir::new(out).truth_csv())?),
            None => None,
        };
        let mut cursor = TickCursor {
            reading: Reading::open(&args.file)?,
            pending: None,
            done: false,
            t_of_tick: 0.0,
            truth,
            swarm: &swarm,
            filter,
        };
        let mut wait = CommandWait {
            rx: &mut rx,
            run,
            robots: &robots,
            stall,
            drops: DropCounts::default(),
            resends: 0,
        };
        let mut ticks = 0u64;
        let started = Instant::now();
        while !cursor.done {
            let tick = self.play_tick(&mut cursor).await?;
            let Some(k) = tick.k else { break };
            if tick.stop {
                break;
            }
            ticks += 1;
            self.await_commands(&mut wait, k, &tick.batch).await?;
        }
        // The stop tick, and whatever came after it, went out with the last batch; say it
        // twice more as the simulator does (duplicates are harmless).
        let loop_s = started.elapsed().as_secs_f64();
        if let Some(out) = &args.out {
            let stats = SimStats {
                dropped: wait.drops,
                resends: wait.resends,
                loop_s,
                ticks_per_s: if loop_s > 0.0 { ticks as f64 / loop_s } else { 0.0 },
                perception: "recording".into(),
                peak_rss_mib: advswarm_bus::process::peak_rss_mib(),
                ..SimStats::default()
            };
            rundir::write_json(&RunDir::new(out).sim_stats(), &stats)?;
        }
        eprintln!("played {ticks} ticks ({} messages) in lockstep in {loop_s:.2} s", self.sent);
        match &cursor.reading.ended_early {
            Some(why) => anyhow::bail!(
                "{} is damaged ({why}): played the {ticks} ticks before it",
                args.file.display()
            ),
            None => Ok(()),
        }
    }

    /// Plays tick k: every selected world message up to the first of a later tick (kept in
    /// `cursor.pending` for the next call), each sent as it was and its truth logged.
    async fn play_tick(&mut self, cursor: &mut TickCursor<'_>) -> anyhow::Result<Tick> {
        let mut tick = Tick { batch: Vec::new(), k: None, stop: false };
        loop {
            let (k, m) = match cursor.pending.take() {
                Some(p) => p,
                None => match cursor.reading.next() {
                    Some(m) => {
                        if !cursor.world(&m.key) || !selected(&m.key, cursor.filter) {
                            continue;
                        }
                        (decode_header(&m.data).map_or(tick.k.unwrap_or(0), |h| h.tick), m)
                    }
                    None => {
                        cursor.done = true;
                        break;
                    }
                },
            };
            match tick.k {
                Some(current) if k > current => {
                    cursor.pending = Some((k, m));
                    break;
                }
                None => tick.k = Some(k),
                Some(_) => {}
            }
            if let Some(c) =
                m.key.ends_with("/clock").then(|| decode::<Clock>(&m.data).ok()).flatten()
            {
                cursor.t_of_tick = c.t_s;
                tick.stop |= c.stop;
            }
            if let (Some(log), true) = (cursor.truth.as_mut(), m.key.ends_with("/truth"))
                && let Ok(t) = decode::<Truth>(&m.data)
            {
                let robot = t.header.robot.as_str();
                log.append(&TruthRow::new(
                    robot,
                    t.header.tick,
                    cursor.t_of_tick,
                    t.position,
                    t.velocity,
                ))?;
            }
            self.send(&m).await?;
            tick.batch.push(m);
        }
        Ok(tick)
    }

    /// Waits for every robot's command of tick `k` before tick k + 1, saying the tick's
    /// `batch` again each [`RESEND_AFTER`] without one; a robot silent past the stall timeout
    /// ends the play.
    async fn await_commands(
        &mut self,
        wait: &mut CommandWait<'_>,
        k: u64,
        batch: &[Recorded],
    ) -> anyhow::Result<()> {
        let robots = wait.robots;
        let mut got = vec![false; robots.len()];
        let waiting_since = Instant::now();
        while got.iter().any(|g| !g) {
            match tokio::time::timeout(RESEND_AFTER, wait.rx.recv()).await {
                Ok(Some(inbound)) => {
                    match accept_command(&inbound, wait.run, robots, &mut wait.drops) {
                        Some((i, cmd)) if cmd.header.tick == k => {
                            if got[i] {
                                wait.drops.count(DropReason::DuplicateTick, &inbound.key);
                            }
                            got[i] = true;
                        }
                        Some(_) => wait.drops.count(DropReason::StaleTick, &inbound.key),
                        None => {}
                    }
                }
                Ok(None) => anyhow::bail!("command channel closed"),
                Err(_) => {
                    if waiting_since.elapsed() > wait.stall {
                        let missing: Vec<&str> = (0..robots.len())
                            .filter(|i| !got[*i])
                            .map(|i| robots[i].as_str())
                            .collect();
                        let stall = wait.stall;
                        anyhow::bail!("tick {k}: no command from {missing:?} for {stall:?}");
                    }
                    wait.resends += 1;
                    for m in batch {
                        self.send(m).await?;
                    }
                }
            }
        }
        Ok(())
    }
}

/// A lockstep play's place in the recording: the message read ahead of its tick, whether the
/// file is done, the time of the tick being played, and the truth log written on the way.
struct TickCursor<'a> {
    reading: Reading,
    /// The first message of the next tick, read while looking for the end of this one.
    pending: Option<(u64, Recorded)>,
    done: bool,
    /// The recorded clock's t of the tick being played, s (the truth rows' time).
    t_of_tick: f64,
    truth: Option<RowWriter>,
    swarm: &'a SwarmName,
    filter: Option<&'a KeyExpr<'static>>,
}

impl TickCursor<'_> {
    /// Whether a recorded key is one the world or the attacker published in this swarm.
    fn world(&self, key: &str) -> bool {
        Key::parse(key).is_ok_and(|k| k.swarm() == self.swarm && WORLD_TOPICS.contains(&k.topic()))
    }
}

/// One tick of a lockstep play: its messages as sent (for resending), its number (None: the
/// recording had no more), and whether its clock said stop.
struct Tick {
    batch: Vec<Recorded>,
    k: Option<u64>,
    stop: bool,
}

/// What waiting for the agents' commands needs from tick to tick, and what it counts for
/// `sim.stats.json`.
struct CommandWait<'a> {
    rx: &'a mut mpsc::UnboundedReceiver<Inbound<()>>,
    /// The recording's run nonce, which the agents' commands carry.
    run: u64,
    robots: &'a [RobotId],
    stall: Duration,
    drops: DropCounts,
    resends: u64,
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
