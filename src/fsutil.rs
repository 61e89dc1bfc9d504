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

/// Why a name cannot be used as part of a file name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{what} {name:?} is not a plain name: {why}")]
pub struct NameError {
    /// What the name names ("prefix", "unit id", "object").
    pub what: String,
    /// The name as given.
    pub name: String,
    /// What is wrong with it.
    pub why: &'static str,
}

/// The longest name accepted as one path component (most file systems allow 255 bytes;
/// room is left for the suffixes stackplay adds).
pub const MAX_NAME_BYTES: usize = 200;

/// Checks that `name` is one plain path component, so that a file named after it stays in
/// the folder it is written into: not empty, not `.` or `..`, no `/`, backslash, NUL or other
/// control character, at most [`MAX_NAME_BYTES`] bytes.
pub fn plain_name(what: &str, name: &str) -> Result<(), NameError> {
    let why = if name.is_empty() {
        Some("it is empty")
    } else if name == "." || name == ".." {
        Some("it names a folder, not a file")
    } else if name.contains(['/', '\\']) {
        Some("it contains a path separator")
    } else if name.chars().any(char::is_control) {
        Some("it contains a control character")
    } else if name.len() > MAX_NAME_BYTES {
        Some("it is longer than 200 bytes")
    } else {
        None
    };
    match why {
        Some(why) => Err(NameError {
            what: what.to_owned(),
            name: name.to_owned(),
            why,
        }),
        None => Ok(()),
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

/// The mark stackplay leaves in every directory it writes: a directory that carries it
/// (or an empty one) may be replaced by a later run; any other is the user's and is never
/// replaced.
pub const OWNER_MARK: &str = ".stackplay";

/// The mark's text: who wrote the directory, and what that allows.
fn mark_text() -> String {
    format!(
        "written by stackplay {}; stackplay replaces this folder when a command is asked to write here again\n",
        env!("CARGO_PKG_VERSION")
    )
}

/// Why a path cannot take a command's output.
#[derive(Debug, thiserror::Error)]
pub enum OutError {
    /// A folder of someone else's files: stackplay's mark is not in it.
    #[error(
        "{0} is a folder stackplay did not write (it is not empty and has no {OWNER_MARK} mark): nothing was changed; choose another --out, or empty or remove the folder yourself"
    )]
    NotOurs(PathBuf),
    /// A file (or something else that is not a folder) where a folder is to be written.
    #[error("{0} exists and is not a folder: nothing was changed; choose another --out")]
    NotAFolder(PathBuf),
    /// An existing file that stackplay did not write, where a file is to be written.
    #[error(
        "{0} exists and is not a file stackplay wrote: nothing was changed; choose another --out or remove it yourself"
    )]
    FileNotOurs(PathBuf),
    /// The output would replace or land inside one of the command's inputs.
    #[error("{out} is {how} the input {input}: nothing was changed; choose another --out")]
    OverInput {
        /// The output path.
        out: PathBuf,
        /// "the same folder as", "inside" or "a folder holding".
        how: &'static str,
        /// The input it would hit.
        input: PathBuf,
    },
    /// The output's parent cannot be made or written.
    #[error("{path}: cannot write here ({why}); nothing was changed")]
    Unwritable {
        /// The output path.
        path: PathBuf,
        /// The reason.
        why: String,
    },
}

impl From<OutError> for io::Error {
    fn from(e: OutError) -> Self {
        let kind = match e {
            OutError::Unwritable { .. } => io::ErrorKind::PermissionDenied,
            _ => io::ErrorKind::AlreadyExists,
        };
        io::Error::new(kind, e)
    }
}

/// Whether the directory `dir` may be replaced by stackplay: it is empty or carries
/// [`OWNER_MARK`].
fn replaceable(dir: &Path) -> io::Result<bool> {
    if dir.join(OWNER_MARK).is_file() {
        return Ok(true);
    }
    Ok(std::fs::read_dir(dir)?.next().is_none())
}

/// Checks, before any work, that a directory may be written at `out`: absent (with a
/// parent that exists or can be made, and is writable), an empty directory, or one
/// stackplay wrote; and neither one of `inputs`, inside one, nor holding one. Nothing is
/// created or changed.
pub fn check_out_dir(out: &Path, inputs: &[&Path]) -> Result<(), OutError> {
    if !replaceable_dir_at(out)? {
        check_parent(out)?;
    }
    check_inputs(out, inputs)
}

/// Whether a directory stackplay may replace is at `out` (`false`: nothing is there); a
/// folder of someone else's files, or anything that is not a folder, is an error.
fn replaceable_dir_at(out: &Path) -> Result<bool, OutError> {
    match std::fs::symlink_metadata(out) {
        Ok(m) if m.is_dir() => match replaceable(out) {
            Ok(true) => Ok(true),
            Ok(false) => Err(OutError::NotOurs(out.to_path_buf())),
            Err(e) => Err(unwritable(out, e)),
        },
        Ok(_) => Err(OutError::NotAFolder(out.to_path_buf())),
        Err(e) if absent(&e) => Ok(false),
        Err(e) => Err(unwritable(out, e)),
    }
}

/// Checks, before any work, that a file may be written at `out`: absent (with a writable
/// parent, or one that can be made), or a file whose first bytes are `ours` (what stackplay
/// writes at the start of such a file), and not one of `inputs`.
pub fn check_out_file(out: &Path, ours: &[u8], inputs: &[&Path]) -> Result<(), OutError> {
    match std::fs::symlink_metadata(out) {
        Ok(m) if m.is_file() => {
            let mut head = vec![0; ours.len()];
            let starts = std::fs::File::open(out)
                .and_then(|mut f| io::Read::read_exact(&mut f, &mut head))
                .is_ok();
            if !(starts && head == ours) {
                return Err(OutError::FileNotOurs(out.to_path_buf()));
            }
        }
        Ok(_) => return Err(OutError::FileNotOurs(out.to_path_buf())),
        Err(e) if absent(&e) => check_parent(out)?,
        Err(e) => return Err(unwritable(out, e)),
    }
    check_inputs(out, inputs)
}

/// The error says nothing is at the path (or a file is where a folder above it should be,
/// which [`check_parent`] then names).
fn absent(e: &io::Error) -> bool {
    matches!(
        e.kind(),
        io::ErrorKind::NotFound | io::ErrorKind::NotADirectory
    )
}

fn unwritable(path: &Path, e: io::Error) -> OutError {
    OutError::Unwritable {
        path: path.to_path_buf(),
        why: e.to_string(),
    }
}

/// The nearest existing ancestor of `out` is a writable directory.
fn check_parent(out: &Path) -> Result<(), OutError> {
    let absolute = std::path::absolute(out).map_err(|e| unwritable(out, e))?;
    let Some(existing) = absolute.ancestors().skip(1).find(|a| a.exists()) else {
        return Err(unwritable(
            out,
            io::Error::other("no folder above it exists"),
        ));
    };
    if !existing.is_dir() {
        let why = format!("{} is not a folder", existing.display());
        return Err(unwritable(out, io::Error::other(why)));
    }
    let probe = existing.join(format!(".stackplay-probe.{}", unique_suffix()));
    std::fs::File::create(&probe)
        .and_then(|_| std::fs::remove_file(&probe))
        .map_err(|e| unwritable(out, e))
}

/// `out` is neither one of `inputs`, inside one, nor a folder holding one.
fn check_inputs(out: &Path, inputs: &[&Path]) -> Result<(), OutError> {
    let resolve = |p: &Path| {
        std::fs::canonicalize(p)
            .or_else(|_| std::path::absolute(p))
            .unwrap_or_else(|_| p.to_path_buf())
    };
    let o = resolve(out);
    for input in inputs {
        let i = resolve(input);
        let how = if o == i {
            "the same path as"
        } else if o.starts_with(&i) {
            "inside"
        } else if i.starts_with(&o) {
            "a folder holding"
        } else {
            continue;
        };
        return Err(OutError::OverInput {
            out: out.to_path_buf(),
            how,
            input: input.to_path_buf(),
        });
    }
    Ok(())
}

/// Makes `dir` (and its parents) a directory stackplay owns, for outputs written into it
/// file by file: it must pass [`check_out_dir`]; the mark is written into it.
pub fn claim_dir(dir: &Path) -> Result<(), OutError> {
    check_out_dir(dir, &[])?;
    std::fs::create_dir_all(dir).map_err(|e| unwritable(dir, e))?;
    write_file_atomic(&dir.join(OWNER_MARK), mark_text().as_bytes()).map_err(|e| unwritable(dir, e))
}

/// Puts the filled directory `tmp` at `path`. An old directory there, one stackplay may
/// replace (checked again here, just before), is swapped out in one step where the system
/// can (then removed); elsewhere it is first renamed aside, so that it stays whole under
/// that name until the new one is in place.
fn swap_in(tmp: &Path, path: &Path) -> io::Result<()> {
    if !replaceable_dir_at(path)? {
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

/// Fills a fresh, uniquely named directory through `fill`, marks it as stackplay's
/// ([`OWNER_MARK`]), syncs it, then swaps it in at `path`, so that a failure or a crash at
/// any moment leaves either the old directory or the new one whole at `path`. An old
/// directory is replaced only when stackplay wrote it (or it is empty); a folder of
/// someone else's files, or a file, at `path` is refused before anything is made.
pub fn write_dir_atomic<E: From<io::Error>>(
    path: &Path,
    fill: impl FnOnce(&Path) -> Result<(), E>,
) -> Result<(), E> {
    check_out_dir(path, &[]).map_err(io::Error::from)?;
    if let Some(parent) = parent_of(path) {
        std::fs::create_dir_all(parent)?;
    }
    let tmp = temp_sibling(path);
    std::fs::create_dir(&tmp)?;
    let filled = fill(&tmp)
        .and_then(|()| std::fs::write(tmp.join(OWNER_MARK), mark_text()).map_err(E::from))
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
