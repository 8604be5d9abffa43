//! Real-time setup: SCHED_FIFO for the loop thread and mlockall for the process.
//!
//! Both are optional: when the system does not permit them (no RLIMIT_RTPRIO, the unit's
//! RestrictRealtime=yes or seccomp filter, a small RLIMIT_MEMLOCK) the daemon logs a warning
//! saying so and runs with normal scheduling, as a developer's machine must.

use std::io;

/// A real-time setting that could not be applied.
#[derive(Debug, thiserror::Error)]
pub enum RtError {
    /// The kernel, a resource limit or a seccomp filter refused it.
    #[error("{what} not permitted ({error}); {hint}")]
    NotPermitted {
        /// What was tried.
        what: &'static str,
        /// The refusal.
        error: io::Error,
        /// How to permit it.
        hint: &'static str,
    },
    /// Any other failure (e.g. an invalid priority).
    #[error("{what} failed: {error}")]
    Failed {
        /// What was tried.
        what: &'static str,
        /// Why.
        error: io::Error,
    },
    /// mlockall was not attempted: with MCL_FUTURE, a memory-lock limit makes every later
    /// allocation past the limit fail, which aborts the daemon long after start-up.
    #[error(
        "mlockall skipped: RLIMIT_MEMLOCK is {limit_bytes} bytes and CAP_IPC_LOCK is absent, so \
         later allocations would fail past the limit; set LimitMEMLOCK=infinity"
    )]
    MemlockLimit {
        /// The soft limit.
        limit_bytes: u64,
    },
}

fn os_error(what: &'static str, hint: &'static str) -> RtError {
    let error = io::Error::last_os_error();
    match error.raw_os_error() {
        Some(libc::EPERM) | Some(libc::EACCES) => RtError::NotPermitted { what, error, hint },
        _ => RtError::Failed { what, error },
    }
}

/// Puts the calling thread under SCHED_FIFO at `priority` (1..=99).
pub fn set_fifo_priority(priority: u8) -> Result<(), RtError> {
    let param = libc::sched_param {
        sched_priority: priority.into(),
    };
    // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc != 0 {
        return Err(os_error(
            "SCHED_FIFO",
            "allow it with LimitRTPRIO=, RestrictRealtime=no and sched_setscheduler in \
             SystemCallFilter (see systemd/README.md)",
        ));
    }
    Ok(())
}

/// [`set_fifo_priority`], logging a warning instead of failing.
pub fn set_fifo_priority_or_warn(priority: u8) {
    match set_fifo_priority(priority) {
        Ok(()) => tracing::info!(priority, "loop thread runs SCHED_FIFO"),
        Err(e) => tracing::warn!("{e}; the loop runs with normal scheduling"),
    }
}

/// Whether mlockall(MCL_FUTURE) is safe: no memory-lock limit, or the capability to exceed it.
pub fn memlock_is_safe(limit_bytes: Option<u64>, has_cap_ipc_lock: bool) -> bool {
    limit_bytes.is_none() || has_cap_ipc_lock
}

/// CAP_IPC_LOCK in a `/proc/self/status` text's effective set.
pub fn cap_ipc_lock_in(status: &str) -> bool {
    const CAP_IPC_LOCK: u32 = 14;
    status
        .lines()
        .find_map(|l| l.strip_prefix("CapEff:"))
        .and_then(|hex| u64::from_str_radix(hex.trim(), 16).ok())
        .is_some_and(|caps| caps & (1 << CAP_IPC_LOCK) != 0)
}

/// The soft RLIMIT_MEMLOCK, bytes; `None` for unlimited.
fn memlock_limit() -> Option<u64> {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `lim` is a valid, writable rlimit.
    let rc = unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut lim) };
    if rc != 0 || lim.rlim_cur == libc::RLIM_INFINITY {
        // Unreadable: let mlockall itself decide (it fails cleanly if the limit is too small
        // for what is mapped now).
        return None;
    }
    Some(lim.rlim_cur)
}

/// Stack of each thread the daemon starts (loop, receive, watchdog, ticker), bytes. With
/// mlockall every page of a thread's stack is resident from the start, so std's default of
/// 2 MiB a thread cost 2 MiB of RSS each; what these threads put on their stacks (a tick, a
/// receive, a log call) is a few KiB, and the debug builds of the test suites, whose frames
/// are several times larger, run inside this size too.
pub const THREAD_STACK_BYTES: usize = 256 * 1024;

/// Makes [`THREAD_STACK_BYTES`] the stack of the threads started without an explicit size
/// (tracing-appender's log writer), unless `RUST_MIN_STACK` is already set. Call it first in
/// `main`, while the process has one thread: std reads the variable at the first spawn.
pub fn small_default_thread_stacks() {
    if std::env::var_os("RUST_MIN_STACK").is_none() {
        std::env::set_var("RUST_MIN_STACK", THREAD_STACK_BYTES.to_string());
    }
}

/// Makes every thread allocate from the main heap. glibc gives each thread that allocates an
/// arena of its own, whose first 132 KiB are mapped at once and, with memory locked, resident:
/// measured in the VM, three of them were 396 KiB of imcd's 10.2 MiB. The daemon's threads
/// allocate while starting and for the odd log line, never on the tick, so they do not contend.
/// Call it first in `main`, before any thread starts; [`lock_memory`] calls it too.
pub fn one_malloc_arena() {
    #[cfg(target_env = "gnu")]
    // SAFETY: mallopt takes two integers; M_ARENA_MAX only bounds arenas made from now on.
    unsafe {
        libc::mallopt(libc::M_ARENA_MAX, 1);
    }
}

/// Locks all current and future memory of the process, so no tick waits on a page fault.
pub fn lock_memory() -> Result<(), RtError> {
    let limit = memlock_limit();
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    if !memlock_is_safe(limit, cap_ipc_lock_in(&status)) {
        return Err(RtError::MemlockLimit {
            limit_bytes: limit.unwrap_or(0),
        });
    }
    one_malloc_arena();
    // SAFETY: mlockall takes flags only.
    let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if rc != 0 {
        return Err(os_error(
            "mlockall",
            "set LimitMEMLOCK=infinity in the unit",
        ));
    }
    Ok(())
}

/// [`lock_memory`], logging a warning instead of failing.
pub fn lock_memory_or_warn() {
    match lock_memory() {
        Ok(()) => tracing::info!("memory locked (mlockall)"),
        Err(e) => tracing::warn!("{e}; memory is not locked"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifo_is_applied_or_refused_for_permission_and_bad_priorities_are_rejected() {
        std::thread::spawn(|| {
            match set_fifo_priority(10) {
                Ok(()) => {
                    // SAFETY: querying the calling thread's policy.
                    assert_eq!(unsafe { libc::sched_getscheduler(0) }, libc::SCHED_FIFO);
                }
                Err(e) => assert!(matches!(e, RtError::NotPermitted { .. }), "{e}"),
            }
            // The kernel checks the range before permissions: 100 is out of SCHED_FIFO's 1..=99.
            assert!(matches!(
                set_fifo_priority(100),
                Err(RtError::Failed { .. })
            ));
        })
        .join()
        .unwrap();
    }

    #[test]
    fn mlockall_is_only_tried_when_a_limit_cannot_bite() {
        assert!(memlock_is_safe(None, false));
        assert!(memlock_is_safe(Some(8 << 20), true));
        assert!(!memlock_is_safe(Some(8 << 20), false));
        let root = "Name:\timcd\nCapInh:\t0000000000000000\nCapEff:\t000001ffffffffff\n";
        let user = "Name:\timcd\nCapEff:\t0000000000000000\n";
        let only_ipc_lock = "CapEff:\t0000000000004000\n";
        assert!(cap_ipc_lock_in(root));
        assert!(!cap_ipc_lock_in(user));
        assert!(cap_ipc_lock_in(only_ipc_lock));
        assert!(!cap_ipc_lock_in("garbage"));
    }
}
