//! The `advswarm` executable a test's runs spawn their processes from.

use anyhow::Context;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The `advswarm` executable, made the one every launch of this process runs its children from
/// (`advswarm_lab::run::set_child_executable`). Found as the launcher finds it
/// (`advswarm_lab::run::child_executable`: `ADVSWARM_BIN`, or beside the running program); when
/// there is none and the program runs under cargo (`cargo run --example`, `cargo test`), it is
/// built first with the running cargo, in the running program's profile.
///
/// # Errors
/// When there is none and it cannot be built.
pub fn executable() -> anyhow::Result<PathBuf> {
    let path = match advswarm_lab::run::child_executable() {
        Ok(exe) => exe.path().to_owned(),
        Err(not_found) => build().with_context(|| format!("{not_found:#}"))?,
    };
    advswarm_lab::run::set_child_executable(&path)?;
    Ok(path)
}

/// `cargo build --bin advswarm` with the cargo that runs this program, into the target
/// directory the running program is in.
fn build() -> anyhow::Result<PathBuf> {
    let cargo = std::env::var_os("CARGO").context("not run by cargo: cannot build advswarm")?;
    let me = std::env::current_exe().context("cannot find the running executable")?;
    // target/<profile>/examples/<me> or target/<profile>/deps/<me>.
    let profile_dir = me.parent().and_then(Path::parent).context("no target directory")?;
    let target_dir = profile_dir.parent().context("no target directory")?;
    let release = profile_dir.file_name().is_some_and(|p| p == "release");
    let mut cmd = Command::new(cargo);
    cmd.args(["build", "--bin", "advswarm", "--target-dir"]).arg(target_dir);
    if release {
        cmd.arg("--release");
    }
    if let Some(dir) = std::env::var_os("CARGO_MANIFEST_DIR") {
        cmd.current_dir(dir);
    }
    let status = cmd.status().context("cannot run cargo build")?;
    anyhow::ensure!(status.success(), "cargo build --bin advswarm failed ({status})");
    let built = profile_dir.join("advswarm");
    anyhow::ensure!(built.is_file(), "cargo built no {}", built.display());
    Ok(built)
}
