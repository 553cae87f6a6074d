//! A run's processes, as the launcher lists them in `processes.json`, and whether they live.

use advswarm_experiment::rundir::RunDir;
use anyhow::Context;
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use std::time::{Duration, Instant};

/// One entry of `processes.json`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Deserialize)]
pub struct Process {
    /// Its process name: `sim`, `agent-r1`, `attacker`, `router-r0`, …
    pub process: String,
    /// Its pid.
    pub pid: u32,
}

/// Every process the launcher started for the run in `run` (the lab's too), in its order.
///
/// # Errors
/// When `processes.json` is not there (yet) or not the launcher's.
pub fn of_run(run: &RunDir) -> anyhow::Result<Vec<Process>> {
    let path = run.processes_json();
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("{}: not a process list", path.display()))
}

/// Waits (at most `timeout`) for `processes.json` and returns the pid of process `name`.
///
/// # Errors
/// When the run lists no such process in time.
pub fn pid_of(run: &RunDir, name: &str, timeout: Duration) -> anyhow::Result<u32> {
    let started = Instant::now();
    loop {
        match of_run(run) {
            Ok(list) => {
                return list.iter().find(|p| p.process == name).map(|p| p.pid).with_context(|| {
                    let names: Vec<&str> = list.iter().map(|p| p.process.as_str()).collect();
                    format!("the run has no process {name:?}: {names:?}")
                });
            }
            Err(e) if started.elapsed() >= timeout => return Err(e),
            Err(_) => std::thread::sleep(Duration::from_millis(20)),
        }
    }
}

/// Whether process `pid` exists and is not a zombie.
pub fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state is the field after the command in parentheses (which may hold spaces).
        Ok(stat) => {
            stat.rsplit_once(')').is_none_or(|(_, rest)| !rest.trim_start().starts_with('Z'))
        }
        Err(_) => false,
    }
}

/// Whether `pid` is alive and an advswarm process (or `ip netns exec` of one): a pid that
/// died early may belong to someone else's process by now.
pub fn ours_alive(pid: u32) -> bool {
    alive(pid)
        && std::fs::read(format!("/proc/{pid}/cmdline"))
            .is_ok_and(|c| String::from_utf8_lossy(&c).contains("advswarm"))
}

/// Waits (at most `timeout`) until none of `pids` is alive; returns those still alive.
pub fn wait_all_dead(pids: &[u32], timeout: Duration) -> Vec<u32> {
    let deadline = Instant::now() + timeout;
    while pids.iter().any(|&p| alive(p)) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    pids.iter().copied().filter(|&p| alive(p)).collect()
}

/// Sends `signal` to process `pid`.
///
/// # Errors
/// When the process is gone or not ours to signal.
pub fn signal(pid: u32, signal: Signal) -> anyhow::Result<()> {
    let raw = i32::try_from(pid).context("no such pid")?;
    kill(Pid::from_raw(raw), signal).with_context(|| format!("cannot send {signal} to {pid}"))
}

/// Pids killed with SIGKILL when dropped, if still alive and advswarm's: a failing test leaves
/// no process of its run flying into the next test's.
#[derive(Debug, Default)]
pub struct Leftovers(pub Vec<u32>);

impl Drop for Leftovers {
    fn drop(&mut self) {
        for &pid in self.0.iter().filter(|&&p| ours_alive(p)) {
            let _ = signal(pid, Signal::SIGKILL);
        }
    }
}
