//! Whole-or-nothing file output: write under a unique temporary name beside the target,
//! sync it, then rename (files) or swap (directories) it into place, so that a crash at any
//! moment leaves either the old or the new version whole.

use std::io;
use std::path::{Path, PathBuf};

/// A project file by its path relative to the project root: in the working directory when
/// it is there, else the one shipped beside the program's sources. Absolute paths and
/// paths that exist are returned as they are.
pub fn shipped(rel: &Path) -> PathBuf {
    if rel.is_absolute() || rel.exists() {
        rel.to_path_buf()
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)
    }
}

/// A name part unique to this process, call and moment: `tmp-<pid>-<counter>-<random>`, so
/// that two processes (or a process and a leftover of an earlier one with the same pid)
/// never share a temporary name.
pub fn unique_suffix() -> String {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    let r: u64 = rand::random();
    format!("tmp-{}-{n}-{r:016x}", std::process::id())
}

/// A temporary sibling of `path` (same directory, so the rename is atomic).
fn temp_sibling(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".to_owned());
    path.with_file_name(format!(".{name}.{}", unique_suffix()))
}

fn parent_of(path: &Path) -> Option<&Path> {
    path.parent().filter(|p| !p.as_os_str().is_empty())
}

/// Flushes a directory's entries (a rename into it) to disk.
fn sync_dir(dir: &Path) -> io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

/// Flushes every file under `dir`, and the directories themselves, to disk.
fn sync_tree(dir: &Path) -> io::Result<()> {
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let path = entry.path();
        if entry.file_type()?.is_dir() {
            sync_tree(&path)?;
        } else {
            std::fs::File::open(&path)?.sync_all()?;
        }
    }
    sync_dir(dir)
}

/// Writes `bytes` to `path` so that readers see either the old file or the whole new one.
pub fn write_file_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    if let Some(parent) = parent_of(path) {
        std::fs::create_dir_all(parent)?;
    }
    let tmp = temp_sibling(path);
    let result = (|| {
        use std::io::Write as _;
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Exchanges two paths in one step (Linux `renameat2(RENAME_EXCHANGE)`); `Ok(false)` where
/// the system or file system cannot.
#[cfg(target_os = "linux")]
fn exchange(a: &Path, b: &Path) -> io::Result<bool> {
    use std::os::unix::ffi::OsStrExt as _;
    let c = |p: &Path| std::ffi::CString::new(p.as_os_str().as_bytes()).map_err(io::Error::other);
    let (ca, cb) = (c(a)?, c(b)?);
    // SAFETY: both pointers are valid NUL-terminated strings that outlive the call.
    let rc = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            ca.as_ptr(),
            libc::AT_FDCWD,
            cb.as_ptr(),
            libc::RENAME_EXCHANGE,
        )
    };
    if rc == 0 {
        return Ok(true);
    }
    let e = io::Error::last_os_error();
    match e.raw_os_error() {
        Some(libc::EINVAL | libc::ENOSYS | libc::ENOTSUP) => Ok(false),
        _ => Err(e),
    }
}

#[cfg(not(target_os = "linux"))]
fn exchange(_: &Path, _: &Path) -> io::Result<bool> {
    Ok(false)
}

/// Puts the filled directory `tmp` at `path`. An old directory there is swapped out in one
/// step where the system can (then removed); elsewhere it is first renamed aside, so that
/// it stays whole under that name until the new one is in place.
fn swap_in(tmp: &Path, path: &Path) -> io::Result<()> {
    if !path.exists() {
        return std::fs::rename(tmp, path);
    }
    if exchange(tmp, path)? {
        return std::fs::remove_dir_all(tmp);
    }
    let old = temp_sibling(path);
    std::fs::rename(path, &old)?;
    std::fs::rename(tmp, path)?;
    std::fs::remove_dir_all(&old)
}

/// Fills a fresh, uniquely named directory through `fill`, syncs it, then swaps it in at
/// `path` (replacing an old one), so that a failure or a crash at any moment leaves either
/// the old directory or the new one whole at `path`.
pub fn write_dir_atomic<E: From<io::Error>>(
    path: &Path,
    fill: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    if let Some(parent) = parent_of(path) {
        std::fs::create_dir_all(parent)?;
    }
    let tmp = temp_sibling(path);
    std::fs::create_dir(&tmp)?;
    let filled = fill(&tmp)
        .and_then(|()| sync_tree(&tmp).map_err(E::from))
        .and_then(|()| swap_in(&tmp, path).map_err(E::from));
    if filled.is_err() {
        let _ = std::fs::remove_dir_all(&tmp);
        return filled;
    }
    if let Some(parent) = parent_of(path) {
        sync_dir(parent)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_directory_fill_leaves_nothing() {
        let base = std::env::temp_dir().join(format!("stackplay-fsutil-{}", std::process::id()));
        let target = base.join("ds");
        let r: Result<(), io::Error> = write_dir_atomic(&target, |tmp| {
            std::fs::write(tmp.join("a.csv"), b"1")?;
            Err(io::Error::other("boom"))
        });
        assert!(r.is_err());
        assert!(!target.exists());
        assert_eq!(std::fs::read_dir(&base).map(|d| d.count()).unwrap_or(0), 0);
        write_file_atomic(&base.join("f.txt"), b"whole").expect("write");
        assert_eq!(std::fs::read(base.join("f.txt")).expect("read"), b"whole");
        let _ = std::fs::remove_dir_all(&base);
    }

    #[test]
    fn a_new_directory_replaces_the_old_and_no_temporary_is_left() {
        let base = std::env::temp_dir().join(format!("stackplay-fsswap-{}", std::process::id()));
        let target = base.join("ds");
        for content in [&b"old"[..], b"new"] {
            write_dir_atomic(&target, |tmp| std::fs::write(tmp.join("x"), content)).expect("write");
            assert_eq!(std::fs::read(target.join("x")).expect("read"), content);
        }
        let names: Vec<_> = std::fs::read_dir(&base).expect("base").flatten().collect();
        assert_eq!(names.len(), 1, "{names:?}");
        assert_ne!(unique_suffix(), unique_suffix());
        let _ = std::fs::remove_dir_all(&base);
    }
}
