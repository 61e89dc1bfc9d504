//! The paper's future work on size: with the theme's bounding box among the classifier's
//! inputs (`--features all+size`) a small cube stands apart from cubes; without it, it does
//! not.

use std::path::Path;

use stackplay::agents::scripted::{Scripted, ScriptedPolicy};
use stackplay::dataset::{Dataset, DatasetObject, Provenance};
use stackplay::observe::Silent;
use stackplay::scene::Scene;
use stackplay::sim::episodes::{EnvHooks, RunSpec, run_episodes};

use crate::common::{ok, s, tmp_dir};

/// The centred policy's episodes of `objects` (100 each, seed 11) as a dataset at `out`.
fn dataset(out: &Path, objects: &[&str]) {
    let scene = Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper.ron"))
        .expect("scene");
    let (optimum, n) = (scene.file.action.optimum(), scene.file.action.n);
    let parts = objects
        .iter()
        .map(|name| {
            let theme = scene.theme(name).expect("object").clone();
            let run = RunSpec {
                scene: &scene,
                theme: &theme,
                seed: 11,
                hooks: &EnvHooks::none(),
            };
            let kind = Scripted::Centred { sigma: 5.0 };
            let rows = run_episodes(
                run,
                100,
                |s| ScriptedPolicy::new(kind, optimum, n, s),
                &Silent,
            )
            .expect("run");
            let mut o = DatasetObject::new(*name, theme.type_id, rows);
            o.kind = theme.kind.clone();
            o
        })
        .collect();
    Dataset::create(out, Provenance::default(), parts).expect("dataset");
}

/// The small cube's verdicts (one character a repetition) with `features`.
fn small_cube_verdicts(ds: &Path, features: &str) -> String {
    let out = ok(&[
        "novelty",
        "--dataset",
        s(ds),
        "--known",
        "cube,sphere",
        "--features",
        features,
        "--reps",
        "3",
        "--epochs",
        "150",
        "--json",
        "--quiet",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out).expect("json");
    let small = &v["experiments"][0]["candidates"]["small_cube"];
    assert_eq!(small["truth"], "known", "a small cube is a cube");
    small["verdicts"]
        .as_array()
        .expect("verdicts")
        .iter()
        .map(|novel| if novel == true { 'N' } else { '.' })
        .collect()
}

#[test]
fn with_size_features_the_small_cube_is_novel_and_without_them_known() {
    let d = tmp_dir("size");
    let ds = d.join("ds");
    dataset(&ds, &["cube", "sphere", "small_cube"]);
    let novel = |v: String| v.chars().filter(|c| *c == 'N').count();
    // (Both are 3 of 3 with this seed; a margin of one repetition either way.)
    assert!(novel(small_cube_verdicts(&ds, "all")) <= 1);
    assert!(novel(small_cube_verdicts(&ds, "all+size")) >= 2);
}
