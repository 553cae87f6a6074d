//! Whether this process stood still: a thread that beats every [`BEAT`] and notes when one of
//! its sleeps overran by more than [`STOOD_STILL`]. Only a process that was not scheduled at
//! all (a SIGSTOP, a stalled host) makes that thread oversleep; a slow link or a blocking
//! publish delays the agent's loop, never the heartbeat. The loop asks before each input, so it
//! also sees a stop the heartbeat has not woken from yet.

use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Weak};
use std::time::{Duration, Instant};

/// How often the heartbeat beats.
pub(super) const BEAT: Duration = Duration::from_millis(100);

/// A sleep that overran by this much means the process stood still.
pub(super) const STOOD_STILL: Duration = Duration::from_secs(1);

#[derive(Debug)]
struct Beats {
    origin: Instant,
    /// The last beat, ns after `origin`.
    last_ns: AtomicU64,
    /// Overruns not yet taken by the loop, ns.
    pending_ns: AtomicU64,
}

/// The loop's handle on the heartbeat; the thread ends when this is dropped.
#[derive(Debug)]
pub(super) struct Heartbeat(Arc<Beats>);

fn ns(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

impl Heartbeat {
    /// Starts the heartbeat thread.
    pub fn start() -> std::io::Result<Self> {
        let beats = Arc::new(Beats {
            origin: Instant::now(),
            last_ns: AtomicU64::new(0),
            pending_ns: AtomicU64::new(0),
        });
        let weak: Weak<Beats> = Arc::downgrade(&beats);
        std::thread::Builder::new().name("heartbeat".into()).spawn(move || {
            let mut planned = Instant::now() + BEAT;
            while let Some(b) = weak.upgrade() {
                let now = Instant::now();
                let over = now.saturating_duration_since(planned);
                if over > STOOD_STILL {
                    b.pending_ns.fetch_add(ns(over), Relaxed);
                }
                b.last_ns.store(ns(now - b.origin), Relaxed);
                drop(b);
                planned = now + BEAT;
                std::thread::sleep(BEAT);
            }
        })?;
        Ok(Heartbeat(beats))
    }

    /// How long the process stood still since the last call, if it did.
    pub fn stood_still(&self) -> Option<Duration> {
        let b = &self.0;
        let since_beat = ns(b.origin.elapsed()).saturating_sub(b.last_ns.load(Relaxed));
        let pending = b.pending_ns.swap(0, Relaxed);
        if since_beat > ns(STOOD_STILL + BEAT) {
            // Stopped, and the heartbeat has not beaten since: it will report this stop again,
            // which the caller sees as nothing new.
            return Some(Duration::from_nanos(since_beat));
        }
        (pending > 0).then(|| Duration::from_nanos(pending))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_running_process_never_stood_still() {
        let h = Heartbeat::start().unwrap();
        std::thread::sleep(Duration::from_millis(350));
        assert_eq!(h.stood_still(), None);
    }
}
