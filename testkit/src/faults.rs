//! Faults a test injects into a run: a signal to one of its processes, busy CPUs, a full disk.

use crate::processes;
use advswarm_experiment::rundir::RunDir;
pub use nix::sys::signal::Signal;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// Sends `signal` to the run's process `name` (`agent-r2`, `sim`, `attacker`, …), waiting at
/// most `timeout` for the launcher to list it; its pid.
///
/// # Errors
/// When the run has no such process in time, or it cannot be signalled.
pub fn signal_process(
    run: &RunDir,
    name: &str,
    signal: Signal,
    timeout: Duration,
) -> anyhow::Result<u32> {
    let pid = processes::pid_of(run, name, timeout)?;
    processes::signal(pid, signal)?;
    Ok(pid)
}

/// `n` threads spinning until dropped: a host busier than the run's processes expect.
#[derive(Debug)]
pub struct CpuHog {
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl CpuHog {
    /// Starts `n` busy threads.
    pub fn start(n: usize) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let threads = (0..n)
            .map(|_| {
                let stop = stop.clone();
                std::thread::spawn(move || {
                    let mut x = 0u64;
                    while !stop.load(Ordering::Relaxed) {
                        x = std::hint::black_box(
                            x.wrapping_mul(6364136223846793005).wrapping_add(1),
                        );
                    }
                })
            })
            .collect();
        CpuHog { stop, threads }
    }
}

impl Drop for CpuHog {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// A tmpfs of `size` (mount's `size=`, e.g. "64k") on a directory, for what a full disk does
/// to a run; unmounted when dropped, so a failing test cleans up too. Declare it after what
/// owns the directory, so that it is dropped first.
#[derive(Debug)]
pub struct TinyTmpfs {
    dir: PathBuf,
}

impl TinyTmpfs {
    /// Mounts it on `dir` (created). `None`, saying why on stderr, where this process cannot
    /// mount (not root, or no CAP_SYS_ADMIN in a container): the caller skips its test.
    pub fn mount(dir: &Path, size: &str) -> Option<Self> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            eprintln!("skipped: mounting a tmpfs to fill up needs root");
            return None;
        }
        if let Err(e) = std::fs::create_dir_all(dir) {
            eprintln!("skipped: cannot create {}: {e}", dir.display());
            return None;
        }
        let mounted = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .status();
        match mounted {
            Ok(s) if s.success() => Some(TinyTmpfs { dir: dir.to_owned() }),
            other => {
                eprintln!("skipped: cannot mount a tmpfs on {}: {other:?}", dir.display());
                None
            }
        }
    }

    /// The mounted directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

impl Drop for TinyTmpfs {
    fn drop(&mut self) {
        // Lazy, so that a process a failed test left behind cannot keep it mounted.
        let _ = std::process::Command::new("umount").arg("-l").arg(&self.dir).status();
    }
}
