//! What serde cannot check in an [`ExperimentConfig`]: names, sizes, rates, the graph, and how
//! the sections fit together. Every error names its field (`robots[1].name: …`,
//! `agent.neighbour_timeout_s must be in (0, 86400] s, got 1e300`), so that a bad file is refused
//! before any process starts. Validating also yields what the checks resolved (the swarm name,
//! the robot ids, σ(t)), which the [`Experiment`](super::Experiment) keeps.
//!
//! The ranges follow `advswarm_agent::range`: durations in (0, a day] s, rates in (0, 10 kHz],
//! probabilities in [0, 1], angles in their physical range, counts ≥ 1 where 0 means nothing.
//! The libraries check their own sections (`[estimator]`, `[coordination]`, `[world]`,
//! `[attack]`, `[perception.detector]`, `[perception.render]`) and name the field below it; the
//! section is added here.

use super::{ClockKind, ExperimentConfig, NetworkMode, RESERVED_ROBOT_NAMES};
use crate::security::SecurityMode;
use crate::topology::Schedule;
use advswarm_agent::range::{MAX_DURATION_S, Range, count};
use advswarm_protocol::{RobotId, SwarmName};
use anyhow::{Context, bail, ensure};

/// Most ticks a run may have: 10⁸ (40 days at the paper's 35 ms), the attacker's
/// `MAX_TRIALS` too.
pub const MAX_TICKS: u64 = 100_000_000;

/// The slowest realtime rate, Hz: a tick of at most 1000 s, so that its period is a duration.
pub const MIN_RATE_HZ: f64 = 1e-3;

/// The longest Zenoh lease accepted, ms: a day.
pub const MAX_LEASE_MS: u64 = 86_400_000;

/// What a valid config resolves to besides itself.
pub(super) struct Resolved {
    pub(super) swarm: SwarmName,
    pub(super) robot_ids: Vec<RobotId>,
    pub(super) schedule: Schedule,
    pub(super) links: Option<crate::links::LinkPlan>,
    pub(super) faults: crate::faults::FaultPlan,
}

/// Checks the whole config, section by section; the first error wins.
pub(super) fn validate(c: &ExperimentConfig) -> anyhow::Result<Resolved> {
    let swarm = experiment(c)?;
    let robot_ids = robots(c)?;
    c.perception.validate()?;
    c.world.validate().context("world")?; // names `world config field …`
    let e = &c.experiment;
    let schedule = c.topology.resolve_schedule(c.robots.len(), e.ticks, c.tick_s())?;
    network(c)?;
    let links = links(c)?;
    let names: Vec<String> = c.robots.iter().map(|r| r.name.clone()).collect();
    let faults = crate::faults::FaultPlan::resolve(&c.faults, &names, c.tick_s())?;
    fault_kinds(c, &faults)?;
    netlab(c)?;
    security(c)?;
    tello(c)?;
    agent(c)?;
    agent_programs(c)?;
    // Both errors read `estimator.filter.q_pos must be …`, `coordination.gains.alpha …`.
    advswarm_agent::estimator::Estimator::new(&c.estimator)
        .map_err(advswarm_agent::pipeline::ConfigError::from)?;
    c.coordination.validate()?;
    resilient(c, &schedule)?;
    // Reads `monitor: misses.p0 must be in (0, 1), got 0`.
    c.monitor.validate().context("monitor")?;
    if let Some(d) = &c.defence {
        d.validate()?;
    }
    attack(c)?;
    Ok(Resolved { swarm, robot_ids, schedule, links, faults })
}

/// `[coordination] resilient`: W-MSR only where σ(t) gives it its guarantee, unless the config
/// asks for it without (`unguaranteed = true`).
fn resilient(c: &ExperimentConfig, schedule: &Schedule) -> anyhow::Result<()> {
    let Some(r) = c.coordination.resilient.filter(|r| !r.unguaranteed()) else { return Ok(()) };
    let names: Vec<String> = c.robots.iter().map(|r| r.name.clone()).collect();
    match schedule.wmsr_unsupported(r.f(), &names) {
        None => Ok(()),
        Some(why) => bail!(
            "coordination.resilient: {why}. Lower f, add links, or set unguaranteed = true to \
             run it without the guarantee"
        ),
    }
}

/// `[experiment]`.
fn experiment(c: &ExperimentConfig) -> anyhow::Result<SwarmName> {
    let e = &c.experiment;
    let swarm = SwarmName::new(&e.swarm).context("experiment.swarm")?;
    count("experiment.ticks", e.ticks, 1, MAX_TICKS)?;
    Range::duration().check("experiment.dt_s", e.dt_s)?;
    if let Some(jitter) = &e.dt_jitter {
        ensure!(
            e.clock == ClockKind::Lockstep,
            "experiment.dt_jitter: lockstep only (a realtime tick is as long as the wall clock makes it)"
        );
        jitter.validate()?;
        count("experiment.ticks (with dt_jitter)", e.ticks, 1, super::clock::MAX_JITTERED_TICKS)?;
    }
    Range::closed(MIN_RATE_HZ, advswarm_agent::range::MAX_RATE_HZ)
        .unit("Hz")
        .check("experiment.rate_hz", e.rate_hz)?;
    // A time of the run, not a duration: up to a year of it.
    Range::closed(0.0, 365.0 * MAX_DURATION_S)
        .unit("s")
        .check("experiment.rms_from_s", e.rms_from_s)?;
    Range::closed(0.0, 1.0).check("experiment.max_missed_fraction", e.max_missed_fraction)?;
    Ok(swarm)
}

/// `[[robots]]`: valid, unique names that no other process on the bus uses, finite numbers.
fn robots(c: &ExperimentConfig) -> anyhow::Result<Vec<RobotId>> {
    ensure!(!c.robots.is_empty(), "robots: at least one [[robots]] entry is needed");
    let mut ids = Vec::with_capacity(c.robots.len());
    for (i, r) in c.robots.iter().enumerate() {
        let id = RobotId::new(&r.name).with_context(|| format!("robots[{i}].name"))?;
        ensure!(
            !RESERVED_ROBOT_NAMES.contains(&r.name.as_str()),
            "robots[{i}].name: {:?} is reserved: another process of the run uses it on the bus",
            r.name
        );
        if c.robots[..i].iter().any(|o| o.name == r.name) {
            bail!("robots[{i}].name: duplicate name {:?}", r.name);
        }
        ensure!(
            r.position.iter().chain(&r.offset).chain([&r.yaw]).all(|v| v.is_finite()),
            "robots[{i}] ({}): non-finite number in position, yaw or offset",
            r.name
        );
        ids.push(id);
    }
    Ok(ids)
}

/// `[network]` (the modes are enums: serde refuses other values, naming the field).
fn network(c: &ExperimentConfig) -> anyhow::Result<()> {
    if let Some(l) = c.network.lease_ms {
        // Below 100 ms a busy host loses links it has; beyond a day a lost link is never noticed.
        count("network.lease_ms", l, 100, MAX_LEASE_MS)?;
    }
    Ok(())
}

/// `[network.links]`: resolved against the robots and the clock; a range law needs the
/// simulator's true positions, which a flight through the Tello SDK does not have.
fn links(c: &ExperimentConfig) -> anyhow::Result<Option<crate::links::LinkPlan>> {
    let Some(section) = &c.network.links else { return Ok(None) };
    let names: Vec<String> = c.robots.iter().map(|r| r.name.clone()).collect();
    let plan = crate::links::LinkPlan::resolve(section, &names, c.tick_s())?;
    ensure!(
        !(plan.needs_positions() && c.tello.is_some()),
        "network.links.range: a range law is evaluated on the simulator's true positions, which \
         a flight through the Tello SDK ([tello]) does not have"
    );
    Ok(Some(plan))
}

/// `[security]`: a secure bus needs every process to pass the router, whose rules it enforces.
fn security(c: &ExperimentConfig) -> anyhow::Result<()> {
    let mode = c.security.mode;
    if !mode.is_secure() {
        return Ok(());
    }
    ensure!(
        c.network.mode == NetworkMode::Client
            && c.network
                .comm
                .as_ref()
                .and_then(|m| m.mode)
                .is_none_or(|m| m == NetworkMode::Client),
        "security: mode = {:?} needs network.mode = \"client\": peers link to each other around the router's access control (the bus is authenticated unless [security] mode = \"none\")",
        mode.as_str()
    );
    ensure!(
        !(mode == SecurityMode::Usrpwd && c.netlab.as_ref().is_some_and(|l| l.routers.len() > 1)),
        "security: mode = \"usrpwd\" cannot carry a lab of several routers: a user name names only \
         the side that connects, so the router that was connected to cannot tell which rules apply \
         to the link and denies it; use mode = \"tls\" (certificates name both sides) or \"none\""
    );
    Ok(())
}

/// `[netlab]`, when given: a valid lab with exactly one host per robot.
fn netlab(c: &ExperimentConfig) -> anyhow::Result<()> {
    let Some(lab) = &c.netlab else { return Ok(()) };
    lab.validate()?; // its every message starts with `netlab`
    for r in &c.robots {
        ensure!(
            lab.hosts.iter().any(|h| h.name == r.name),
            "netlab.hosts: robot {:?} has no host",
            r.name
        );
    }
    for h in &lab.hosts {
        ensure!(c.robot_index(&h.name).is_some(), "netlab.hosts: no robot named {:?}", h.name);
    }
    ensure!(
        c.network.comm.is_none(),
        "network.comm: with [netlab], leave out [network.comm]: the lab wires it"
    );
    Ok(())
}

/// `[[faults]]` against the rest of the config: a router restart needs the lab's router, and
/// in realtime a crash or pause signals the robot's own process.
fn fault_kinds(c: &ExperimentConfig, plan: &crate::faults::FaultPlan) -> anyhow::Result<()> {
    use crate::faults::Cut;
    for (i, f) in plan.faults.iter().enumerate() {
        match &f.cut {
            Cut::RestartRouter(router) => {
                let routers = c.netlab.as_ref().map(|l| &l.routers);
                ensure!(
                    routers.is_some_and(|rs| rs.iter().any(|r| &r.name == router)),
                    "faults[{i}].router: {router:?} is no [netlab] router (restart_router \
                     restarts one of the network lab's routers)"
                );
            }
            Cut::Crash(_) | Cut::Pause(_) => {
                ensure!(
                    c.tello.is_none(),
                    "faults[{i}]: {} with [tello]: a drone in the air is not crashed on purpose",
                    f.name
                );
                ensure!(
                    c.experiment.clock == ClockKind::Lockstep || c.agent.robots_per_process == 1,
                    "faults[{i}]: {} in realtime signals the robot's process, which it shares \
                     with others under agent.robots_per_process = {} (set it to 1)",
                    f.name,
                    c.agent.robots_per_process
                );
            }
            Cut::Skew(..) => {
                // Lockstep stamps are the ticks' own: there is no clock to be off.
                ensure!(
                    c.experiment.clock == ClockKind::Realtime && c.tello.is_none(),
                    "faults[{i}]: {} is for simulated realtime runs (in lockstep every stamp is \
                     its tick's; with [tello] it would blind a drone in the air)",
                    f.name
                );
            }
            Cut::Partition(_) | Cut::Isolate(_) => {}
        }
    }
    Ok(())
}

/// `[tello]`, when given: the wall clock, a perception the drones can give, an address per real drone.
fn tello(c: &ExperimentConfig) -> anyhow::Result<()> {
    let Some(t) = &c.tello else { return Ok(()) };
    t.validate()?;
    ensure!(
        c.experiment.clock == ClockKind::Realtime,
        "experiment.clock must be \"realtime\" with [tello]: the drones fly on the wall clock"
    );
    ensure!(c.netlab.is_none(), "netlab: [tello] with [netlab] is not supported yet");
    // Through the SDK a detector sees what the drones stream: their H.264 video.
    ensure!(
        t.video.enabled || !c.perception.uses_detector(),
        "tello.video: the detector needs the drones' video: set [tello] video = true (or [perception] source = \"oracle\")"
    );
    let mut seen: Vec<(std::net::SocketAddr, Option<&str>, &str)> = Vec::new();
    for (i, r) in c.robots.iter().enumerate() {
        if let Some(name) = &r.interface {
            ensure!(
                !t.virtual_drones,
                "robots[{i}].interface: the simulator's virtual drones are on loopback; an \
                 interface is for real drones ([tello] virtual = false)"
            );
            let max = advswarm_tello::MAX_INTERFACE_LEN;
            ensure!(
                !name.is_empty() && name.len() <= max && !name.contains(['/', ' ', '\0']),
                "robots[{i}].interface: {name:?} is no network interface name (1 to {max} \
                 characters, no / or space)"
            );
        }
        match &r.tello {
            Some(a) => {
                let at =
                    crate::tello::parse_address(a).with_context(|| format!("robots[{i}].tello"))?;
                // Direct mode: every drone is 192.168.10.1, told apart by its interface only.
                let interface = r.interface.as_deref();
                if let Some((_, _, other)) = seen.iter().find(|(b, f, _)| {
                    *b == at && (f.is_none() || interface.is_none() || *f == interface)
                }) {
                    anyhow::bail!(
                        "robots[{i}].tello: {} and {other} are both at {at}{}: drones at one \
                         address (direct mode, each on its own Wi-Fi) need each its own \
                         robots[i].interface",
                        r.name,
                        interface.map_or(String::new(), |f| format!(" on {f}"))
                    );
                }
                seen.push((at, interface, &r.name));
            }
            None => ensure!(
                t.virtual_drones,
                "robots[{i}].tello: robot {:?} is a real Tello and needs its address",
                r.name
            ),
        }
    }
    Ok(())
}

/// The most robots one agent process may host.
pub const MAX_ROBOTS_PER_PROCESS: usize = 1000;

/// `[agent]`: timeouts that are durations, (0, a day] s (the topic is one of two by its type).
fn agent(c: &ExperimentConfig) -> anyhow::Result<()> {
    let a = &c.agent;
    for (field, v) in [
        ("neighbour_timeout_s", a.neighbour_timeout_s),
        ("detections_grace_s", a.detections_grace_s),
        ("stall_timeout_s", a.stall_timeout_s),
        ("external_wait_s", a.external_wait_s),
    ] {
        Range::duration().check(format!("agent.{field}"), v)?;
    }
    // A box costing more than a second of the loop is a unit mistake, not a robot.
    Range::closed(0.0, 1.0).unit("s").check("agent.overload_s_per_box", a.overload_s_per_box)?;
    ensure!(
        a.overload_s_per_box == 0.0 || c.experiment.clock == ClockKind::Lockstep,
        "agent.overload_s_per_box: lockstep only (in realtime the boxes cost what they cost)"
    );
    ensure!(
        (1..=MAX_ROBOTS_PER_PROCESS).contains(&a.robots_per_process),
        "agent.robots_per_process = {}: must be in 1..={MAX_ROBOTS_PER_PROCESS}",
        a.robots_per_process
    );
    if a.robots_per_process > 1 {
        // A drone's link (its UDP ports, its video) and a lab namespace belong to one robot's
        // process.
        ensure!(
            c.tello.is_none(),
            "agent.robots_per_process = {}: with [tello] every robot flies its own drone from \
             its own process (set it to 1)",
            a.robots_per_process
        );
        ensure!(
            c.netlab.is_none(),
            "agent.robots_per_process = {}: with [netlab] every robot's agent sits in its own \
             network namespace (set it to 1)",
            a.robots_per_process
        );
    }
    Ok(())
}

/// `[[robots]] agent`: a command names a program, and a robot whose agent is not built in is
/// refused where the launcher cannot stand in for what only the built-in agent does.
fn agent_programs(c: &ExperimentConfig) -> anyhow::Result<()> {
    use crate::robots::AgentProgram;
    for (i, r) in c.robots.iter().enumerate() {
        let field = format!("robots[{i}].agent");
        if let AgentProgram::Command(argv) = &r.agent {
            ensure!(
                argv.first().is_some_and(|p| !p.trim().is_empty()),
                "{field}: the command is empty (give the program first: \
                 {{ command = [\"path/to/agent\", \"arg\"] }})"
            );
            ensure!(
                argv.iter().all(|a| !a.contains('\0')),
                "{field}: an argument holds a NUL byte"
            );
        }
        if r.agent.is_builtin() {
            continue;
        }
        let what = r.agent.describe();
        // A drone's link is the built-in agent's Tello driver; a lab namespace is given to the
        // processes the launcher starts with the lab's own arguments.
        ensure!(
            c.tello.is_none(),
            "{field} = {what}: with [tello] every robot's agent is the built-in one, which \
             flies its drone"
        );
        ensure!(
            c.netlab.is_none(),
            "{field} = {what}: with [netlab] every robot's agent is the built-in one, started \
             in its namespace"
        );
        // The medium of [network.links] and the faults' cuts act where a built-in agent
        // receives its neighbours' states; another program would hear what was sent.
        ensure!(
            c.network.links.is_none(),
            "{field} = {what}: [network.links] is applied by each receiving built-in agent"
        );
        ensure!(
            c.faults.is_empty(),
            "{field} = {what}: [[faults]] are carried out by the built-in agents"
        );
        // A compromised robot's lie is added by the built-in agent's outputs.
        let compromised = c.attack.as_ref().and_then(|a| a.compromised.as_ref());
        ensure!(
            compromised.is_none_or(|m| m.robot != r.name),
            "{field} = {what}: [attack.compromised] makes {} lie, which only the built-in \
             agent can do",
            r.name
        );
    }
    Ok(())
}

/// `[attack]`, when given: targets that are robots, and a tamper that can be built for each.
fn attack(c: &ExperimentConfig) -> anyhow::Result<()> {
    let Some(a) = &c.attack else { return Ok(()) };
    for (i, t) in a.targets.iter().enumerate() {
        ensure!(c.robot_index(t).is_some(), "attack.targets[{i}]: no robot named {t:?}");
    }
    let e = &c.experiment;
    for i in 0..a.targets.len() {
        advswarm_attacker::Tamper::new(a, e.ticks, e.seed, i as u64).context("attack")?;
    }
    if let Some(m) = &a.compromised {
        ensure!(
            c.robot_index(&m.robot).is_some(),
            "attack.compromised.robot: no robot named {:?}",
            m.robot
        );
        m.validate().context("attack")?;
    }
    Ok(())
}
