//! Directories are written whole or not at all: a writer killed at any moment leaves either
//! the old directory or the new one, whole, at its path.

use std::path::{Path, PathBuf};
use std::time::Duration;

const FILES: usize = 16;
const SIZE: usize = 64 * 1024;

fn target() -> Option<PathBuf> {
    std::env::var_os("STACKPLAY_ATOMIC_TARGET").map(PathBuf::from)
}

/// Generation `g`'s content of file `i`: every byte says which generation wrote it.
fn content(g: u64, i: usize) -> Vec<u8> {
    let mut v = format!("{g:020}-{i:04}-").into_bytes();
    v.resize(SIZE, (g % 251) as u8);
    v
}

/// The generation of a whole directory, or why it is not whole.
fn generation(dir: &Path) -> Result<u64, String> {
    let mut gens = Vec::new();
    for i in 0..FILES {
        let bytes = std::fs::read(dir.join(format!("f{i}"))).map_err(|e| format!("f{i}: {e}"))?;
        let g: u64 = std::str::from_utf8(&bytes[..20])
            .ok()
            .and_then(|s| s.parse().ok())
            .ok_or(format!("f{i}: no generation"))?;
        if bytes != content(g, i) {
            return Err(format!("f{i}: torn content of generation {g}"));
        }
        gens.push(g);
    }
    if gens.windows(2).any(|w| w[0] != w[1]) {
        return Err(format!("files of several generations: {gens:?}"));
    }
    Ok(gens[0])
}

/// The writer the test below starts and kills: the test binary run again with
/// `STACKPLAY_ATOMIC_TARGET` set writes generation after generation until it is killed.
fn writer_child(dir: &Path) -> ! {
    for g in 1.. {
        stackplay::fsutil::write_dir_atomic(dir, |tmp| -> std::io::Result<()> {
            for i in 0..FILES {
                std::fs::write(tmp.join(format!("f{i}")), content(g, i))?;
            }
            Ok(())
        })
        .expect("write");
    }
    unreachable!("a writer runs until it is killed")
}

#[test]
fn a_killed_writer_leaves_a_whole_directory() {
    if let Some(dir) = target() {
        writer_child(&dir);
    }
    let base = crate::common::tmp_dir("atomic");
    let dir = base.join("out");
    for (k, delay_ms) in [120u64, 230, 310, 470, 650].iter().enumerate() {
        let mut child = std::process::Command::new(std::env::current_exe().expect("exe"))
            .args([
                "--exact",
                "atomic::a_killed_writer_leaves_a_whole_directory",
                "--nocapture",
            ])
            .env("STACKPLAY_ATOMIC_TARGET", &dir)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .expect("spawn writer");
        // the first kill comes once a first directory is there; later ones find one anyway
        let t0 = std::time::Instant::now();
        while !dir.exists() {
            assert!(
                t0.elapsed() < Duration::from_secs(30),
                "the writer never wrote"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
        std::thread::sleep(Duration::from_millis(*delay_ms));
        child.kill().expect("SIGKILL");
        child.wait().expect("wait");
        let g = generation(&dir).unwrap_or_else(|e| panic!("kill {k} after {delay_ms} ms: {e}"));
        assert!(g >= 1, "kill {k}: nothing written");
    }
    let _ = std::fs::remove_dir_all(&base);
}
