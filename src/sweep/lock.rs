//! Advisory locks of a plan folder: `DIR/.lock`, held by `sweep local` for its whole run,
//! and `DIR/locks/<unit>.lock`, held by whoever runs that unit (`sweep run`, a Slurm array
//! task, a worker of `sweep local`). A lock is an `flock` on its file (Linux; elsewhere no
//! lock is taken), released when its [`Lock`] is dropped or its process dies; its holder
//! writes its pid and command into the file, for the message of whoever is refused.

use std::fs::File;
use std::path::{Path, PathBuf};

use super::SweepError;

/// Whether this system takes the locks (elsewhere every taker gets them, so nothing may be
/// removed on the strength of holding one).
pub const LOCKS_WORK: bool = cfg!(target_os = "linux");

/// How long a refused taker retries: a probe (`sweep status`) holds a lock only a moment.
const RETRIES: usize = 10;
const RETRY_PAUSE: std::time::Duration = std::time::Duration::from_millis(20);

/// A held lock, released on drop.
#[derive(Debug)]
pub struct Lock {
    _file: File,
}

/// What probing a lock found.
#[derive(Debug)]
pub enum Probe {
    /// Nobody held it: it is ours until dropped.
    Free(Lock),
    /// Another process holds it.
    Held,
    /// This system takes no locks, or the lock file cannot be opened: nobody can tell.
    Unknown,
}

/// The plan folder's lock file.
pub fn plan_lock_path(dir: &Path) -> PathBuf {
    dir.join(".lock")
}

/// Unit `id`'s lock file.
pub fn unit_lock_path(dir: &Path, id: &str) -> PathBuf {
    dir.join("locks").join(format!("{id}.lock"))
}

impl Lock {
    /// Takes the plan folder's lock for this process, or says who holds it.
    pub fn plan(dir: &Path) -> Result<Lock, SweepError> {
        Self::take(&plan_lock_path(dir), || {
            format!("the plan {}", dir.display())
        })
    }

    /// Takes unit `id`'s lock for this process, or says who holds it.
    pub fn unit(dir: &Path, id: &str) -> Result<Lock, SweepError> {
        Self::take(&unit_lock_path(dir, id), || {
            format!("unit {id} of the plan {}", dir.display())
        })
    }

    /// Takes the lock at `path` and writes this process's pid and command into it; a
    /// holder is retried for a moment, then named in the error.
    fn take(path: &Path, what: impl Fn() -> String) -> Result<Lock, SweepError> {
        let file = open(path).map_err(|e| SweepError::io(path, e))?;
        for attempt in 0..RETRIES {
            if try_flock(&file).map_err(|e| SweepError::io(path, e))? {
                record_holder(&file).map_err(|e| SweepError::io(path, e))?;
                return Ok(Lock { _file: file });
            }
            if attempt + 1 < RETRIES {
                std::thread::sleep(RETRY_PAUSE);
            }
        }
        Err(SweepError::Locked {
            what: what(),
            holder: read_holder(path),
        })
    }

    /// Takes the lock at `path` for a moment's work (writing nothing into it), if nobody
    /// holds it.
    pub fn probe(path: &Path) -> Probe {
        if !LOCKS_WORK {
            return Probe::Unknown;
        }
        let Ok(file) = open(path) else {
            return Probe::Unknown;
        };
        match try_flock(&file) {
            Ok(true) => Probe::Free(Lock { _file: file }),
            Ok(false) => Probe::Held,
            Err(_) => Probe::Unknown,
        }
    }
}

/// Opens (creating) the lock file without truncating it: its holder's record stays until
/// the lock is ours.
fn open(path: &Path) -> std::io::Result<File> {
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(path)
}

/// Replaces the file's content with `<pid> <command>`.
fn record_holder(mut file: &File) -> std::io::Result<()> {
    use std::io::{Seek as _, Write as _};
    file.set_len(0)?;
    file.seek(std::io::SeekFrom::Start(0))?;
    writeln!(file, "{} {}", std::process::id(), this_command())
}

/// The holder named in a lock file: `process <pid> (<command>)`.
fn read_holder(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    match text.trim().split_once(' ') {
        Some((pid, cmd)) if pid.chars().all(|c| c.is_ascii_digit()) => {
            format!("process {pid} ({cmd})")
        }
        _ => "another process".to_owned(),
    }
}

/// This process's command line, on one line: the program's file name and its arguments.
fn this_command() -> String {
    let mut args = std::env::args();
    let program = args
        .next()
        .map(|p| {
            Path::new(&p)
                .file_name()
                .map_or(p.clone(), |n| n.to_string_lossy().into_owned())
        })
        .unwrap_or_default();
    std::iter::once(program)
        .chain(args)
        .collect::<Vec<_>>()
        .join(" ")
        .replace(|c: char| c.is_control(), " ")
}

/// Takes an exclusive `flock` on `file` without waiting: whether it was free.
#[cfg(target_os = "linux")]
fn try_flock(file: &File) -> std::io::Result<bool> {
    use std::os::fd::AsRawFd as _;
    // SAFETY: the descriptor belongs to `file`, open for the whole call.
    let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    if rc == 0 {
        return Ok(true);
    }
    let e = std::io::Error::last_os_error();
    if e.raw_os_error() == Some(libc::EWOULDBLOCK) {
        Ok(false)
    } else {
        Err(e)
    }
}

/// No locks here: every taker gets it.
#[cfg(not(target_os = "linux"))]
fn try_flock(_: &File) -> std::io::Result<bool> {
    Ok(true)
}
