//! Tests of the atomic writer: a write that fails (a full tmpfs, a failing writer) leaves the old
//! file and no temporary file; a full device's error names the file.

use super::*;
use crate::testfs::TinyTmpfs;
use std::os::unix::fs::FileTypeExt;
use tempfile::TempDir;

/// The names in `dir`, sorted.
fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn writes_a_new_file_and_replaces_an_old_one_with_the_usual_permissions() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("summary.json");
    write_atomic(&path, b"first").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"first");
    write_atomic_with(&path, |w| Ok(w.write_all(b"second, longer")?)).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"second, longer");
    assert_eq!(names(dir.path()), ["summary.json"]);
    // As File::create would make it (0666 less the umask), not the temporary file's 0600.
    let plain = dir.path().join("plain");
    File::create(&plain).unwrap();
    let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode(&path), mode(&plain));
}

#[test]
fn a_failing_writer_leaves_the_old_file_and_no_temporary_file() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("log.csv");
    std::fs::write(&path, "old\n").unwrap();
    let err = write_atomic_with(&path, |w| {
        w.write_all(b"half a ro")?;
        anyhow::bail!("the row source failed")
    })
    .unwrap_err();
    let err = format!("{err:#}");
    assert!(err.contains("cannot write") && err.contains("log.csv"), "{err}");
    assert!(err.contains("the row source failed"), "the cause is kept: {err}");
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "old\n");
    assert_eq!(names(dir.path()), ["log.csv"]);
}

#[test]
fn a_full_disk_leaves_the_old_file_intact_and_no_temporary_file() {
    let Some(fs) = TinyTmpfs::mount("16k") else { return };
    let path = fs.path().join("agent-r1.stats.json");
    std::fs::write(&path, "{\"ticks\": 1}\n").unwrap();
    // Four times what the file system holds: the write, the flush or the fsync fails.
    let big = vec![b'x'; 64 * 1024];
    let err = format!("{:#}", write_atomic(&path, &big).unwrap_err());
    assert!(err.contains(&path.display().to_string()), "names the file: {err}");
    assert!(err.contains("No space left on device"), "keeps the OS error: {err}");
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "{\"ticks\": 1}\n");
    assert_eq!(names(fs.path()), ["agent-r1.stats.json"], "no temporary file left");
    // And with the space back, the same call succeeds.
    write_atomic(&path, b"{\"ticks\": 2}\n").unwrap();
    assert_eq!(std::fs::read_to_string(&path).unwrap(), "{\"ticks\": 2}\n");
}

#[test]
fn a_full_device_is_written_in_place_and_its_error_names_it() {
    let full = Path::new("/dev/full");
    if !full.exists() {
        eprintln!("skipped: no /dev/full");
        return;
    }
    let err = format!("{:#}", write_atomic(full, b"{}").unwrap_err());
    assert!(err.contains("cannot write /dev/full"), "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(std::fs::metadata(full).unwrap().file_type().is_char_device(), "not renamed over");
}

#[test]
fn a_path_that_names_no_file_is_an_error_naming_it() {
    let err = format!("{:#}", write_atomic(Path::new("/"), b"x").unwrap_err());
    assert!(err.contains("cannot write /: it names no file"), "{err}");
}

#[test]
fn stale_temporary_files_of_a_killed_writer_are_removed_and_nothing_else() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("sim.stats.json");
    for name in [
        ".sim.stats.json.a1B2c3.tmp",
        ".summary.json.x.tmp",
        "sim.stats.json",
        ".sim.stats.json.keep",
    ] {
        std::fs::write(dir.path().join(name), "").unwrap();
    }
    remove_stale_temps(&path).unwrap();
    assert_eq!(
        names(dir.path()),
        [".sim.stats.json.keep", ".summary.json.x.tmp", "sim.stats.json"]
    );
}
