//! Every shipped object and scene file parses; each kind of bad file gives one clear error.

use std::path::{Path, PathBuf};

use stackplay::error::ConfigError;
use stackplay::objects::{ObjectLibrary, load_object};
use stackplay::scene::Scene;

use crate::common::{Tmp, tmp_dir};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh temporary folder with an empty `objects/` folder in it.
fn scratch(name: &str) -> Tmp {
    let d = tmp_dir(name);
    std::fs::create_dir_all(d.join("objects")).expect("scratch dir");
    d
}

const GOOD_CUBE: &str = r#"Object(pred: "block", type_id: 7, head: "rectangular_prism", rotat_sym: [X, Y, Z],
    concavity: Flat, embodiment: (movable: true), shape: Cuboid(size: (0.1, 0.1, 0.1)),
    material: (density: 1.0, friction: 0.5, restitution: 0.0))"#;

#[test]
fn every_shipped_object_parses_with_its_documented_size() {
    let lib = ObjectLibrary::load_dir(&root().join("assets/objects")).expect("objects load");
    let names = lib.names();
    assert!(names.len() >= 5, "{names:?}");
    for o in lib.iter() {
        assert!(o.volume() > 0.0 && o.footprint_area() > 0.0, "{}", o.pred);
    }
    // The small object of the paper has a quarter of the destination's volume (within rounding).
    let dest = lib.get("cube").expect("cube");
    let small = lib.get("small_cube").expect("small cube");
    assert!((small.volume() / dest.volume() - 0.25).abs() < 0.01);
}

#[test]
fn every_shipped_scene_parses() {
    for entry in std::fs::read_dir(root().join("scenes")).expect("scenes dir") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "ron") {
            let scene = Scene::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert!(!scene.file.themes.is_empty());
        }
    }
    let paper = Scene::load(&root().join("scenes/paper.ron")).expect("paper");
    assert_eq!(paper.file.action.optimum(), [500.0, 500.0]);
    assert_eq!(paper.file.physics.dt, 0.02);
    assert_eq!(paper.file.attempts_per_episode, 10);
    let perturbed = Scene::load(&root().join("scenes/perturbed.ron")).expect("perturbed");
    assert_eq!(perturbed.file.action.optimum(), [750.0, 750.0]);
}

fn object_error(name: &str, text: &str) -> String {
    let d = scratch(name);
    let p = d.join("objects").join("bad.ron");
    std::fs::write(&p, text).expect("write");
    let e = load_object(&p).expect_err("must fail");
    let msg = e.to_string();
    assert!(msg.contains("bad.ron"), "the message names the file: {msg}");
    let _ = std::fs::remove_dir_all(&d);
    msg
}

#[test]
fn malformed_object_file_names_file_line_and_column() {
    let msg = object_error("malformed", "Object(pred: \"x\",\n  type_id: oops)");
    assert!(msg.contains(":2:"), "line 2: {msg}");
}

#[test]
fn missing_field_is_named() {
    let text = GOOD_CUBE.replace("head: \"rectangular_prism\",", "");
    let msg = object_error("missing", &text);
    assert!(msg.contains("head"), "{msg}");
}

#[test]
fn negative_size_is_named() {
    let msg = object_error(
        "negative",
        &GOOD_CUBE.replace("(0.1, 0.1, 0.1)", "(0.1, -0.1, 0.1)"),
    );
    assert!(
        msg.contains("shape.size.y") && msg.contains("-0.1"),
        "{msg}"
    );
}

#[test]
fn nan_density_is_refused() {
    let msg = object_error("nan", &GOOD_CUBE.replace("density: 1.0", "density: NaN"));
    assert!(msg.contains("material.density"), "{msg}");
}

fn scene_with(d: &Path, objects_text: &str, scene_text: &str) -> Result<Scene, ConfigError> {
    std::fs::write(d.join("objects/block.ron"), objects_text).expect("write object");
    let p = d.join("s.ron");
    std::fs::write(&p, scene_text).expect("write scene");
    Scene::load(&p)
}

const SCENE: &str = r#"Scene(name: "t", objects_dir: "objects", destination: "block", themes: ["block"],
    action: (n: 1000), attempts_per_episode: 10,
    jitter: (base: 0.00025, reference_footprint: 0.01),
    settle: (limit_s: 3.0, quiet_s: 0.1, linear_threshold: 0.01, angular_threshold: 0.1, ground_s: 0.2))"#;

#[test]
fn a_user_object_file_is_all_it_takes() {
    let d = scratch("user");
    let scene = scene_with(&d, GOOD_CUBE, SCENE).expect("scene with a user object");
    assert_eq!(scene.theme("block").expect("block").type_id, 7);
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn unknown_object_lists_the_known_ones() {
    let d = scratch("unknown");
    let e = scene_with(
        &d,
        GOOD_CUBE,
        &SCENE.replace("themes: [\"block\"]", "themes: [\"teapot\"]"),
    )
    .expect_err("unknown theme");
    let msg = e.to_string();
    assert!(msg.contains("teapot") && msg.contains("block"), "{msg}");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn bad_scene_values_are_named() {
    let d = scratch("badscene");
    let e = scene_with(
        &d,
        GOOD_CUBE,
        &SCENE.replace("limit_s: 3.0", "limit_s: -3.0"),
    )
    .expect_err("negative limit");
    assert!(
        e.to_string().contains("settle.limit_s") && e.to_string().contains("s.ron"),
        "{e}"
    );
    let e = scene_with(
        &d,
        GOOD_CUBE,
        &SCENE.replace("(n: 1000)", "(n: 1000, optimum: Some((1200, 500)))"),
    )
    .expect_err("optimum outside");
    assert!(e.to_string().contains("action.optimum"), "{e}");
    let e = scene_with(
        &d,
        GOOD_CUBE,
        &SCENE.replace("attempts_per_episode: 10,", ""),
    )
    .expect_err("missing");
    assert!(e.to_string().contains("attempts_per_episode"), "{e}");
    let e = scene_with(
        &d,
        GOOD_CUBE,
        &SCENE.replace(
            "attempts_per_episode: 10,",
            "attempts_per_episode: 10, noise: (voxsim_drag: (0.55, 0.2)),",
        ),
    )
    .expect_err("drag range upside down");
    assert!(e.to_string().contains("noise.voxsim_drag"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}
