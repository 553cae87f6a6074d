//! `[security]`: who may open a session to the run's router, and what each process may say on
//! the bus once it has (docs/security.md).
//!
//! Every process has a [`Role`]. The rights of each role are derived from the experiment
//! ([`rights`]): robot i's agent puts only on its own keys, the simulator on the world's, the
//! attacker on the `*_attacked` keys and `attack/**`, an observer on none; each subscribes only
//! to what it reads. They become Zenoh's own access-control rules (default deny) on the router,
//! and a role is known by its user name (`mode = "usrpwd"`) or its certificate's common name
//! (`mode = "tls"`, mutual TLS) — credentials made by [`credentials`] (`advswarm keys init`, or
//! per run by `advswarm run` and `advswarm fly`). Zenoh enforces all of it; this module only
//! writes Zenoh's configuration, so a deployment can hand-write the same keys.

pub mod cli;
pub mod credentials;
pub mod layout;
pub mod rights;
#[cfg(test)]
mod tests;
pub mod zenoh_config;

use advswarm_experiment::role::Role;
use advswarm_experiment::security::SecurityMode;

/// How long credentials made for one run are valid, days.
pub const PER_RUN_DAYS: u32 = 2;

/// A process's identity on a secure bus: the mode, the credentials directory, its role.
#[derive(Debug, Clone, PartialEq)]
pub struct Identity {
    /// `usrpwd` or `tls` (never `none`: no identity is needed then).
    pub mode: SecurityMode,
    /// The credentials directory (`advswarm keys init`'s layout, [`layout::Layout`]).
    pub dir: std::path::PathBuf,
    /// Who this process is.
    pub role: Role,
    /// The swarm it joins (credentials made for another swarm are refused).
    pub swarm: String,
}

/// Zenoh's runtimes folded onto one worker thread, for processes on a TLS bus.
///
/// zenoh-link-tls 1.10 reads and writes each link's rustls stream from its `rx` and `tx`
/// threads at once, which rustls does not support (eclipse-zenoh/zenoh#2557): measured here, a
/// lockstep Exp. 1 over TLS stalled 32 times for the simulator's 1 s resend (37 s instead of
/// 4 s), records stuck in the stream until the next write. One thread for every Zenoh runtime
/// keeps a link's reads and writes from overlapping; the same run then takes 4.1 s.
pub const TLS_ZENOH_RUNTIME: &str = "(app: (worker_threads: 1), acc: (handover: app), tx: (handover: app), rx: (handover: app), net: (handover: app))";

/// Whether an experiment file asks for `[security] mode = "tls"`: a light read of one field,
/// before anything starts (its errors are left for the real load to report).
pub fn file_wants_tls(path: &std::path::Path) -> bool {
    let Ok(text) = std::fs::read_to_string(path) else { return false };
    let Ok(table) = text.parse::<toml::Table>() else { return false };
    table
        .get("security")
        .and_then(|s| s.get("mode"))
        .and_then(|m| m.as_str())
        .is_some_and(|m| m == SecurityMode::Tls.as_str())
}

/// Whether any experiment file in `dir` (not its subdirectories) asks for TLS: a batch that
/// runs them in-process needs the workaround as much as a single run does.
pub fn dir_wants_tls(dir: &std::path::Path) -> bool {
    let Ok(entries) = std::fs::read_dir(dir) else { return false };
    entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .any(|p| p.extension().is_some_and(|e| e == "toml") && file_wants_tls(&p))
}

/// Sets `ZENOH_RUNTIME` to [`TLS_ZENOH_RUNTIME`] for this process and the children it spawns,
/// unless the user set it.
///
/// # Safety
/// Must be called before any other thread exists (first thing in `main`): it changes the
/// process environment.
pub unsafe fn serialize_zenoh_for_tls() {
    if std::env::var_os("ZENOH_RUNTIME").is_none() {
        // SAFETY: the caller guarantees that no other thread runs yet.
        unsafe { std::env::set_var("ZENOH_RUNTIME", TLS_ZENOH_RUNTIME) };
    }
}
