//! File helpers the services share.

/// Takes an exclusive advisory lock on `file` without waiting (flock(2)); it lasts until the
/// file is closed, also when the process is killed. `Err` (`WouldBlock`) when another process
/// holds it. (std's `File::try_lock` needs Rust 1.89, above this workspace's MSRV.)
pub fn try_lock_exclusive(file: &std::fs::File) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use std::os::fd::AsRawFd;
        // SAFETY: flock on a descriptor that `file` keeps open for the call; no memory is passed.
        let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
        if rc != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    #[cfg(not(unix))]
    let _ = file;
    Ok(())
}
