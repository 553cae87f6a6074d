//! No process of a run outlives the launcher: a launcher killed outright (SIGKILL, where no
//! code of it runs) takes its children with it.
//!
//! Every test kills whatever it started on the way out (a `Leftovers` guard), so a failing
//! assertion leaves no agent flying into the next test's run.

mod common;

use common::{Leftovers, Run, exp01_with, kill_pid, spawn_run, wait_rows};
use nix::sys::signal::Signal;
use std::time::Duration;

/// The pids of the run's processes in processes.json, once it lists `names`.
fn pids_of(run: &Run, names: &[&str]) -> Vec<u32> {
    names.iter().map(|p| common::pid_of(run, p)).collect()
}

#[test]
fn a_launcher_killed_outright_takes_its_children_with_it() {
    let run = Run::new(&exp01_with(&[("ticks = 1000", "ticks = 1000000")]));
    let mut child = spawn_run(&run);
    let _guard = Leftovers(vec![child.id()]);
    assert!(
        wait_rows(&run.out().join("agent-r1.csv"), 50, Duration::from_secs(60)),
        "agent r1 never logged 50 ticks"
    );
    let pids = pids_of(&run, &["sim", "agent-r1", "agent-r2"]);
    let _children = Leftovers(pids.clone());
    kill_pid(child.id(), Signal::SIGKILL);
    let _ = child.wait();
    // The parent-death signal reaches them at once; allow for a busy machine.
    let orphans = common::wait_all_dead(&pids, Duration::from_secs(5));
    assert!(orphans.is_empty(), "children outlived a SIGKILLed launcher: {orphans:?}");
}
