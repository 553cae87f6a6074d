//! What serde cannot check in an [`ExperimentConfig`]: names, sizes, rates, the graph, and how
//! the sections fit together. Every error names its field (`robots[1].name: …`), so that a bad
//! file is refused before any process starts. Validating also yields what the checks resolved
//! (the swarm name, the robot ids, σ(t)), which the [`Experiment`](super::Experiment) keeps.

use super::{ClockKind, ExperimentConfig, RESERVED_ROBOT_NAMES};
use crate::topology::Schedule;
use advswarm_protocol::{RobotId, SwarmName};
use anyhow::{Context, bail, ensure};

/// What a valid config resolves to besides itself.
pub(super) struct Resolved {
    pub(super) swarm: SwarmName,
    pub(super) robot_ids: Vec<RobotId>,
    pub(super) schedule: Schedule,
}

/// Checks the whole config, section by section; the first error wins.
pub(super) fn validate(c: &ExperimentConfig) -> anyhow::Result<Resolved> {
    let swarm = experiment(c)?;
    let robot_ids = robots(c)?;
    c.perception.validate()?;
    c.world.validate().map_err(anyhow::Error::from)?; // names `world config field …`
    let e = &c.experiment;
    let schedule = c.topology.resolve_schedule(c.robots.len(), e.ticks, c.tick_s())?;
    network(c)?;
    netlab(c)?;
    tello(c)?;
    agent(c)?;
    coordination(c)?;
    advswarm_agent::estimator::Estimator::new(&c.estimator).context("estimator")?;
    attack(c)?;
    Ok(Resolved { swarm, robot_ids, schedule })
}

/// `[experiment]`.
fn experiment(c: &ExperimentConfig) -> anyhow::Result<SwarmName> {
    let e = &c.experiment;
    let swarm = SwarmName::new(&e.swarm).context("experiment.swarm")?;
    ensure!(e.ticks > 0, "experiment.ticks must be positive");
    ensure!(e.dt_s.is_finite() && e.dt_s > 0.0, "experiment.dt_s must be positive");
    ensure!(e.rate_hz.is_finite() && e.rate_hz > 0.0, "experiment.rate_hz must be positive");
    ensure!(e.rms_from_s.is_finite(), "experiment.rms_from_s must be finite");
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
        ensure!(l >= 100, "network.lease_ms must be at least 100");
    }
    Ok(())
}

/// `[netlab]`, when given: a valid lab with exactly one host per robot.
fn netlab(c: &ExperimentConfig) -> anyhow::Result<()> {
    let Some(lab) = &c.netlab else { return Ok(()) };
    lab.validate().context("netlab")?;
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

/// `[tello]`, when given: the wall clock, a perception the drones can give, an address per real drone.
fn tello(c: &ExperimentConfig) -> anyhow::Result<()> {
    let Some(t) = &c.tello else { return Ok(()) };
    t.validate()?;
    ensure!(
        c.experiment.clock == ClockKind::Realtime,
        "experiment.clock must be \"realtime\" with [tello]: the drones fly on the wall clock"
    );
    ensure!(c.netlab.is_none(), "netlab: [tello] with [netlab] is not supported yet");
    // A virtual Tello's H.264 video is still a stand-in picture, not the renderer's frame: the
    // detector would see no landmark there.
    ensure!(
        !(t.virtual_drones && c.perception.uses_detector()),
        "perception.source: virtual Tellos send a stand-in video, not rendered frames: set [perception] source = \"oracle\""
    );
    for (i, r) in c.robots.iter().enumerate() {
        match &r.tello {
            Some(a) => {
                crate::tello::config::parse_address(a)
                    .with_context(|| format!("robots[{i}].tello"))?;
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

/// `[agent]`: positive timeouts (the topic is one of two by its type).
fn agent(c: &ExperimentConfig) -> anyhow::Result<()> {
    let a = &c.agent;
    for (field, v) in [
        ("neighbour_timeout_s", a.neighbour_timeout_s),
        ("detections_grace_s", a.detections_grace_s),
        ("stall_timeout_s", a.stall_timeout_s),
    ] {
        ensure!(v.is_finite() && v > 0.0, "agent.{field} must be positive");
    }
    Ok(())
}

/// `[coordination]`: each part checks its own fields.
fn coordination(c: &ExperimentConfig) -> anyhow::Result<()> {
    let k = &c.coordination;
    k.gains.validate().context("coordination.gains")?;
    k.reference.validate().context("coordination.reference")?;
    k.saturation.validate().context("coordination.saturation")?;
    k.altitude.validate().context("coordination.altitude")?;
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
    Ok(())
}
