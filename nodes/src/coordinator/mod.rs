//! `advswarm coordinator`: the run's clock and communication graph for a flight on real drones —
//! the simulator's part in a simulated run without its world. It hears every drone's preflight
//! ([`preflight`]) and says the word on `takeoff`: go once all passed, and the team takes off
//! together; no-go, and nobody does. Then it waits for every agent's
//! liveliness token (an agent declares it once its drone is in the air), then publishes the
//! realtime clock at `experiment.rate_hz` and σ(t) from the config (at tick 0, at every switch,
//! and again every second for whoever joins late), and the stop tick at the end, on a signal, or
//! as soon as an agent's token goes (its process died or its link was lost): every agent lands
//! on the stop, so the team lands as one — or, with `[tello] on_agent_lost = "fly_on"`, the
//! others fly on without it. Its stats (`coordinator.stats.json`) give the run clock's origin in UNIX time, which
//! maps a motion-capture file onto the run's ticks.

pub mod preflight;

use advswarm_bus::{self as bus, Outlet};
use advswarm_experiment::Experiment;
use advswarm_experiment::rundir::{self, RunDir};
use advswarm_experiment::stats::CoordinatorStats;
use advswarm_experiment::stats::Percentiles;
use advswarm_experiment::tello::TeamRule;
use advswarm_protocol::{Clock, ClockMode, Header, Key, RobotId, Selector, Topology};
use anyhow::Context;
use std::time::{Duration, Instant};

/// How long the agents may take to connect, pass preflight and take off.
const STARTUP_TIMEOUT: Duration = Duration::from_secs(60);
/// The graph is said again this often (a process that joins late learns it).
const TOPOLOGY_REPEAT: Duration = Duration::from_secs(1);

/// Arguments of `advswarm coordinator`.
// The doc comments are the command line's help: `HOST[:PORT]` and `<name>` are what a user types.
#[allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]
#[derive(Debug, Clone, clap::Args)]
pub struct CoordinatorArgs {
    /// The node arguments every process of a run takes.
    #[command(flatten)]
    pub node: crate::launch::NodeArgs,
    /// Hear every drone's preflight, write preflight.json and say no-go: nobody takes off.
    #[arg(long)]
    pub preflight_only: bool,
}

/// Runs the coordinator: the preflights and the word, then the ticks until the last one, a
/// signal, a lost agent, or an error.
pub async fn run(coordinator: &CoordinatorArgs) -> anyhow::Result<()> {
    let args = &coordinator.node;
    let exp = args.experiment()?;
    let swarm = exp.swarm().clone();
    let ids: Vec<RobotId> = exp.robot_ids().to_vec();
    let session =
        bus::open(&args.session_spec(&exp, advswarm_experiment::role::Role::Coordinator)?).await?;
    let mut clock = Outlet::declare(&session, Key::clock(swarm.clone()).to_key_expr()).await?;
    let timekeeper =
        advswarm_bus::process::declare_timekeeper(&session, &swarm, args.run_id).await?;
    let mut topology =
        Outlet::declare(&session, Key::topology(swarm.clone()).to_key_expr()).await?;
    let mut waiting: Vec<String> = ids.iter().map(|id| id.as_str().to_owned()).collect();
    if !exp.attack_targets().is_empty() {
        waiting.push(advswarm_experiment::ATTACKER_NAME.to_owned());
    }
    let mut stats = CoordinatorStats::default();
    let mut signal = std::pin::pin!(advswarm_bus::process::shutdown_signal());
    let header = |k: u64, t: f64| {
        Header::new(swarm.clone(), ids[0].clone(), k, (t * 1e9).round() as u64).in_run(args.run_id)
    };
    let clock_msg = |k: u64, t: f64, stop: bool| Clock {
        header: header(k, t),
        tick: k,
        t_s: t,
        dt_s: exp.tick_s(),
        mode: ClockMode::Realtime,
        stop,
        topology_tick: exp.schedule().at(k).map(|s| s.from_tick),
    };
    let rule = exp.tello.as_ref().map_or(TeamRule::LandAll, |t| t.on_agent_lost);
    let result: anyhow::Result<()> = tokio::select! {
        r = async {
            let preflights =
                preflight::gather(&session, &exp, args.run_id, preflight::PREFLIGHT_TIMEOUT).await?;
            preflight::write(&args.out, &preflights)?;
            if let Err(reason) = preflight::decide(&preflights, coordinator.preflight_only) {
                tracing::warn!("coordinator: no-go: {reason}");
                stats.ended_by = reason;
                return Ok(());
            }
            let mut word = preflight::Word::declare(&session, &exp, args.run_id, None).await?;
            stats.took_off = true;
            // Said until every drone is in the air (an agent that missed it hears the next).
            let up = advswarm_bus::process::wait_for_tokens(&session, &swarm, args.run_id, &waiting, STARTUP_TIMEOUT);
            let mut up = std::pin::pin!(up);
            loop {
                tokio::select! {
                    r = &mut up => {
                        r.map_err(|missing| anyhow::anyhow!("agents never came up: {missing:?}"))?;
                        break;
                    }
                    () = tokio::time::sleep(WORD_REPEAT) => word.say().await?,
                }
            }
            // Held for the run: the subscriber feeds `lost` while it lives.
            let (_tokens, lost) = watch_tokens(&session, &exp, args.run_id).await?;
            let members = Members(&waiting);
            let team = Team { members, rule, robots: ids.len() };
            ticks(&exp, &mut clock, &mut topology, &clock_msg, &header, &mut stats, lost, team)
                .await
        } => r,
        _ = &mut signal => {
            stats.ended_by = "signal".into();
            tracing::info!("coordinator: signal, stopping");
            Ok(())
        }
    };
    // Every agent lands on the stop, whatever happened; said a few times.
    let t = stats.ticks as f64 * exp.tick_s();
    for _ in 0..3 {
        if let Err(e) = clock.send(&clock_msg(exp.experiment.ticks, t, true)).await {
            tracing::warn!("coordinator: cannot publish the stop tick: {e}");
        }
        tokio::time::sleep(Duration::from_millis(30)).await;
    }
    // An agent obeys a stop before the plan's last tick once the clock's source is gone.
    drop(timekeeper);
    // Agents still on the ground wait for the word: no-go, after the stop, so that whoever
    // watches the clock knows the run is over before they leave.
    if !stats.took_off {
        let why =
            if stats.ended_by.is_empty() { "the coordinator failed" } else { &stats.ended_by };
        match preflight::Word::declare(&session, &exp, args.run_id, Some(why.to_owned())).await {
            Ok(mut word) => {
                for _ in 0..5 {
                    if let Err(e) = word.say().await {
                        tracing::warn!("coordinator: cannot say no-go: {e}");
                    }
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            }
            Err(e) => tracing::warn!("coordinator: cannot declare takeoff: {e}"),
        }
    }
    let written = rundir::write_json(&RunDir::new(&args.out).coordinator_stats(), &stats);
    if let Err(e) = session.close().await {
        tracing::warn!("closing the Zenoh session: {e}");
    }
    crate::launch::and_stats(advswarm_experiment::role::COORDINATOR, result, written)
}

/// The word is said this often until every drone is in the air.
const WORD_REPEAT: Duration = Duration::from_millis(200);

/// The members and what the team does when one is lost.
struct Team<'a> {
    members: Members<'a>,
    rule: TeamRule,
    robots: usize,
}

/// Every change of the liveliness tokens under the swarm's key from now on, and the
/// subscriber that delivers them (they stop when it is dropped).
async fn watch_tokens(
    session: &zenoh::Session,
    exp: &Experiment,
    run: u64,
) -> anyhow::Result<(
    zenoh::pubsub::Subscriber<()>,
    tokio::sync::mpsc::UnboundedReceiver<bus::Inbound<()>>,
)> {
    let (tx, rx) = tokio::sync::mpsc::unbounded_channel();
    let key = Selector::alive_in_run(exp.swarm().clone(), run).to_key_expr();
    let sub = bus::subscribe_liveliness(session, key, (), tx).await?;
    Ok((sub, rx))
}

/// The processes whose tokens the run waited for: the robots' agents and the attacker.
struct Members<'a>(&'a [String]);

impl Members<'_> {
    /// The member a token change says is gone: a deleted token of one of ours. A token of a
    /// process the run does not know (another run's agent under the same swarm name, a robot
    /// of another experiment) stops nothing; nor does one that appears.
    fn lost(&self, key: &str, kind: zenoh::sample::SampleKind) -> Option<String> {
        if kind != zenoh::sample::SampleKind::Delete {
            return None;
        }
        let name = Key::parse(key).ok()?.robot()?.as_str().to_owned();
        self.0.contains(&name).then_some(name)
    }
}

/// The realtime ticks: each due at start + k·T, slept to and published; a tick more than one
/// period late re-anchors the schedule rather than bursting.
#[allow(clippy::too_many_arguments, reason = "the run's outlets and its two message builders")]
async fn ticks(
    exp: &Experiment,
    clock: &mut Outlet,
    topology: &mut Outlet,
    clock_msg: &impl Fn(u64, f64, bool) -> Clock,
    header: &impl Fn(u64, f64) -> Header,
    stats: &mut CoordinatorStats,
    mut lost: tokio::sync::mpsc::UnboundedReceiver<bus::Inbound<()>>,
    team: Team<'_>,
) -> anyhow::Result<()> {
    let period = advswarm_experiment::config::period("experiment.rate_hz", exp.experiment.rate_hz)?;
    let mut start = Instant::now();
    stats.start_unix_ns = advswarm_bus::process::unix_ns();
    let mut lateness = Vec::new();
    let mut topology_sent: Option<Instant> = None;
    for k in 0..exp.experiment.ticks {
        let due = start + period.mul_f64(k as f64);
        tokio::select! {
            () = tokio::time::sleep_until(due.into()) => {}
            Some(m) = lost.recv() => {
                if let Some(robot) = team.members.lost(&m.key, m.kind) {
                    let agent = robot != advswarm_experiment::ATTACKER_NAME;
                    if agent && !stats.lost.contains(&robot) {
                        stats.lost.push(robot.clone());
                    }
                    // The attacker's loss is a broken experiment, whatever the rule; a drone's
                    // is the team's to survive with fly_on, until none is left.
                    if !agent || team.rule == TeamRule::LandAll || stats.lost.len() >= team.robots {
                        stats.ended_by = format!("agent lost: {robot}");
                        stats.tick_lateness_us = Percentiles::of(&mut lateness);
                        tracing::warn!("coordinator: {robot}'s agent is gone: stopping the run");
                        return Ok(());
                    }
                    tracing::warn!("coordinator: {robot}'s agent is gone: the others fly on");
                }
                tokio::time::sleep_until(due.into()).await;
            }
        }
        let late = Instant::now().saturating_duration_since(due);
        lateness.push(late.as_secs_f64() * 1e6);
        if late > period {
            start += late;
        }
        let t = (Instant::now() - start).as_secs_f64();
        clock.send(&clock_msg(k, t, false)).await?;
        let due = k == 0
            || exp.schedule().switches_at(k)
            || topology_sent.is_none_or(|at| at.elapsed() >= TOPOLOGY_REPEAT);
        if due && let Some(segment) = exp.schedule().at(k) {
            let msg = Topology::new(
                header(segment.from_tick, t),
                exp.robot_ids().to_vec(),
                segment.graph.flat().to_vec(),
            )
            .with_context(|| format!("topology at tick {k}"))?;
            topology.send(&msg).await?;
            topology_sent = Some(Instant::now());
        }
        stats.ticks = k + 1;
    }
    stats.ended_by = "ticks".into();
    stats.tick_lateness_us = Percentiles::of(&mut lateness);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::Members;
    use zenoh::sample::SampleKind::{Delete, Put};

    #[test]
    fn only_a_member_whose_token_goes_is_lost() {
        let names = ["r1".to_owned(), "r2".to_owned(), "attacker".to_owned()];
        let members = Members(&names);
        assert_eq!(members.lost("advswarm/tello/r2/alive/5", Delete).as_deref(), Some("r2"));
        assert_eq!(
            members.lost("advswarm/tello/attacker/alive/5", Delete).as_deref(),
            Some("attacker")
        );
        // A token that appears, one of a robot the run does not have, a key that is no token.
        assert_eq!(members.lost("advswarm/tello/r2/alive/5", Put), None);
        assert_eq!(members.lost("advswarm/tello/r9/alive/5", Delete), None);
        assert_eq!(members.lost("not/a/key", Delete), None);
    }
}
