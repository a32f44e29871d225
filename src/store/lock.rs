//! The sweep lock: one lierl at a time per results directory (`flock` on `lierl.lock`, with who holds it).

use std::fs;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::*;

/// An exclusive lock on a results directory, held while `lierl run` runs there (released when
/// dropped or when the process dies, as flock(2) locks are).
pub struct SweepLock {
    _file: fs::File,
}

/// Who holds a sweep's lock, as written into the lock file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LockHolder {
    pub pid: u32,
    pub host: String,
    pub since: String,
}

/// Take the results directory's lock, or say who holds it.
pub fn lock(results: &Path) -> Result<SweepLock, StoreError> {
    use std::io::{Seek, Write};
    use std::os::fd::AsRawFd;
    fs::create_dir_all(results).map_err(|error| StoreError::ResultsDir { path: results.to_owned(), error })?;
    let path = results.join(LOCK_FILE);
    let mut file = fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(&path)
        .map_err(|e| {
            StoreError::Unrunnable(format!(
                "cannot write the lock file {}: {e} (lierl writes every job's files under the results directory: make it writable, or give another --results)",
                path.display()
            ))
        })?;
    // SAFETY: flock on a file descriptor we own.
    if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
        let holder: Option<LockHolder> = fs::read_to_string(&path).ok().and_then(|t| serde_json::from_str(&t).ok());
        return Err(StoreError::Locked(match holder {
            Some(h) => format!(
                "another `lierl run` (pid {} on {}, since {}) is running this sweep in {}; wait for it, or stop it and run again",
                h.pid, h.host, h.since, results.display()
            ),
            None => format!("another `lierl run` is running this sweep in {}", results.display()),
        }));
    }
    let holder = LockHolder { pid: std::process::id(), host: hostname(), since: now() };
    let _ = file.set_len(0);
    let _ = file.seek(std::io::SeekFrom::Start(0));
    let _ = file.write_all((serde_json::to_string(&holder).expect("serialises") + "\n").as_bytes());
    Ok(SweepLock { _file: file })
}

/// Whether some process holds the results directory's lock (a sweep is running there).
pub fn is_locked(results: &Path) -> Option<LockHolder> {
    use std::os::fd::AsRawFd;
    let path = results.join(LOCK_FILE);
    let file = fs::File::open(&path).ok()?;
    // SAFETY: flock on a file descriptor we own; a shared probe released at once.
    let free = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_SH | libc::LOCK_NB) } == 0;
    if free {
        unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_UN) };
        return None;
    }
    serde_json::from_str(&fs::read_to_string(&path).ok()?).ok()
}

