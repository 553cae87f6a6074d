//! What every process of a run does around its bus session: stop on a signal, wait for its
//! peers' liveliness tokens, stamp wall-clock time, report its peak memory.

/// Resolves on SIGINT or SIGTERM, so that a node can stop between ticks and close its logs.
pub async fn shutdown_signal() {
    use tokio::signal::unix::{SignalKind, signal};
    match (signal(SignalKind::interrupt()), signal(SignalKind::terminate())) {
        (Ok(mut int), Ok(mut term)) => {
            tokio::select! {
                _ = int.recv() => {}
                _ = term.recv() => {}
            }
        }
        // Without signal handlers the process still stops on its own; wait forever.
        _ => std::future::pending::<()>().await,
    }
}

/// Waits (at most `timeout`) until the liveliness tokens of run `run` of every robot (or
/// process) named in `names` are visible on `session`; on timeout, the names still missing. A
/// token of another run (a stray process of an older one) is not one of them.
pub async fn wait_for_tokens(
    session: &zenoh::Session,
    swarm: &advswarm_protocol::SwarmName,
    run: u64,
    names: &[String],
    timeout: std::time::Duration,
) -> Result<(), Vec<String>> {
    let started = std::time::Instant::now();
    let selector = advswarm_protocol::Selector::alive_in_run(swarm.clone(), run).to_key_expr();
    loop {
        let mut seen = Vec::new();
        if let Ok(replies) = session.liveliness().get(selector.clone()).await {
            while let Ok(reply) = replies.recv_async().await {
                if let Ok(sample) = reply.result()
                    && let Ok(key) = advswarm_protocol::Key::parse(sample.key_expr().as_str())
                    && let Some(robot) = key.robot()
                {
                    seen.push(robot.as_str().to_owned());
                }
            }
        }
        let missing: Vec<String> = names.iter().filter(|n| !seen.contains(n)).cloned().collect();
        if missing.is_empty() {
            return Ok(());
        }
        if started.elapsed() > timeout {
            return Err(missing);
        }
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
    }
}

/// Declares the run's clock source (the simulator, a flight's coordinator) on `session`: its
/// liveliness token `advswarm/<swarm>/timekeeper/alive/<run>`, held while it keeps the clock.
/// The agents obey a stop before the plan's last tick only once this token is gone, so drop it
/// right after saying an early stop.
pub async fn declare_timekeeper(
    session: &zenoh::Session,
    swarm: &advswarm_protocol::SwarmName,
    run: u64,
) -> anyhow::Result<zenoh::liveliness::LivelinessToken> {
    use crate::BusContext;
    let me = advswarm_protocol::RobotId::new(advswarm_experiment::TIMEKEEPER_NAME)
        .map_err(anyhow::Error::from)?;
    let key = advswarm_protocol::Key::alive(swarm.clone(), me, run).to_key_expr();
    session.liveliness().declare_token(key).await.bus_context(|| "the timekeeper's token")
}

/// Peak resident set size of this process so far, MiB (getrusage; Linux reports KiB).
pub fn peak_rss_mib() -> Option<f64> {
    use nix::sys::resource::{UsageWho, getrusage};
    getrusage(UsageWho::RUSAGE_SELF).ok().map(|u| u.max_rss() as f64 / 1024.0)
}

/// Wall-clock time since the UNIX epoch, ns: realtime states carry their publish time in it so
/// that a receiver on another process (same host) can measure the latency.
pub fn unix_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}
