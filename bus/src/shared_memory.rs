//! Whether this process can use Zenoh's shared memory safely.
//!
//! Zenoh locks every shared-memory segment it creates or maps into RAM (`mlock`): its own pool
//! (16 MB a sending session), each sender's pool it reads from, and its metadata. A process
//! that may lock only a little (`ulimit -l`: 8 MB for most users, 64 KB on older systems) fails
//! to make its pool — then it sends over the socket, which is harmless — or, worse, fails to
//! map a peer's pool, and Zenoh drops that message with a debug line: in lockstep, a frame lost
//! for good. So the sessions we configure use shared memory only where the locks cannot fail.

/// Locked memory a process needs: its own pool, three peers' (the simulator's, an attacker's,
/// a spare), and metadata.
pub(super) const NEEDED_BYTES: u64 = 64 << 20;

/// Why shared memory cannot be used here, or `None` when it can: the process has
/// `CAP_IPC_LOCK` (root, usually) or may lock [`NEEDED_BYTES`].
pub(super) fn refusal() -> Option<String> {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    if can_lock_any(&status) {
        return None;
    }
    let limit = nix::sys::resource::getrlimit(nix::sys::resource::Resource::RLIMIT_MEMLOCK)
        .map(|(soft, _hard)| soft)
        .unwrap_or(0);
    refusal_for(limit)
}

/// Whether `/proc/self/status` gives the process `CAP_IPC_LOCK` (bit 14 of `CapEff`).
fn can_lock_any(status: &str) -> bool {
    const CAP_IPC_LOCK: u32 = 14;
    status
        .lines()
        .find_map(|l| l.strip_prefix("CapEff:"))
        .and_then(|hex| u64::from_str_radix(hex.trim(), 16).ok())
        .is_some_and(|caps| caps & (1 << CAP_IPC_LOCK) != 0)
}

/// The refusal for a soft `RLIMIT_MEMLOCK` of `limit` bytes (`RLIM_INFINITY` is `u64::MAX`).
fn refusal_for(limit: u64) -> Option<String> {
    (limit < NEEDED_BYTES).then(|| {
        format!(
            "shared memory off: this process may lock {} KB of memory (ulimit -l) and Zenoh's \
             pools need {} MB locked, so camera frames go through the socket (raise the \
             memlock limit to use shared memory, or set [network] shared_memory = false to \
             silence this)",
            limit / 1024,
            NEEDED_BYTES >> 20
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lock_capability_is_read_from_cap_eff() {
        let root = "Name:\tx\nCapInh:\t0000000000000000\nCapEff:\t000001ffffffffff\n";
        assert!(can_lock_any(root));
        let user = "CapPrm:\t0000000000004000\nCapEff:\t0000000000000000\n";
        assert!(!can_lock_any(user));
        assert!(can_lock_any("CapEff:\t0000000000004000"));
        assert!(!can_lock_any("CapEff: nonsense"));
        assert!(!can_lock_any(""));
    }

    #[test]
    fn a_small_memlock_limit_turns_shared_memory_off_with_the_reason() {
        let why = refusal_for(8 << 20).expect("8 MB is too little");
        assert!(why.contains("8192 KB") && why.contains("64 MB"), "{why}");
        assert!(refusal_for(64 << 20).is_none());
        assert!(refusal_for(u64::MAX).is_none(), "unlimited");
    }
}
