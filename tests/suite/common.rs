//! Helpers the tests share: temporary folders, running the binary, the VoxSim logs.
#![allow(dead_code)]

use std::ops::Deref;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A path inside a fresh temporary folder (the `tempfile` crate's), removed with it when
/// the value is dropped. It derefs to the path, so `dir.join(..)` and `s(&dir)` read as
/// for a `PathBuf`; keep it alive as long as the test reads what is under it.
pub struct Tmp {
    _dir: tempfile::TempDir,
    path: PathBuf,
}

impl Deref for Tmp {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<Path> for Tmp {
    fn as_ref(&self) -> &Path {
        &self.path
    }
}

fn fresh(name: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("stackplay-{name}-"))
        .tempdir()
        .expect("a temporary folder")
}

/// A fresh, empty temporary folder named for the test.
pub fn tmp_dir(name: &str) -> Tmp {
    let dir = fresh(name);
    let path = dir.path().to_path_buf();
    Tmp { _dir: dir, path }
}

/// A path that does not exist yet (a file or folder a command is to write), in a fresh
/// temporary folder.
pub fn tmp_path(name: &str) -> Tmp {
    let dir = fresh(name);
    let path = dir.path().join(name);
    Tmp { _dir: dir, path }
}

/// Runs `stackplay` with `args` in the project's directory.
pub fn stackplay(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_stackplay"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run stackplay")
}

/// Runs `stackplay` and fails the test with its stderr unless it succeeds; returns stdout.
pub fn ok(args: &[&str]) -> Vec<u8> {
    let o = stackplay(args);
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o.stdout
}

/// Why the tests that read the original VoxSim logs are ignored in a plain `cargo test`.
pub const NEEDS_VOXSIM: &str = "needs the VoxSim logs: set STACKPLAY_VOXSIM (README)";

/// The original VoxSim logs of dataset 122521, from the folder `STACKPLAY_VOXSIM` names
/// (for example `stacker-agent/analysis/trial-data/122521` of a clone of VoxML/BabyVW).
/// Only `#[ignore]`d tests call it: run without the folder, they fail saying why.
pub fn voxsim_logs() -> PathBuf {
    let dir = std::env::var_os("STACKPLAY_VOXSIM").map(PathBuf::from);
    let Some(dir) = dir else {
        panic!("this test reads the VoxSim logs of 122521: set STACKPLAY_VOXSIM to their folder")
    };
    assert!(
        dir.join("122521-2cubes.csv").exists(),
        "STACKPLAY_VOXSIM={} holds no 122521-2cubes.csv (it must name the folder of the 122521 logs)",
        dir.display()
    );
    dir
}

/// The VoxSim logs of 122521 imported (`stackplay import-voxsim`) as the dataset `out`.
pub fn imported_voxsim_logs(out: &Path) {
    let logs = voxsim_logs();
    ok(&[
        "import-voxsim",
        s(&logs),
        "--prefix",
        "122521",
        "--out",
        s(out),
    ]);
}

/// A path as a command-line argument.
pub fn s(p: &Path) -> &str {
    p.to_str().expect("utf8 path")
}

/// A world of its own in `dir`: `objects/` with the shipped cube and `files` (name, text),
/// and `dir/<scene>`, a copy of the paper's scene stacking `themes` (the cube among them)
/// from that folder, edited by `edit`. Returns the scene's path.
pub fn local_world(
    dir: &Path,
    files: &[(&str, String)],
    (scene, themes): (&str, &str),
    edit: impl Fn(String) -> String,
) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let objects = dir.join("objects");
    std::fs::create_dir_all(&objects).expect("objects dir");
    std::fs::copy(
        root.join("assets/objects/cube.ron"),
        objects.join("cube.ron"),
    )
    .expect("cube");
    for (name, text) in files {
        std::fs::write(objects.join(name), text).expect("object file");
    }
    let want = format!("themes: [{themes}]");
    let text = std::fs::read_to_string(root.join("scenes/paper.ron"))
        .expect("paper.ron")
        .replace(
            "objects_dir: \"../assets/objects\"",
            "objects_dir: \"objects\"",
        )
        .replace(
            "themes: [\"cube\", \"sphere\", \"cylinder\", \"capsule\", \"small_cube\"]",
            &want,
        );
    assert!(text.contains(&want), "the paper scene's themes line moved");
    let path = dir.join(scene);
    std::fs::write(&path, edit(text)).expect("scene");
    path
}

/// The shipped paper scene.
pub fn paper_scene() -> stackplay::scene::Scene {
    stackplay::scene::Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper.ron"))
        .expect("scene")
}

/// `episodes` of the centred policy (sigma 5) on `name` in `scene`, seeded `seed`, as a
/// dataset object of the object's kind.
pub fn centred_object(
    scene: &stackplay::scene::Scene,
    name: &str,
    episodes: u32,
    seed: u64,
) -> stackplay::dataset::DatasetObject {
    use stackplay::agents::scripted::{Scripted, ScriptedPolicy};
    use stackplay::sim::episodes::{EnvHooks, RunSpec, run_episodes};
    let (optimum, n) = (scene.file.action.optimum(), scene.file.action.n);
    let theme = scene.theme(name).expect("object").clone();
    let run = RunSpec {
        scene,
        theme: &theme,
        seed,
        hooks: &EnvHooks::none(),
    };
    let kind = Scripted::Centred { sigma: 5.0 };
    let rows = run_episodes(
        run,
        episodes,
        |s| ScriptedPolicy::new(kind, optimum, n, s),
        &stackplay::observe::Silent,
    )
    .expect("run");
    let mut o = stackplay::dataset::DatasetObject::new(name, theme.type_id, rows);
    o.kind = theme.kind.clone();
    o
}
