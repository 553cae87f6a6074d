//! The agent's side of a flight's start: its drone's preflight said on `<robot>/preflight`
//! until the coordinator's word comes on `takeoff` — go, and every drone takes off at once; or
//! no-go, and none does.

use advswarm_bus::{self as bus, Outlet};
use advswarm_experiment::Experiment;
use advswarm_protocol::{Header, Key, Preflight, Takeoff, Topic};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;

/// The preflight is said again this often while the word has not come (a coordinator that
/// starts after the agent, or a lost sample, still hears it).
const REPEAT: Duration = Duration::from_millis(300);

/// How long an agent waits for the coordinator's word: the coordinator's own wait for every
/// drone's preflight, and then some.
pub(super) const WORD_TIMEOUT: Duration = Duration::from_secs(90);

/// Says `checks` of robot `index`'s drone at `drone` until the coordinator of run `run_id`
/// answers; returns its word.
///
/// # Errors
/// No word within [`WORD_TIMEOUT`] (no coordinator), or the bus failed.
pub(super) async fn await_word(
    session: &zenoh::Session,
    exp: &Experiment,
    index: usize,
    run_id: u64,
    report: Preflight,
) -> anyhow::Result<Takeoff> {
    let swarm = exp.swarm().clone();
    let me = exp.robot_id(index).clone();
    let (tx, mut rx) = mpsc::unbounded_channel();
    let _sub = bus::subscribe(session, Key::takeoff(swarm.clone()).to_key_expr(), (), tx).await?;
    let key = Key::per_robot(swarm, me.clone(), Topic::Preflight)?;
    let mut out = Outlet::declare(session, key.to_key_expr()).await?;
    let started = Instant::now();
    let mut ticker = tokio::time::interval(REPEAT);
    loop {
        tokio::select! {
            _ = ticker.tick() => {
                anyhow::ensure!(
                    started.elapsed() < WORD_TIMEOUT,
                    "{me}: no word from the coordinator on takeoff within {} s (is advswarm \
                     coordinator running, on this router?)",
                    WORD_TIMEOUT.as_secs()
                );
                out.send(&report).await?;
            }
            Some(m) = rx.recv() => {
                let word = match advswarm_protocol::decode::<Takeoff>(&m.payload.to_bytes()) {
                    Ok(w) => w,
                    Err(e) => {
                        tracing::warn!("{me}: a takeoff message that does not decode: {e}");
                        continue;
                    }
                };
                // Another run's coordinator on the same router says nothing to this one.
                if word.header.run == run_id {
                    return Ok(word);
                }
            }
        }
    }
}

/// This drone's preflight as said on the bus.
pub(super) fn report(
    exp: &Experiment,
    index: usize,
    run_id: u64,
    drone: String,
    checks: Vec<advswarm_protocol::PreflightCheck>,
) -> Preflight {
    let header = Header::new(
        exp.swarm().clone(),
        exp.robot_id(index).clone(),
        0,
        advswarm_bus::process::unix_ns(),
    )
    .in_run(run_id);
    Preflight { header, drone, checks }
}
