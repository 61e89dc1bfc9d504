//! What the fuzz targets share: a copy of the project's data files (objects, scenes,
//! studies, suites) in a folder of the process's own, where each input is written as the
//! file a user would hand stackplay before the parser under test reads it from disk, as
//! the commands do.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The project's data folders every target's file may name (relative paths resolve here).
const DATA: [&str; 4] = ["assets/objects", "scenes", "studies", "assets/suites"];

/// The fuzzing folder: a fresh copy of the project's data files, made once per process.
pub fn world() -> &'static Path {
    static DIR: OnceLock<tempfile::TempDir> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().expect("a temporary folder for the fuzzer");
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        for sub in DATA {
            copy_dir(&root.join(sub), &dir.path().join(sub));
        }
        dir
    })
    .path()
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).expect("create the data copy");
    for entry in std::fs::read_dir(from).expect("read the project's data") {
        let entry = entry.expect("a data entry");
        if entry.path().is_file() {
            std::fs::copy(entry.path(), to.join(entry.file_name())).expect("copy data");
        }
    }
}

/// Loads the dataset folder of `manifest` (its `manifest.json`) and `csv` (the `cube.csv`
/// it names), as `Dataset::load` does for every command that reads a dataset.
pub fn load_dataset(manifest: &[u8], csv: &[u8]) {
    put("dataset/manifest.json", manifest);
    put("dataset/cube.csv", csv);
    let _ = stackplay::dataset::Dataset::load(&world().join("dataset"));
}

/// Writes `bytes` as `rel` inside the fuzzing folder and returns its path.
pub fn put(rel: &str, bytes: &[u8]) -> PathBuf {
    let path = world().join(rel);
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).expect("create a folder for the input");
    }
    std::fs::write(&path, bytes).expect("write the input");
    path
}
