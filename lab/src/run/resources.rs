//! Whether this host can hold a run's processes, checked before any is spawned: a config with
//! a thousand robots, one process each, would otherwise start hundreds of processes on two
//! cores and fail (or swap) long after the mistake. The refusal gives the numbers and the way
//! out, `[agent] robots_per_process` (docs/topology.md).

use advswarm_experiment::Experiment;
use advswarm_experiment::robots::AgentProgram;

/// Agent processes a core can run: the topology lab's 100 robots a process each on 2 cores
/// (about 20 ticks/s in lockstep) still pass; a thousand do not.
pub(super) const PROCESSES_PER_CORE: usize = 64;

/// What one agent process holds at most, MiB: measured 13–23 on the oracle camera (BENCHMARKS.md),
/// far more with ONNX Runtime and its model loaded.
fn agent_mib(exp: &Experiment) -> u64 {
    if exp.perception.uses_detector() { 256 } else { 32 }
}

/// The memory the kernel says new processes can have, MiB (`MemAvailable`); `None` where
/// `/proc/meminfo` cannot tell.
fn available_mib() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024)
}

/// Refuses a run whose agent processes this host cannot hold: more than
/// [`PROCESSES_PER_CORE`] a core, or more memory than is available, naming both numbers and the
/// `robots_per_process` that would fit.
pub(super) fn check(exp: &Experiment) -> anyhow::Result<()> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let command_agents =
        exp.robots.iter().filter(|r| matches!(r.agent, AgentProgram::Command(_))).count();
    let processes = exp.agent_processes().len() + command_agents;
    let robots = exp.robots.len();
    let per = exp.agent.robots_per_process;
    let fits = |most: usize| robots.div_ceil(most.max(1));
    let most = PROCESSES_PER_CORE * cores;
    anyhow::ensure!(
        processes <= most,
        "{robots} robots, {per} a process: {processes} agent processes, more than this host's \
         {cores} cores can run ({most} at most, {PROCESSES_PER_CORE} a core); set [agent] \
         robots_per_process = {} or more (docs/topology.md)",
        fits(most)
    );
    if let Some(available) = available_mib() {
        let each = agent_mib(exp);
        let need = processes as u64 * each;
        let room = (available * 4 / 5 / each).max(1) as usize;
        anyhow::ensure!(
            need <= available * 4 / 5,
            "{robots} robots, {per} a process: {processes} agent processes of up to {each} MiB \
             each need {need} MiB, more than 80 % of the {available} MiB this host has \
             available; set [agent] robots_per_process = {} or more (docs/topology.md)",
            fits(room)
        );
    }
    Ok(())
}
