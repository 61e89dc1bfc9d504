//! Command handlers of the binary: parse, call the library, print. No experiment logic here.

pub mod learn;
pub mod novelty;
pub mod sim;
pub mod td3;

use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};

/// The scene to use: the given path, else `scenes/paper.ron` in the working directory,
/// else the one shipped beside the program's sources.
pub fn scene_path(given: Option<&Path>) -> PathBuf {
    if let Some(p) = given {
        return p.to_path_buf();
    }
    let local = PathBuf::from(stackplay::scene::DEFAULT_SCENE);
    if local.exists() {
        local
    } else {
        Path::new(env!("CARGO_MANIFEST_DIR")).join(stackplay::scene::DEFAULT_SCENE)
    }
}

/// A progress bar of `len` steps, hidden when `quiet`.
pub fn progress(len: u64, quiet: bool, what: &str) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::new(len);
    if let Ok(style) = ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} {msg} ({eta})")
    {
        bar.set_style(style.progress_chars("=> "));
    }
    bar.set_prefix(what.to_owned());
    bar
}
