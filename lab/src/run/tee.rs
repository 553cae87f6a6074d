//! A child's output on its way to its log: the launcher reads the child's stdout and stderr (one
//! pipe), appends each line to `logs/<process>.log` and keeps the last lines in memory.
//!
//! Why not hand the child its log file, as before: a child that fails because its disk is full
//! cannot write its error into a log on that same disk, and the launcher's death report, where a
//! user reads it, said "(nothing logged)" instead of which file filled up. Through the pipe the
//! launcher holds the lines whether or not the log takes them, and says so when it does not.

use anyhow::Context;
use std::collections::VecDeque;
use std::fs::File;
use std::io::{BufRead, BufReader, PipeReader, Write};
use std::path::PathBuf;
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// Lines kept for a death report.
const TAIL_LINES: usize = 15;

/// How long a death report waits for a dead child's last lines to come through the pipe.
const SETTLE: Duration = Duration::from_secs(1);

/// The copying thread of one child and what it has seen.
pub struct Tee {
    shared: Arc<Mutex<Shared>>,
    thread: JoinHandle<()>,
}

#[derive(Default)]
struct Shared {
    /// The last [`TAIL_LINES`] lines.
    tail: VecDeque<String>,
    /// Why the log stopped taking lines, the first time it did.
    log_error: Option<String>,
}

impl Tee {
    /// Starts copying `from` into `log` (opened for appending at `path`) until the child and
    /// everything it started have closed the pipe.
    pub fn start(from: PipeReader, mut log: File, path: PathBuf) -> anyhow::Result<Self> {
        let shared = Arc::new(Mutex::new(Shared::default()));
        let seen = Arc::clone(&shared);
        let name = path.file_stem().map_or("child".into(), |s| s.to_string_lossy().into_owned());
        let thread = std::thread::Builder::new()
            .name(format!("log-{name}"))
            .spawn(move || {
                for line in BufReader::new(from).split(b'\n') {
                    let Ok(line) = line else { break };
                    let mut shared = lock(&seen);
                    if shared.log_error.is_none()
                        && let Err(e) = log.write_all(&line).and_then(|()| log.write_all(b"\n"))
                    {
                        shared.log_error = Some(format!(
                            "launcher: cannot write {}: {e}; the lines from here on are not in it",
                            path.display()
                        ));
                    }
                    if shared.tail.len() == TAIL_LINES {
                        shared.tail.pop_front();
                    }
                    shared.tail.push_back(String::from_utf8_lossy(&line).into_owned());
                }
            })
            .context("cannot start a thread for a child's log")?;
        Ok(Self { shared, thread })
    }

    /// The last lines the child wrote and, if its log stopped taking them, why. Waits a moment
    /// for those of a child that has just died to come through.
    pub fn last_lines(&self) -> (Vec<String>, Option<String>) {
        let deadline = Instant::now() + SETTLE;
        while !self.thread.is_finished() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        let shared = lock(&self.shared);
        (shared.tail.iter().cloned().collect(), shared.log_error.clone())
    }
}

/// The shared state, even if a holder panicked (it holds only strings).
fn lock(shared: &Mutex<Shared>) -> MutexGuard<'_, Shared> {
    shared.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_reach_the_log_and_the_tail_even_when_the_log_is_full() {
        let dir = tempfile::TempDir::new().unwrap();
        let path = dir.path().join("agent-r1.log");
        let (reader, mut writer) = std::io::pipe().unwrap();
        let log = File::options().create(true).append(true).open(&path).unwrap();
        let tee = Tee::start(reader, log, path.clone()).unwrap();
        for i in 0..20 {
            writeln!(writer, "line {i}").unwrap();
        }
        drop(writer);
        let (tail, error) = tee.last_lines();
        assert_eq!(tail.len(), TAIL_LINES);
        assert_eq!(tail.last().map(String::as_str), Some("line 19"));
        assert_eq!(error, None);
        assert_eq!(std::fs::read_to_string(&path).unwrap().lines().count(), 20);

        if !std::path::Path::new("/dev/full").exists() {
            eprintln!("skipped the full log: no /dev/full");
            return;
        }
        let (reader, mut writer) = std::io::pipe().unwrap();
        let full = File::options().append(true).open("/dev/full").unwrap();
        let tee = Tee::start(reader, full, "/dev/full".into()).unwrap();
        writeln!(writer, "error: agent-r1: cannot write out/agent-r1.csv: No space left").unwrap();
        drop(writer);
        let (tail, error) = tee.last_lines();
        assert_eq!(tail, ["error: agent-r1: cannot write out/agent-r1.csv: No space left"]);
        let error = error.unwrap_or_default();
        assert!(error.contains("cannot write /dev/full: No space left on device"), "{error}");
    }
}
