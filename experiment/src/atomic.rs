//! Whole-file outputs, written atomically: to a temporary file beside the target, fsync'd, then
//! renamed over it.
//!
//! A process that dies, or a disk that fills up, halfway through `summary.json` must not leave a
//! truncated or empty file that a later reader takes for the real one (a full disk used to leave
//! 0-byte `*.stats.json` and `log.csv`). A rename within one directory is atomic, so a reader
//! sees either the old file or the complete new one; a failed write removes its temporary file
//! and leaves the target as it was. Every stats file, `summary.json`, `report.md`,
//! `processes.json`, the joined `log.csv`, the plots, `reproduce`'s tables and
//! `compare-attacks`' report go through [`write_atomic`] or [`write_atomic_with`].
//!
//! Every error names the target file and keeps the OS error in its chain. The name of the
//! process is added once where the process starts (`main.rs`), so that a message reads
//! `agent-r2: cannot write out/agent-r2.stats.json: No space left on device (os error 28)`.
//!
//! Streamed per-tick logs cannot be renamed each tick: they are `runlog::RowWriter`'s.

use anyhow::Context;
use std::fs::{File, Permissions};
use std::io::{BufWriter, Write};
use std::os::unix::fs::PermissionsExt;
use std::path::Path;

/// Writes `bytes` to `path` atomically (see the module). The error names `path`.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    write_atomic_with(path, |w| Ok(w.write_all(bytes)?))
}

/// Writes `path` atomically with what `fill` writes into the writer it is given (buffered):
/// for outputs made by a writer, such as a CSV table or an encoded image. Nothing appears at
/// `path` unless `fill` and every write succeed; an error from `fill` is returned with the
/// context "cannot write `path`".
///
/// An existing `path` that is neither a regular file nor a directory (a device such as
/// `/dev/full`, a FIFO) is written in place: there is no file to replace, and a rename would
/// replace the device node itself.
pub fn write_atomic_with<F>(path: &Path, fill: F) -> anyhow::Result<()>
where
    F: FnOnce(&mut dyn Write) -> anyhow::Result<()>,
{
    let cannot_write = || format!("cannot write {}", path.display());
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir()) {
        let file = File::create(path).with_context(cannot_write)?;
        let mut w = BufWriter::new(file);
        return fill(&mut w).and_then(|()| Ok(w.flush()?)).with_context(cannot_write);
    }
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .with_context(|| format!("cannot write {}: it names no file", path.display()))?;
    // The same directory, so that the rename never crosses file systems; a leading dot keeps it
    // out of globs such as `*.stats.json`. 0666 before the umask, as `File::create` gives (the
    // crate's default 0600 would hide a root-run lab's report from its user).
    let tmp = tempfile::Builder::new()
        .prefix(&format!(".{}.", name.to_string_lossy()))
        .suffix(".tmp")
        .permissions(Permissions::from_mode(0o666))
        .tempfile_in(dir)
        .with_context(|| {
            format!(
                "cannot write {}: cannot create a temporary file in {}",
                path.display(),
                dir.display()
            )
        })?;
    let mut w = BufWriter::new(tmp);
    // On any error the temporary file is dropped, which deletes it.
    let tmp = fill(&mut w)
        .and_then(|()| {
            let tmp = w.into_inner().map_err(|e| e.into_error())?;
            // Data on disk before the rename: otherwise a crash could leave the new name on an
            // empty file, the very state this module exists to prevent.
            tmp.as_file().sync_all()?;
            Ok(tmp)
        })
        .with_context(cannot_write)?;
    let tmp_path = tmp.path().to_owned();
    tmp.persist(path).map_err(|e| e.error).with_context(|| {
        format!("cannot write {}: cannot rename {} over it", path.display(), tmp_path.display())
    })?;
    // The rename itself is durable once the directory is synced. Best effort: the new file is
    // already in place and complete, so a failure here is no reason to report the write failed.
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Removes the temporary files that writers of `path` killed mid-write left beside it
/// (`.<name>.XXXXXX.tmp`), so that an output directory reused by a new run holds none.
pub fn remove_stale_temps(path: &Path) -> anyhow::Result<()> {
    let (Some(dir), Some(name)) = (path.parent(), path.file_name()) else { return Ok(()) };
    let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
    let prefix = format!(".{}.", name.to_string_lossy());
    let Ok(entries) = std::fs::read_dir(dir) else { return Ok(()) };
    for entry in entries.flatten() {
        let file = entry.file_name();
        let file = file.to_string_lossy();
        if file.starts_with(&prefix) && file.ends_with(".tmp") {
            std::fs::remove_file(entry.path())
                .with_context(|| format!("cannot remove {}", entry.path().display()))?;
        }
    }
    Ok(())
}

#[cfg(test)]
#[path = "atomic_tests.rs"]
mod tests;
