//! Our own physics tells the paper's story, on a run CI can afford: with VoxSim's noise
//! (`scenes/voxsim.ron`) and the robust novelty rule, a small cube is a known cube, a
//! capsule and a cylinder are novel. And the behavioural fingerprint, with its bad input
//! refused. (The remedy for a uniform known class is tested on hand-made classes in
//! `src/novelty/detect.rs`.)

use std::path::{Path, PathBuf};

mod common;
use common::{ok, s, stackplay};

fn tmp(name: &str) -> PathBuf {
    common::tmp("fid", name)
}

/// The imprecise policy's evaluation of `steps` timesteps per object on `scene`.
fn imprecise_eval(dir: &Path, scene: &str, steps: &str) -> PathBuf {
    let (pol, ds) = (dir.join("imp"), dir.join("imp-eval"));
    ok(&[
        "train",
        "--preset",
        "imprecise",
        "--quiet",
        "--scene",
        scene,
        "--out",
        s(&pol),
    ]);
    ok(&[
        "eval",
        "--policy",
        s(&pol),
        "--steps",
        steps,
        "--quiet",
        "--scene",
        scene,
        "--out",
        s(&ds),
    ]);
    ds
}

/// Accuracy per candidate object of experiment `name` (known classes `known`).
fn accuracies(ds: &Path, name: &str, known: &str, protocol: &str) -> serde_json::Value {
    let out = ok(&[
        "novelty",
        "--dataset",
        s(ds),
        "--known",
        known,
        "--name",
        name,
        "--reps",
        "3",
        "--threshold",
        "25",
        "--protocol",
        protocol,
        "--quiet",
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out).expect("JSON");
    v["experiments"][0].clone()
}

fn acc(e: &serde_json::Value, object: &str) -> f64 {
    e["candidates"][object]["accuracy"]
        .as_f64()
        .expect("accuracy")
}

#[test]
fn with_voxsim_noise_the_robust_rule_finds_the_small_cube_known_and_the_others_novel() {
    let dir = tmp("noise");
    let ds = imprecise_eval(&dir, "scenes/voxsim.ron", "1000");
    let a = accuracies(&ds, "A", "cube,sphere", "robust");
    assert!(
        acc(&a, "small_cube") >= 2.0 / 3.0,
        "small cube not known: {a}"
    );
    assert_eq!(acc(&a, "capsule"), 1.0, "capsule not novel: {a}");
    assert!(acc(&a, "cylinder") >= 2.0 / 3.0, "cylinder not novel: {a}");
    // the robust protocol reports degenerate known classes whenever it meets one (here the
    // sphere, every episode ten misses, in some repetitions); the key is always there
    assert!(a["degenerate"].is_array(), "{a}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn fingerprint_describes_each_object_and_its_distance_to_the_reference() {
    let dir = tmp("fp");
    let ds = imprecise_eval(&dir, "scenes/voxsim.ron", "100");
    let out = ok(&[
        "fingerprint",
        "--dataset",
        s(&ds),
        "--reference",
        s(&ds),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out).expect("JSON");
    let cube = &v["objects"]["cube"];
    for key in [
        "episodes_per_1000",
        "episode_success",
        "mean_attempts",
        "mean_episode_reward",
    ] {
        assert!(cube[key].is_number(), "{key}: {cube}");
    }
    let first = &cube["first_attempt"];
    let total: f64 = ["stacked", "fell", "missed"]
        .iter()
        .map(|k| first[k].as_f64().expect("share"))
        .sum();
    assert!((total - 1.0).abs() < 1e-9, "shares sum to {total}");
    assert_eq!(cube["features"].as_object().map(|m| m.len()), Some(19));
    // Against itself every distance is zero.
    for (name, d) in v["distance"].as_object().expect("distance") {
        assert_eq!(d["ks_max"], 0.0, "{name}");
    }
    // Bad input: an object the dataset lacks, a reference sharing nothing.
    let bad = stackplay(&["fingerprint", "--dataset", s(&ds), "--objects", "teapot"]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        !bad.status.success() && err.trim().lines().count() == 1,
        "{err}"
    );
    assert!(err.contains("teapot"), "{err}");
    let sphere_only = dir.join("sphere-only");
    ok(&[
        "eval",
        "--policy",
        s(&dir.join("imp")),
        "--objects",
        "sphere",
        "--steps",
        "20",
        "--quiet",
        "--scene",
        "scenes/voxsim.ron",
        "--out",
        s(&sphere_only),
    ]);
    let bad = stackplay(&[
        "fingerprint",
        "--dataset",
        s(&ds),
        "--objects",
        "cube",
        "--reference",
        s(&sphere_only),
    ]);
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(
        !bad.status.success() && err.trim().lines().count() == 1,
        "{err}"
    );
    assert!(err.contains("shares no object"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}
