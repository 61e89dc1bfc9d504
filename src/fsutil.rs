//! Whole-or-nothing file output: write to a temporary name beside the target, then rename.

use std::io;
use std::path::{Path, PathBuf};

/// A name part unique to this process and call: `tmp-<pid>-<counter>`.
pub fn unique_suffix() -> String {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
    format!("tmp-{}-{n}", std::process::id())
}

/// A temporary sibling of `path` (same directory, so the rename is atomic).
fn temp_sibling(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".to_owned());
    path.with_file_name(format!(".{name}.{}", unique_suffix()))
}

/// Writes `bytes` to `path` so that readers see either the old file or the whole new one.
pub fn write_file_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)?;
    }
    let tmp = temp_sibling(path);
    let result = std::fs::write(&tmp, bytes).and_then(|()| std::fs::rename(&tmp, path));
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// Fills a fresh directory through `fill`, then moves it to `path` (replacing an old one),
/// so that a failure part-way leaves no half-written directory behind.
pub fn write_dir_atomic<E: From<io::Error>>(
    path: &Path,
    fill: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)?;
    }
    let tmp = temp_sibling(path);
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp)?;
    }
    std::fs::create_dir_all(&tmp)?;
    let filled = fill(&tmp);
    if let Err(e) = filled {
        let _ = std::fs::remove_dir_all(&tmp);
        return Err(e);
    }
    if path.exists() {
        std::fs::remove_dir_all(path)?;
    }
    std::fs::rename(&tmp, path)?;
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
}
