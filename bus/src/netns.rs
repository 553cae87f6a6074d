//! The system side of a lab: `ip` and `nft` commands with errors that name the command and
//! quote what it printed, the ownership markers under `/run/advswarm-netlab`, and running code
//! inside a namespace.

use anyhow::{Context, anyhow, bail};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// Where labs record who owns them (one `<tag>.pid` JSON file each).
pub const MARKER_DIR: &str = "/run/advswarm-netlab";

/// Whether `program` is an executable file in a directory of `PATH`.
pub fn on_path(program: &str) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::env::var_os("PATH").is_some_and(|paths| {
        std::env::split_paths(&paths).any(|dir| {
            std::fs::metadata(dir.join(program))
                .is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
        })
    })
}

/// A clear error when a system tool the lab needs is not installed: what needs it and the
/// Debian package that has it.
///
/// # Errors
/// When `program` is on no directory of `PATH`.
pub fn require_tool(program: &str, package: &str, needed_for: &str) -> anyhow::Result<()> {
    if on_path(program) {
        return Ok(());
    }
    bail!(
        "{needed_for} needs `{program}`, which is not installed (not on PATH): install it with \
         `apt-get install {package}` (Debian, Ubuntu) or your system's {package} package"
    )
}

/// Runs `ip ARGS`, returning its stdout; the error quotes the command and its stderr.
pub fn ip(args: &[&str]) -> anyhow::Result<String> {
    require_tool("ip", "iproute2", "the network lab")?;
    run(Command::new("ip").args(args), &format!("ip {}", args.join(" ")), None)
}

/// Runs `ip -n NS ARGS` (the command applies inside namespace `ns`).
pub fn ip_in(ns: &str, args: &[&str]) -> anyhow::Result<String> {
    let mut all = vec!["-n", ns];
    all.extend_from_slice(args);
    ip(&all)
}

/// Loads an nftables ruleset (nft's own syntax) into namespace `ns`.
pub fn nft_in(ns: &str, ruleset: &str) -> anyhow::Result<()> {
    require_tool("nft", "nftables", "the network lab's loss and cut links")?;
    let mut cmd = Command::new("ip");
    cmd.args(["netns", "exec", ns, "nft", "-f", "-"]);
    run(&mut cmd, &format!("ip netns exec {ns} nft -f - (ruleset below)\n{ruleset}"), Some(ruleset))
        .map(drop)
}

/// Sets a sysctl inside namespace `ns` (`/proc/sys/net` follows the caller's namespace).
pub fn sysctl_in(ns: &str, key_value: &str) -> anyhow::Result<()> {
    let mut cmd = Command::new("ip");
    cmd.args(["netns", "exec", ns, "sysctl", "-qw", key_value]);
    run(&mut cmd, &format!("ip netns exec {ns} sysctl -w {key_value}"), None).map(drop)
}

fn run(cmd: &mut Command, what: &str, stdin: Option<&str>) -> anyhow::Result<String> {
    cmd.stdin(if stdin.is_some() { Stdio::piped() } else { Stdio::null() })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child = cmd.spawn().with_context(|| format!("cannot run `{what}`"))?;
    if let (Some(text), Some(mut pipe)) = (stdin, child.stdin.take()) {
        pipe.write_all(text.as_bytes()).with_context(|| format!("writing to `{what}`"))?;
    }
    let out = child.wait_with_output().with_context(|| format!("waiting for `{what}`"))?;
    if !out.status.success() {
        bail!("`{what}` failed ({}): {}", out.status, String::from_utf8_lossy(&out.stderr).trim());
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// The namespaces `ip netns list` shows.
pub fn list_netns() -> anyhow::Result<Vec<String>> {
    // Lines read "name" or "name (id: 3)".
    Ok(ip(&["netns", "list"])?
        .lines()
        .filter_map(|l| l.split_whitespace().next().map(str::to_owned))
        .collect())
}

/// Deletes a namespace; one that is already gone is not an error.
pub fn delete_netns(ns: &str) -> anyhow::Result<()> {
    match ip(&["netns", "delete", ns]) {
        Ok(_) => Ok(()),
        Err(_) if !Path::new("/run/netns").join(ns).exists() => Ok(()),
        Err(e) => Err(e),
    }
}

/// Runs `f` on a fresh thread that has joined namespace `ns`: sockets it opens live there
/// (the network namespace is per thread; this process's other threads are unaffected). The
/// lab's tests use it, and `virtual-tello --netns` opens a drone's sockets in its namespace.
pub fn in_netns<T: Send>(ns: &str, f: impl FnOnce() -> T + Send) -> anyhow::Result<T> {
    let path = Path::new("/run/netns").join(ns);
    let file = std::fs::File::open(&path)
        .with_context(|| format!("cannot open namespace {}", path.display()))?;
    std::thread::scope(|scope| {
        let handle = scope.spawn(move || {
            use std::os::fd::AsRawFd;
            // SAFETY: setns on an fd we own, affecting only this thread.
            let rc = unsafe { libc::setns(file.as_raw_fd(), libc::CLONE_NEWNET) };
            if rc != 0 {
                return Err(anyhow!("setns into {ns}: {}", std::io::Error::last_os_error()));
            }
            Ok(f())
        });
        handle.join().map_err(|_| anyhow!("the thread in namespace {ns} panicked"))?
    })
}

/// Who owns a lab: recorded before its first namespace exists, removed after its last is gone.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Marker {
    /// The owning process.
    pub pid: u32,
    /// Its start time (clock ticks since boot, /proc/PID/stat field 22), so that a recycled
    /// pid does not pass for the owner.
    pub start_time: u64,
    /// Kept on purpose (`advswarm netlab up`): only `netlab down` removes it.
    pub keep: bool,
    /// Every namespace the lab creates (all start with `<tag>-`).
    pub namespaces: Vec<String>,
}

impl Marker {
    /// A marker owned by this process.
    pub fn mine(namespaces: Vec<String>) -> Self {
        let pid = std::process::id();
        Self { pid, start_time: start_time(pid).unwrap_or(0), keep: false, namespaces }
    }

    /// Whether the owning process still runs.
    pub fn owner_alive(&self) -> bool {
        start_time(self.pid).is_some_and(|t| self.start_time == 0 || t == self.start_time)
    }
}

/// The marker file of a tag.
pub fn marker_path(tag: &str) -> PathBuf {
    Path::new(MARKER_DIR).join(format!("{tag}.pid"))
}

/// Writes (or rewrites) a tag's marker.
pub fn write_marker(tag: &str, marker: &Marker) -> anyhow::Result<()> {
    std::fs::create_dir_all(MARKER_DIR).with_context(|| format!("cannot create {MARKER_DIR}"))?;
    let path = marker_path(tag);
    std::fs::write(&path, serde_json::to_vec_pretty(marker)?)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Reads a tag's marker; `None` if there is none.
pub fn read_marker(tag: &str) -> anyhow::Result<Option<Marker>> {
    let path = marker_path(tag);
    match std::fs::read(&path) {
        Ok(bytes) => serde_json::from_slice(&bytes)
            .map(Some)
            .with_context(|| format!("{} is not a netlab marker", path.display())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(anyhow!("cannot read {}: {e}", path.display())),
    }
}

/// Every tag with a marker.
pub fn marker_tags() -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(MARKER_DIR) else { return Vec::new() };
    let mut tags: Vec<String> = entries
        .filter_map(|e| e.ok())
        .filter_map(|e| e.file_name().to_str()?.strip_suffix(".pid").map(str::to_owned))
        .collect();
    tags.sort();
    tags
}

/// Deletes a lab's namespaces (only those its marker lists and that carry its tag) and then
/// the marker; returns the namespaces deleted.
pub fn remove_lab(tag: &str, marker: &Marker) -> anyhow::Result<Vec<String>> {
    let present = list_netns()?;
    let prefix = format!("{tag}-");
    let mut removed = Vec::new();
    let mut errors = Vec::new();
    for ns in marker.namespaces.iter().filter(|ns| ns.starts_with(&prefix)) {
        if present.contains(ns) {
            match delete_netns(ns) {
                Ok(()) => removed.push(ns.clone()),
                Err(e) => errors.push(format!("{e:#}")),
            }
        }
    }
    if !errors.is_empty() {
        bail!("lab {tag}: {}", errors.join("; "));
    }
    match std::fs::remove_file(marker_path(tag)) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            bail!("cannot remove {}: {e}", marker_path(tag).display())
        }
        _ => Ok(removed),
    }
}

/// A process's start time from /proc/PID/stat; `None` if it does not exist.
fn start_time(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // "pid (comm) state ppid …": comm may hold spaces and ')', so split after the last ')'.
    let (_, rest) = stat.rsplit_once(')')?;
    // Field 22 overall is the 20th after comm (fields 3.. start at index 0).
    rest.split_whitespace().nth(19)?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_system_tool_is_named_with_its_install_line() {
        assert!(on_path("sh"), "sh is on every PATH this runs on");
        require_tool("sh", "dash", "a test").expect("present");
        let e = require_tool("advswarm-no-such-tool", "nftables", "[netlab] loss_percent")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("[netlab] loss_percent needs `advswarm-no-such-tool`"), "{e}");
        assert!(e.contains("apt-get install nftables"), "{e}");
    }
}
