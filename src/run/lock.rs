//! The run directory's lock: one codesign run at a time in a directory.

use std::path::Path;

/// Why a run directory could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process holds the run directory.
    #[error(
        "run directory {dir} is in use by another running codesign{holder}; wait for it or use another --out"
    )]
    InUse { dir: String, holder: String },
    /// The lock file cannot be used (a failure of the machine, not the user's input).
    #[error("run directory {dir}: {problem}")]
    Io { dir: String, problem: String },
}

impl LockError {
    /// Whether the error is the user's to fix (another run holds the directory).
    pub fn is_input(&self) -> bool {
        matches!(self, LockError::InUse { .. })
    }
}

/// An exclusive hold on a run directory for as long as it lives: an advisory lock on `DIR/.lock`, which the
/// operating system releases when the process ends in any way (`kill -9` included), so a killed run never leaves
/// a stale lock. The file holds the holder's process id, for the message another process gives.
pub struct DirLock {
    _file: std::fs::File,
}

impl DirLock {
    /// Takes the lock on `dir` (which must exist), or says which process holds it.
    pub fn take(dir: &Path) -> Result<DirLock, LockError> {
        use std::io::{Read, Seek, Write};
        let path = dir.join(".lock");
        let d = dir.display().to_string();
        let io = |e: std::io::Error| LockError::Io {
            dir: d.clone(),
            problem: format!("cannot use {}: {e}", path.display()),
        };
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut pid = String::new();
                let _ = file.read_to_string(&mut pid);
                let pid = pid.trim();
                return Err(LockError::InUse {
                    dir: d,
                    holder: if pid.is_empty() {
                        String::new()
                    } else {
                        format!(" (process {pid})")
                    },
                });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(io(e)),
        }
        file.set_len(0).map_err(io)?;
        file.rewind().map_err(io)?;
        write!(file, "{}", std::process::id()).map_err(io)?;
        file.flush().map_err(io)?;
        Ok(DirLock { _file: file })
    }
}
