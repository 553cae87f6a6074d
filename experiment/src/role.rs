//! Who a process of a run is: one [`Role`] for the launcher (its process name, log and stats
//! file stem) and for the bus (its user name and its certificate's common name).

use crate::Experiment;
use advswarm_protocol::RobotId;

/// The simulator's process name (its log and stats file stem).
pub const SIM: &str = "sim";
/// The coordinator's process name (a flight's clock and graph: `advswarm fly`).
pub const COORDINATOR: &str = "coordinator";
/// The attacker's process name (its log and stats file stem).
pub const ATTACKER: &str = "attacker";
/// The prefix of an agent's process name, `agent-<robot>`.
const AGENT_PREFIX: &str = "agent-";

/// The process name of robot `robot`'s agent, `agent-<robot>`: the stem of its log, its CSV and
/// its stats file, and its key in `summary.json`'s `run.stats`.
pub fn agent_process(robot: &str) -> String {
    format!("{AGENT_PREFIX}{robot}")
}

/// The process name of an agent process hosting several robots (`[agent] robots_per_process`):
/// `agents-<first>-<last>` of the robots it hosts; one robot's process is `agent-<robot>`.
pub fn host_process(robots: &[&str]) -> String {
    match robots {
        [] => "agents".into(),
        [one] => agent_process(one),
        [first, .., last] => format!("agents-{first}-{last}"),
    }
}

/// The robot of an agent's process name (`agent-r2` → `r2`); `None` for another process.
pub fn agent_robot(process: &str) -> Option<&str> {
    process.strip_prefix(AGENT_PREFIX)
}

/// A process of a run.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Role {
    /// The simulator: the world's keys (`camera`, `vio`, `detections` of the oracle, `truth`),
    /// and the clock and graph in a simulated run.
    Sim,
    /// A flight's clock, graph and takeoff word (`advswarm fly`: real drones, no world).
    Coordinator,
    /// One robot's agent (and, in flights, its Tello link).
    Agent(RobotId),
    /// The tamper node: the `*_attacked` keys and `attack/**` of its targets.
    Attacker,
    /// Read-only: the report, a recorder, a viewer, external tools.
    Observer,
    /// A Zenoh router: the launcher's own (`None`), or a named one of the network lab or of
    /// another host (`advswarm router`). All routers are one user on the bus.
    Router(Option<String>),
    /// A delaying proxy in front of a lab router; not a bus session, so it has no user.
    Proxy(String),
}

impl Role {
    /// Who publishes the run's clock: the simulator, or for real drones the coordinator.
    pub fn clock_owner(exp: &Experiment) -> Role {
        if exp.tello.as_ref().is_some_and(|t| !t.virtual_drones) {
            Role::Coordinator
        } else {
            Role::Sim
        }
    }

    /// Its process name: the stem of its log (and of its stats file, if it writes one) —
    /// `sim`, `coordinator`, `agent-r1`, `attacker`, `observer`, `router`, `router-r0`,
    /// `proxy-r0-r1`.
    pub fn name(&self) -> String {
        match self {
            Role::Sim => SIM.into(),
            Role::Coordinator => COORDINATOR.into(),
            Role::Agent(robot) => agent_process(robot.as_str()),
            Role::Attacker => ATTACKER.into(),
            Role::Observer => "observer".into(),
            Role::Router(None) => "router".into(),
            Role::Router(Some(name)) => format!("router-{name}"),
            Role::Proxy(name) => format!("proxy-{name}"),
        }
    }

    /// Its name on a secure bus, as a user and a certificate's common name: the process name,
    /// but `router` for every router.
    pub fn user(&self) -> String {
        match self {
            Role::Router(_) => "router".into(),
            other => other.name(),
        }
    }

    /// The role of a user name made by [`Role::user`] (a router's is [`Role::Router`]`(None)`).
    pub fn parse(name: &str) -> anyhow::Result<Role> {
        Ok(match name {
            "sim" => Role::Sim,
            "coordinator" => Role::Coordinator,
            "attacker" => Role::Attacker,
            "observer" => Role::Observer,
            "router" => Role::Router(None),
            other => match other.strip_prefix("agent-") {
                Some(robot) => Role::Agent(
                    RobotId::new(robot)
                        .map_err(|e| anyhow::anyhow!("role {other:?}: bad robot name: {e}"))?,
                ),
                None => anyhow::bail!(
                    "unknown role {other:?}: sim, coordinator, agent-<robot>, attacker, observer or router"
                ),
            },
        })
    }

    /// Every role of an experiment's runs that joins the bus, in a fixed order: each gets
    /// credentials.
    pub fn all(exp: &Experiment) -> Vec<Role> {
        let mut roles = vec![Role::Router(None), Role::Sim, Role::Coordinator];
        roles.extend(exp.robot_ids().iter().cloned().map(Role::Agent));
        roles.extend([Role::Attacker, Role::Observer]);
        roles
    }

    /// Whether this is a router, the launcher's or a named one.
    pub fn is_router(&self) -> bool {
        matches!(self, Role::Router(_))
    }
}

impl std::fmt::Display for Role {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.pad(&self.user())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_user_name_reads_back_as_its_role_and_routers_share_one() {
        let r1 = Role::Agent(RobotId::new("r1").unwrap());
        for role in [Role::Sim, Role::Coordinator, r1.clone(), Role::Attacker, Role::Observer] {
            assert_eq!(Role::parse(&role.user()).unwrap(), role);
        }
        assert_eq!(r1.name(), "agent-r1");
        assert_eq!(Role::Router(Some("r0".into())).name(), "router-r0");
        assert_eq!(Role::Router(Some("r0".into())).user(), "router");
        assert_eq!(Role::parse("router").unwrap(), Role::Router(None));
        assert!(Role::parse("agent-").is_err() && Role::parse("pilot").is_err());
    }
}
