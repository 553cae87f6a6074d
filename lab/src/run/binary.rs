//! Which program the launcher runs its children from: the simulator, the agents, the attacker,
//! the lab's routers are all subcommands of the `advswarm` executable.
//!
//! Inside `advswarm` itself that is the running binary ([`running_as_advswarm`]). A program of a
//! user's own that links this crate (an example, an integration test) is not `advswarm`, so the
//! launcher looks for one, in this order: the path given to [`set_child_executable`], the
//! `ADVSWARM_BIN` environment variable, the running binary if it is named `advswarm`, and an
//! `advswarm` beside the running binary or one directory up (cargo puts examples in `target/<profile>/examples/`
//! and tests in `target/<profile>/deps/`, the binary in `target/<profile>/`).

use anyhow::Context;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The name of the executable whose subcommands are the run's processes.
pub const EXECUTABLE: &str = "advswarm";

static CHOSEN: OnceLock<PathBuf> = OnceLock::new();

/// Set by the `advswarm` executable itself, whatever its file is named: its children are it.
static IS_ADVSWARM: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Says that the running program is the `advswarm` executable (its `main` calls this first):
/// every launch then runs its children from this very binary, whatever its file is named.
pub fn running_as_advswarm() {
    IS_ADVSWARM.store(true, std::sync::atomic::Ordering::Relaxed);
}

/// Makes `path` the executable every later launch in this process runs its children from.
///
/// # Errors
/// When `path` is not a file, or another path was set before.
pub fn set_child_executable(path: impl Into<PathBuf>) -> anyhow::Result<()> {
    let path = path.into();
    anyhow::ensure!(path.is_file(), "{}: no advswarm executable there", path.display());
    let set = CHOSEN.get_or_init(|| path.clone());
    anyhow::ensure!(
        *set == path,
        "the advswarm executable is {} already; cannot switch to {}",
        set.display(),
        path.display()
    );
    Ok(())
}

/// The program a launch spawns its children from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ChildExecutable {
    /// The running binary (it is `advswarm`): run through `/proc/self/exe`.
    Own(PathBuf),
    /// Another `advswarm` executable, by path.
    Other(PathBuf),
}

impl ChildExecutable {
    /// Its path.
    pub fn path(&self) -> &Path {
        match self {
            ChildExecutable::Own(p) | ChildExecutable::Other(p) => p,
        }
    }

    /// A command that runs it. The running binary is run as `/proc/self/exe` (in the forked
    /// child, the same inode as ours) with its path as argv0, so that a `cargo build` that
    /// replaces target/release/advswarm during a long `reproduce` does not make every later run
    /// fail to start its children (the path would name the new binary, or nothing while the
    /// linker writes it). Elsewhere than Linux, the path itself.
    pub fn command(&self) -> Command {
        let proc_exe = Path::new("/proc/self/exe");
        match self {
            ChildExecutable::Own(exe) if proc_exe.exists() => {
                let mut c = Command::new(proc_exe);
                c.arg0(exe);
                c
            }
            other => Command::new(other.path()),
        }
    }
}

/// The executable to run children from (module docs: the order in which it is looked for).
///
/// # Errors
/// When none is found, saying how to give one.
pub fn child_executable() -> anyhow::Result<ChildExecutable> {
    if let Some(path) = CHOSEN.get() {
        return Ok(ChildExecutable::Other(path.clone()));
    }
    let me = std::env::current_exe().context("cannot find the running executable")?;
    // Linux names a running binary whose file was replaced or removed `<path> (deleted)`: it
    // is still this binary, run through /proc/self/exe.
    let me = match me.to_str().and_then(|p| p.strip_suffix(" (deleted)")) {
        Some(path) => PathBuf::from(path),
        None => me,
    };
    if IS_ADVSWARM.load(std::sync::atomic::Ordering::Relaxed) {
        return Ok(ChildExecutable::Own(me));
    }
    if let Some(path) = std::env::var_os("ADVSWARM_BIN") {
        let path = PathBuf::from(path);
        anyhow::ensure!(path.is_file(), "ADVSWARM_BIN={}: no such file", path.display());
        return Ok(ChildExecutable::Other(path));
    }
    if me.file_name().is_some_and(|s| s == EXECUTABLE) {
        return Ok(ChildExecutable::Own(me));
    }
    let beside = me.parent().into_iter().flat_map(|dir| [Some(dir), dir.parent()]).flatten();
    for dir in beside {
        let candidate = dir.join(EXECUTABLE);
        if candidate.is_file() {
            return Ok(ChildExecutable::Other(candidate));
        }
    }
    anyhow::bail!(
        "no advswarm executable to run the run's processes: build it (cargo build --bin \
         advswarm), or name it with ADVSWARM_BIN or advswarm_lab::run::set_child_executable \
         ({} is not one)",
        me.display()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_program_not_named_advswarm_finds_the_binary_beside_it_or_says_how_to_give_one() {
        // A test binary (target/<profile>/deps/lab-…) is not advswarm: the binary beside its
        // directory is found if it was built, and otherwise the error says what to do.
        match child_executable() {
            Ok(exe) => {
                assert_eq!(exe.path().file_name().unwrap(), EXECUTABLE);
                assert!(matches!(exe, ChildExecutable::Other(_)));
            }
            Err(e) => assert!(format!("{e:#}").contains("ADVSWARM_BIN"), "{e:#}"),
        }
        assert!(set_child_executable("/nonexistent/advswarm").is_err());
    }
}
