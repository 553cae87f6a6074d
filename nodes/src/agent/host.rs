//! Several robots' agents in one process (`[agent] robots_per_process`, `advswarm agent --robot
//! r1 --robot r2 …`): each robot is the same agent as in a process of its own — its own
//! pipeline, keys, liveliness token, log and stats file — run as its own task on one thread of
//! the process.
//!
//! Sessions: on a secure bus each robot opens its own, with its own credentials, so the router's
//! rules hold for every robot as they do across processes. On an open bus there are no
//! credentials to keep apart, and the robots share one session (and one on the communication
//! network when it is separate): a message one of them publishes reaches the others inside the
//! process, and a sample the router sends (the clock, a neighbour's state) crosses the socket
//! once for all of them. What each robot hears is the same either way: lockstep logs are
//! byte-identical to a process per robot.

use super::run_on;
use crate::launch::NodeArgs;
use advswarm_bus as bus;
use advswarm_experiment::Experiment;
use advswarm_experiment::role::{self, Role};
use anyhow::Context;
use std::rc::Rc;
use tokio::task::JoinSet;

/// The sessions of a hosted robot: its own on a secure bus, the host's on an open one.
pub(super) struct RobotSessions {
    pub main: zenoh::Session,
    /// The communication network's, when it is a separate one.
    pub comm: Option<zenoh::Session>,
}

impl RobotSessions {
    /// Robot `robot`'s sessions: with its credentials on a secure bus.
    async fn open(args: &NodeArgs, exp: &Experiment, robot: &str) -> anyhow::Result<Self> {
        let role = Role::Agent(advswarm_protocol::RobotId::new(robot)?);
        let main = bus::open(&args.session_spec(exp, role.clone())?).await?;
        let comm = match args.comm_spec(exp, role)? {
            Some(spec) => Some(bus::open(&spec).await?),
            None => None,
        };
        Ok(Self { main, comm })
    }

    /// The session robot-to-robot traffic goes on.
    pub fn comm(&self) -> &zenoh::Session {
        self.comm.as_ref().unwrap_or(&self.main)
    }

    async fn close(self) {
        if let Err(e) = self.main.close().await {
            tracing::warn!("closing the host's Zenoh session: {e}");
        }
        if let Some(comm) = self.comm
            && let Err(e) = comm.close().await
        {
            tracing::warn!("closing the host's communication-network session: {e}");
        }
    }
}

/// Runs the agents of `robots` until every one has finished; the first that fails ends the
/// others (the process's exit fails the run for all of them, as a process per robot's would
/// for its own), its error naming it.
pub async fn run(args: &NodeArgs, robots: &[String]) -> anyhow::Result<()> {
    let exp = args.experiment()?;
    for robot in robots {
        anyhow::ensure!(
            exp.robot_index(robot).is_some(),
            "robot {robot:?} is not in {}",
            args.config.display()
        );
    }
    // Every session opens here, before the robots' tasks start: a secure session's handshake
    // blocks in place, which a task of one thread may not.
    let sessions: Vec<Rc<RobotSessions>> = match exp.security.mode.is_secure() {
        true => {
            let mut each = Vec::new();
            for robot in robots {
                each.push(Rc::new(RobotSessions::open(args, &exp, robot).await?));
            }
            each
        }
        false => {
            // No identity on an open bus: the role only names the session in errors.
            let one = Rc::new(RobotSessions::open(args, &exp, exp.robot_id(0).as_str()).await?);
            robots.iter().map(|_| Rc::clone(&one)).collect()
        }
    };
    // The agent's future holds the Tello path's non-`Send` parts (a host refuses `[tello]`,
    // the type does not know it): the robots are tasks of one thread, and a second host
    // process, not a second worker, is what uses a second core.
    let local = tokio::task::LocalSet::new();
    let result = local
        .run_until(async {
            let mut agents = JoinSet::new();
            for (robot, sessions) in robots.iter().zip(&sessions) {
                let (args, robot, sessions) = (args.clone(), robot.clone(), Rc::clone(sessions));
                agents.spawn_local(async move {
                    run_on(&args, &robot, Some(&sessions))
                        .await
                        .with_context(|| role::agent_process(&robot))
                });
            }
            let mut result = Ok(());
            while let Some(joined) = agents.join_next().await {
                if let Err(e) = joined.context("an agent task panicked").and_then(|r| r) {
                    result = Err(e);
                    agents.abort_all();
                    break;
                }
            }
            // Aborted tasks release their clones of the sessions as they are dropped.
            while agents.join_next().await.is_some() {}
            result
        })
        .await;
    // The tasks, aborted ones too, have dropped their handles: the last handle of each
    // session closes it, once.
    for s in sessions {
        if let Some(s) = Rc::into_inner(s) {
            s.close().await;
        }
    }
    result
}
