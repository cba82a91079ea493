//! Thread priority: work that must yield to the learner (simulation, background validation)
//! runs on threads with a higher niceness.

/// Adds `nice` to the calling thread's niceness, capped at 19 (Linux schedules threads, so this
/// leaves the process's other threads alone). A refusal is logged, not fatal: the thread only
/// runs at the priority it had.
pub fn lower_thread_priority(nice: i32) {
    #[cfg(target_os = "linux")]
    if nice > 0 {
        // SAFETY: plain syscalls on the calling thread's own id, no memory is passed.
        let rc = unsafe {
            let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
            let now = libc::getpriority(libc::PRIO_PROCESS, tid);
            libc::setpriority(libc::PRIO_PROCESS, tid, (now + nice).min(19))
        };
        if rc != 0 {
            tracing::warn!(nice, error = %std::io::Error::last_os_error(), "could not lower a thread's priority");
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = nice;
}
