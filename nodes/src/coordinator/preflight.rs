//! The coordinator's side of a flight's start: every drone's preflight heard on
//! `<robot>/preflight`, written to `preflight.json`, and the one word on `takeoff` — go when
//! every drone passed (and the flight is not a preflight only), no-go otherwise, so that either
//! the whole team takes off at once or nobody does.

use advswarm_bus::{self as bus, Outlet};
use advswarm_experiment::Experiment;
use advswarm_experiment::rundir;
use advswarm_protocol::{Header, Key, Preflight, PreflightCheck, Selector, Takeoff, Topic};
use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// How long the drones may take to connect and check (video and detector included).
pub const PREFLIGHT_TIMEOUT: Duration = Duration::from_secs(60);

/// Every drone's preflight, in config order; a drone not heard from within `timeout` has one
/// failed check saying so.
///
/// # Errors
/// The bus failed.
pub async fn gather(
    session: &zenoh::Session,
    exp: &Experiment,
    run_id: u64,
    timeout: Duration,
) -> anyhow::Result<Vec<Preflight>> {
    let (tx, mut rx) = mpsc::unbounded_channel();
    let key = Selector::every_robot(exp.swarm().clone(), Topic::Preflight)?.to_key_expr();
    let _sub = bus::subscribe(session, key, (), tx).await?;
    let mut heard: BTreeMap<usize, Preflight> = BTreeMap::new();
    let deadline = Instant::now() + timeout;
    while heard.len() < exp.robots.len() {
        let Ok(Some(m)) = tokio::time::timeout_at(deadline.into(), rx.recv()).await else {
            break;
        };
        let Ok(p) = advswarm_protocol::decode::<Preflight>(&m.payload.to_bytes()) else {
            tracing::warn!("coordinator: a preflight on {} does not decode", m.key);
            continue;
        };
        if p.header.run != run_id {
            continue;
        }
        if let Some(i) = exp.robot_index(p.header.robot.as_str()) {
            heard.entry(i).or_insert(p);
        }
    }
    Ok((0..exp.robots.len())
        .map(|i| {
            heard.remove(&i).unwrap_or_else(|| Preflight {
                header: Header::new(exp.swarm().clone(), exp.robot_id(i).clone(), 0, 0)
                    .in_run(run_id),
                drone: exp.robots[i].tello.clone().unwrap_or_default(),
                checks: vec![PreflightCheck {
                    name: "link".into(),
                    passed: false,
                    detail: format!(
                        "no preflight from {}'s agent within {} s",
                        exp.robots[i].name,
                        timeout.as_secs()
                    ),
                    remedy: "Its agent did not start or could not reach the router: read \
                             logs/agent-<robot>.log."
                        .into(),
                }],
            })
        })
        .collect())
}

/// The word on the preflights: `Ok(())` for go, `Err(reason)` for no-go.
pub fn decide(preflights: &[Preflight], preflight_only: bool) -> Result<(), String> {
    let failed: Vec<String> = preflights
        .iter()
        .filter(|p| !p.passed())
        .map(|p| {
            let checks: Vec<&str> =
                p.checks.iter().filter(|c| !c.passed).map(|c| c.name.as_str()).collect();
            format!("{} ({})", p.header.robot, checks.join(", "))
        })
        .collect();
    if !failed.is_empty() {
        return Err(format!("preflight failed: {}", failed.join("; ")));
    }
    if preflight_only {
        return Err("preflight only".into());
    }
    Ok(())
}

/// Writes `preflight.json` in `out`.
pub fn write(out: &Path, preflights: &[Preflight]) -> anyhow::Result<()> {
    rundir::write_json(&rundir::RunDir::new(out).preflight_json(), &preflights)
}

/// The `takeoff` outlet and its word.
pub struct Word {
    outlet: Outlet,
    msg: Takeoff,
}

impl Word {
    /// Declares `takeoff`; the word is go (`reason` None) or no-go for `reason`.
    pub async fn declare(
        session: &zenoh::Session,
        exp: &Experiment,
        run_id: u64,
        reason: Option<String>,
    ) -> anyhow::Result<Self> {
        let outlet =
            Outlet::declare(session, Key::takeoff(exp.swarm().clone()).to_key_expr()).await?;
        let me = advswarm_protocol::RobotId::new(advswarm_experiment::role::COORDINATOR)?;
        let header = Header::new(exp.swarm().clone(), me, 0, advswarm_bus::process::unix_ns())
            .in_run(run_id);
        let msg = Takeoff { header, go: reason.is_none(), reason: reason.unwrap_or_default() };
        Ok(Self { outlet, msg })
    }

    /// Says it once more (an agent that missed it, or asked late, hears the next).
    pub async fn say(&mut self) -> anyhow::Result<()> {
        self.outlet.send(&self.msg).await
    }
}
