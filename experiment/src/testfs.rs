//! Test support: a tiny tmpfs to fill up, for the tests of what a full disk does to the writers.

use std::path::Path;
use std::process::Command;
use tempfile::TempDir;

/// A tmpfs of a given size mounted on a fresh temporary directory, unmounted when dropped (so a
/// failing test cleans up too).
pub struct TinyTmpfs {
    dir: TempDir,
}

impl TinyTmpfs {
    /// `None`, saying why, where this process cannot mount (not root, or no CAP_SYS_ADMIN in a
    /// container): the caller skips its test.
    pub fn mount(size: &str) -> Option<Self> {
        // SAFETY: geteuid has no preconditions.
        if unsafe { libc::geteuid() } != 0 {
            eprintln!("skipped: mounting a tmpfs to fill up needs root");
            return None;
        }
        let dir = TempDir::new().unwrap();
        let mounted = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir.path())
            .status();
        match mounted {
            Ok(s) if s.success() => Some(Self { dir }),
            other => {
                eprintln!("skipped: cannot mount a tmpfs on {}: {other:?}", dir.path().display());
                None
            }
        }
    }

    /// The mount point.
    pub fn path(&self) -> &Path {
        self.dir.path()
    }
}

impl Drop for TinyTmpfs {
    fn drop(&mut self) {
        // Lazy, so that a file a failed test left open cannot keep it mounted; the TempDir then
        // removes the empty mount point.
        let _ = Command::new("umount").arg("-l").arg(self.dir.path()).status();
    }
}
