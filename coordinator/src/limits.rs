//! The process's own resource limits. A coordinator serves every worker of a campaign
//! and the dashboard's browsers over one descriptor each; the soft limit on open files
//! that login shells give (often 1024, sometimes 256) is far below the hard limit the
//! system allows, and at it new connections fail — including `coordctl status` (issue
//! 28, finding 3). So the binaries that serve raise the soft limit to the hard one.

/// Raises the soft limit on open files to the hard limit; returns (before, after).
pub fn raise_open_files() -> std::io::Result<(libc::rlim_t, libc::rlim_t)> {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit and setrlimit write and read the one struct passed, which lives
    // on this stack frame for both calls.
    unsafe {
        if libc::getrlimit(libc::RLIMIT_NOFILE, &mut r) != 0 {
            return Err(std::io::Error::last_os_error());
        }
        let before = r.rlim_cur;
        if r.rlim_cur < r.rlim_max {
            r.rlim_cur = r.rlim_max;
            if libc::setrlimit(libc::RLIMIT_NOFILE, &r) != 0 {
                return Err(std::io::Error::last_os_error());
            }
        }
        Ok((before, r.rlim_cur))
    }
}

/// The soft open-files limit now in force (after [`raise_open_files`]); 1024, the usual
/// default, when it cannot be read.
pub fn open_files() -> u64 {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit writes the one struct passed, which lives on this frame.
    if unsafe { libc::getrlimit(libc::RLIMIT_NOFILE, &mut r) } != 0 {
        return 1024;
    }
    r.rlim_cur
}
