//! Outputs appear only whole, and only one writer makes each.
//!
//! Every file a command produces is written under a temporary name beside its final path and
//! renamed into place ([`publish`]) only after its last write and close succeeded, so a reader
//! of the final path sees either the previous complete file or the new complete one, never half
//! of either. Before anything is created or truncated, the writer takes an [`OutputLock`] on the
//! final path: an exclusive `flock` on `<path>.lock`, which the kernel releases when the process
//! dies however it dies, so a second writer is refused at once without touching anything, and a
//! killed writer never leaves a stale lock behind.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::unix::fs::MetadataExt;
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};

/// `path` with `suffix` appended to its file name (`a.h5` + `.lock` → `a.h5.lock`).
pub fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(suffix);
    PathBuf::from(s)
}

/// The lock file of an output: `<output>.lock`.
pub fn lock_path(output: &Path) -> PathBuf {
    with_suffix(output, ".lock")
}

/// The in-progress file of a run's output: `<output>.part`, renamed to `<output>` when complete.
pub fn part_path(output: &Path) -> PathBuf {
    with_suffix(output, ".part")
}

/// Why an output could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another live process holds the lock.
    #[error(
        "{output}: being written by another grainbox process{} (lock {lock} held); nothing was touched: wait for it to finish or write elsewhere",
        pid.map(|p| format!(" (pid {p})")).unwrap_or_default()
    )]
    Held {
        /// The output path.
        output: String,
        /// The lock file.
        lock: String,
        /// The holder's process id, as it wrote it into the lock file.
        pid: Option<u32>,
    },
    /// The lock file could not be created or locked.
    #[error("{output}: cannot create the lock file {lock}: {source}")]
    Io {
        /// The output path.
        output: String,
        /// The lock file.
        lock: String,
        /// The OS error.
        source: std::io::Error,
    },
}

/// An exclusive lock on one output path, held until dropped (or the process dies).
#[derive(Debug)]
pub struct OutputLock {
    file: File,
    lock: PathBuf,
}

impl OutputLock {
    /// Take the lock on `output` without waiting: `Err(Held)` at once if a live process has it.
    /// The output's directory must exist.
    pub fn acquire(output: &Path) -> Result<OutputLock, LockError> {
        let lock = lock_path(output);
        let io = |source: std::io::Error| LockError::Io {
            output: output.display().to_string(),
            lock: lock.display().to_string(),
            source,
        };
        loop {
            // Opened without truncation: the holder's pid must survive our failed attempt.
            let mut file = OpenOptions::new()
                .read(true)
                .write(true)
                .create(true)
                .truncate(false)
                .open(&lock)
                .map_err(io)?;
            // SAFETY: flock on a descriptor this function owns; no memory is involved.
            if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
                let e = std::io::Error::last_os_error();
                if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
                    let mut text = String::new();
                    let _ = file.read_to_string(&mut text);
                    return Err(LockError::Held {
                        output: output.display().to_string(),
                        lock: lock.display().to_string(),
                        pid: text.trim().parse().ok(),
                    });
                }
                return Err(io(e));
            }
            // A holder removes its lock file before releasing it; if we locked a file that was
            // removed meanwhile, a third process may lock the new one: try again on that.
            let same = match (file.metadata(), std::fs::metadata(&lock)) {
                (Ok(a), Ok(b)) => a.ino() == b.ino() && a.dev() == b.dev(),
                _ => false,
            };
            if !same {
                continue;
            }
            file.set_len(0).map_err(io)?;
            file.rewind().map_err(io)?;
            writeln!(file, "{}", std::process::id()).map_err(io)?;
            return Ok(OutputLock { file, lock });
        }
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        // Removed while still locked (see `acquire`), then closed, which releases the lock.
        let _ = std::fs::remove_file(&self.lock);
        let _ = self.file.flush();
    }
}

/// Make `tmp` durable and rename it to `dest` (atomically replacing a file there), then make the
/// rename durable: after this returns `Ok`, a crash leaves `dest` whole.
pub fn publish(tmp: &Path, dest: &Path) -> Result<(), String> {
    File::open(tmp)
        .and_then(|f| f.sync_all())
        .map_err(|e| format!("{}: cannot sync to disk: {e}", tmp.display()))?;
    std::fs::rename(tmp, dest)
        .map_err(|e| format!("cannot rename {} to {}: {e}", tmp.display(), dest.display()))?;
    sync_dir(dest);
    Ok(())
}

/// Sync the directory holding `path`, so that a rename or create in it survives a crash; not
/// every file system can sync a directory, so a failure here is not an error.
pub fn sync_dir(path: &Path) {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
}

/// Create the missing directories of `path`'s parent; `Ok(true)` when some were created.
pub fn ensure_parent(path: &Path) -> Result<bool, String> {
    match path.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) if !dir.is_dir() => {
            std::fs::create_dir_all(dir)
                .map_err(|e| format!("cannot create directory {}: {e}", dir.display()))?;
            Ok(true)
        }
        _ => Ok(false),
    }
}

/// Write `bytes` to `dest` whole: a temporary `<dest>.part`, synced, then renamed.
pub fn write_whole(dest: &Path, bytes: &[u8]) -> Result<(), String> {
    let tmp = part_path(dest);
    let r = std::fs::write(&tmp, bytes)
        .map_err(|e| format!("{}: cannot write: {e}", tmp.display()))
        .and_then(|_| publish(&tmp, dest));
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_is_refused_with_the_holders_pid_and_freed_on_drop() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("a.h5");
        let first = OutputLock::acquire(&out).unwrap();
        // flock locks belong to the open file description, so a second open in this process
        // conflicts just as another process's would.
        match OutputLock::acquire(&out) {
            Err(LockError::Held { pid, .. }) => assert_eq!(pid, Some(std::process::id())),
            other => panic!("expected Held, got {other:?}"),
        }
        assert!(!out.exists(), "a refused lock touches nothing");
        drop(first);
        assert!(
            !lock_path(&out).exists(),
            "the lock file goes with the lock"
        );
        let again = OutputLock::acquire(&out).unwrap();
        drop(again);
    }

    #[test]
    fn publish_replaces_the_destination_whole() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("t.csv");
        write_whole(&out, b"old").unwrap();
        write_whole(&out, b"new").unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), b"new");
        assert!(!part_path(&out).exists());
    }
}
