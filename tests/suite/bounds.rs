//! Bounds instead of aborts: every number a user's file holds has a range, every file a
//! size, and a bad one is refused with exit code 1 (not a signal) and one line naming the
//! file and the field, before anything is written.

use std::path::{Path, PathBuf};
use std::process::Output;

use stackplay::dataset::{Dataset, DatasetObject, EpisodeRecord, Provenance};

use crate::common::{s, stackplay, tmp_dir};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The command exited with code 1 (not killed by a signal) and printed one line on stderr
/// holding each of `needles`.
fn refused(o: &Output, needles: &[&str]) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(1), "exit {:?}: {err}", o.status);
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in: {err}");
    }
    err
}

/// A world in `dir`: `objects/` with the shipped cube and `files` (name, text), and a copy
/// of the paper's scene (edited by `edit`) stacking cubes from it. Returns the scene.
fn world(dir: &Path, files: &[(&str, String)], edit: impl Fn(String) -> String) -> PathBuf {
    crate::common::local_world(dir, files, ("scene.ron", "\"cube\""), edit)
}

/// `stackplay run` on `scene`, asked to write its records to `dir/out.csv`; returns the
/// output, having checked that nothing was written.
fn run_scene(dir: &Path, scene: &Path) -> Output {
    let out = dir.join("out.csv");
    let o = stackplay(&[
        "run",
        "--scene",
        s(scene),
        "--object",
        "cube",
        "--episodes",
        "1",
        "--quiet",
        "--out",
        s(&out),
    ]);
    assert!(!out.exists(), "a refused run wrote {}", out.display());
    o
}

/// The scene's or object's error for one bad object file `bad.ron` (and its extra files).
fn object_refused(tag: &str, files: &[(&str, String)], needles: &[&str]) -> String {
    let d = tmp_dir(tag);
    let scene = world(&d, files, |t| t);
    refused(&run_scene(&d, &scene), needles)
}

fn banana_with(decomposition: &str) -> String {
    std::fs::read_to_string(root().join("assets/objects/banana.ron"))
        .expect("banana.ron")
        .replace(
            "decomposition: (resolution: 48, concavity: 0.05, max_parts: 3)",
            decomposition,
        )
        .replace("file: \"banana.obj\"", "file: \"m.obj\"")
}

fn banana_obj() -> String {
    std::fs::read_to_string(root().join("assets/objects/banana.obj")).expect("banana.obj")
}

/// A closed cube mesh `side` units wide, triangles counter-clockwise seen from outside.
fn cube_obj(side: f32) -> String {
    let mut obj = String::new();
    for i in 0..8 {
        let c = |bit: i32| if i & bit != 0 { side } else { 0.0 };
        obj += &format!("v {} {} {}\n", c(1), c(2), c(4));
    }
    // Faces as quads of 1-based corners (x = bit 1, y = bit 2, z = bit 4), outward.
    for [a, b, c, d] in [
        [1, 3, 4, 2],
        [5, 6, 8, 7],
        [1, 2, 6, 5],
        [3, 7, 8, 4],
        [1, 5, 7, 3],
        [2, 4, 8, 6],
    ] {
        obj += &format!("f {a} {b} {c}\nf {a} {c} {d}\n");
    }
    obj
}

#[test]
fn a_vhacd_parameter_out_of_its_range_is_refused_naming_it() {
    for (decomposition, field) in [
        (
            "decomposition: (resolution: 100000, concavity: 0.05, max_parts: 3)",
            "shape.decomposition.resolution",
        ),
        (
            "decomposition: (resolution: 48, concavity: NaN, max_parts: 3)",
            "shape.decomposition.concavity",
        ),
        (
            "decomposition: (resolution: 48, concavity: 0.05, max_parts: 0)",
            "shape.decomposition.max_parts",
        ),
        (
            "decomposition: (resolution: 48, concavity: 0.05, max_parts: 100000)",
            "shape.decomposition.max_parts",
        ),
    ] {
        let files = [
            ("bad.ron", banana_with(decomposition)),
            ("m.obj", banana_obj()),
        ];
        object_refused("vhacd", &files, &["bad.ron", field, "out of range"]);
    }
}

#[test]
fn a_voxel_grid_too_large_for_memory_is_refused_before_vhacd_runs() {
    // A 0.1 m cube at 256 voxels a side: 16.7 million cells, over the grid's memory bound.
    let files = [
        (
            "bad.ron",
            banana_with("decomposition: (resolution: 256, concavity: 0.05, max_parts: 3)"),
        ),
        ("m.obj", cube_obj(0.1)),
    ];
    object_refused(
        "voxels",
        &files,
        &["bad.ron", "shape.decomposition.resolution", "voxel grid"],
    );
    // The same cube at 48 loads.
    let d = tmp_dir("voxels-ok");
    let ok_files = [
        (
            "good.ron",
            banana_with("decomposition: (resolution: 48, concavity: 0.05, max_parts: 3)"),
        ),
        ("m.obj", cube_obj(0.1)),
    ];
    world(&d, &ok_files, |t| t);
    stackplay::objects::load_object(&d.join("objects/good.ron")).expect("a 48-voxel cube mesh");
}

#[test]
fn an_obj_mesh_with_non_finite_or_too_many_numbers_is_refused() {
    let good = "decomposition: (resolution: 48, concavity: 0.05, max_parts: 3)";
    let infinite = cube_obj(0.1).replacen("v 0 0 0", "v 1e39 0 0", 1);
    let nan = cube_obj(0.1).replacen("v 0 0 0", "v nan 0 0", 1);
    for obj in [infinite, nan] {
        let files = [("bad.ron", banana_with(good)), ("m.obj", obj)];
        object_refused("obj-inf", &files, &["bad.ron", "m.obj", "finite"]);
    }
    // Vertices count when a face names them: a triangle of three new ones, again and again.
    let mut many = cube_obj(0.1);
    for k in 0..=stackplay::limits::MAX_MESH_VERTICES / 3 {
        let v = 9 + 3 * k;
        many += &format!(
            "v {k} 0 0\nv {k} 1 0\nv {k} 0 1\nf {v} {} {}\n",
            v + 1,
            v + 2
        );
    }
    let files = [("bad.ron", banana_with(good)), ("m.obj", many)];
    object_refused("obj-many", &files, &["bad.ron", "vertices", "out of range"]);
    let faces = cube_obj(0.1) + &"f 1 2 3\n".repeat(stackplay::limits::MAX_MESH_TRIANGLES);
    let files = [("bad.ron", banana_with(good)), ("m.obj", faces)];
    object_refused(
        "obj-faces",
        &files,
        &["bad.ron", "triangles", "out of range"],
    );
}

/// A VoxSim row of 28 fields: episode, theme, destination, then numbers.
fn voxsim_row(episode: u32, theme: u32) -> String {
    let mut v = vec![episode.to_string(), theme.to_string(), "0".into()];
    v.extend((3..28).map(|i| format!("{i}.5")));
    v.join(",")
}

fn good_voxsim() -> String {
    [voxsim_row(0, 0), voxsim_row(0, 0), voxsim_row(1, 0)].join("\n") + "\n"
}

/// `import-voxsim` of a folder whose `P-2cubes.csv` is `write`n by the caller; checks that
/// no dataset was written.
fn import(tag: &str, write: impl Fn(&Path)) -> Output {
    let d = tmp_dir(tag);
    let logs = d.join("logs");
    std::fs::create_dir_all(&logs).expect("logs");
    write(&logs.join("P-2cubes.csv"));
    let out = d.join("ds");
    let o = stackplay(&["import-voxsim", s(&logs), "--prefix", "P", "--out", s(&out)]);
    if !o.status.success() {
        assert!(!out.exists(), "a refused import wrote {}", out.display());
    }
    o
}

#[test]
fn an_oversized_csv_or_an_overlong_line_is_refused_without_reading_it_all() {
    // A sparse 3 GiB file: refused by its size before a byte is read.
    let o = import("csv-huge", |p| {
        let f = std::fs::File::create(p).expect("csv");
        f.set_len(3 << 30).expect("sparse length");
    });
    refused(&o, &["P-2cubes.csv", "larger than 256 MiB"]);
    let o = import("csv-line", |p| {
        let long = "1".repeat(2 << 20);
        std::fs::write(p, format!("{}\n{long}\n", voxsim_row(0, 0))).expect("csv");
    });
    refused(&o, &["P-2cubes.csv", "line 2", "longer than"]);
}

#[test]
fn bad_csv_cells_give_one_line_naming_file_and_line_and_a_bom_is_skipped() {
    let row = voxsim_row(1, 0);
    for (bad, needle) in [
        (row.replacen("7.5", "NaN", 1), "not a finite number"),
        (row.replacen("7.5", "inf", 1), "not a finite number"),
        (row.replacen("7.5", "seven", 1), "seven"),
        (
            row.rsplit_once(',').expect("comma").0.to_owned(),
            "found 27",
        ),
        (format!("{row},1"), "found 29"),
    ] {
        let o = import("csv-cell", |p| {
            std::fs::write(p, format!("{}\n{bad}\n", voxsim_row(0, 0))).expect("csv");
        });
        refused(&o, &["P-2cubes.csv:2", needle]);
    }
    let o = import("csv-bom", |p| {
        std::fs::write(p, format!("\u{feff}{}", good_voxsim())).expect("csv");
    });
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_scene_time_limit_that_would_wrap_the_update_budget_is_refused() {
    let d = tmp_dir("limit");
    let scene = world(&d, &[], |t| t.replace("limit_s: 3.0", "limit_s: 1e9"));
    refused(
        &run_scene(&d, &scene),
        &["scene.ron", "settle.limit_s", "out of range"],
    );
    assert_eq!(stackplay::limits::update_budget(1e9, 0.02), u32::MAX);
}

#[test]
fn every_scene_number_has_a_range() {
    for (from, to, field) in [
        ("dt: 0.02", "dt: 0.0", "physics.dt"),
        ("dt: 0.02", "dt: NaN", "physics.dt"),
        ("dt: 0.02", "dt: 1e-9", "physics.dt"),
        ("gravity: -9.81", "gravity: -1e30", "physics.gravity"),
        ("gravity: -9.81", "gravity: 0.0", "physics.gravity"),
        (
            "solver_iterations: 4",
            "solver_iterations: 1000000",
            "physics.solver_iterations",
        ),
        (
            "angular_damping: 1.7",
            "angular_damping: inf",
            "physics.angular_damping",
        ),
        (
            "attempts_per_episode: 10",
            "attempts_per_episode: 0",
            "attempts_per_episode",
        ),
        (
            "attempts_per_episode: 10",
            "attempts_per_episode: 4000000000",
            "attempts_per_episode",
        ),
        ("quiet_s: 0.1", "quiet_s: -1.0", "settle.quiet_s"),
        ("steps: 2000", "steps: 0", ".steps"),
        ("steps: 2000", "steps: 18446744073709551615", ".steps"),
        ("tremor: 30", "tremor: 1e9", ".tremor"),
        ("base: 0.00025", "base: 1e9", "jitter.base"),
        ("n: 1000", "n: 1e30", "action.n"),
        (
            "positive_multiplier: 1000.0",
            "positive_multiplier: 1e300",
            "reward.positive_multiplier",
        ),
    ] {
        let d = tmp_dir("scene-range");
        let scene = world(&d, &[], |t| {
            assert!(t.contains(from), "paper.ron has no {from:?}");
            t.replace(from, to)
        });
        refused(&run_scene(&d, &scene), &["scene.ron", field]);
    }
    let d = tmp_dir("scene-noise");
    let scene = world(&d, &[], |t| {
        t.replace(
            "cog_at: Release,",
            "cog_at: Release, noise: (observation_sd: inf),",
        )
    });
    refused(
        &run_scene(&d, &scene),
        &["scene.ron", "noise.observation_sd"],
    );
}

#[test]
fn object_sizes_and_materials_outside_a_tabletop_world_are_refused() {
    let cube = std::fs::read_to_string(root().join("assets/objects/cube.ron")).expect("cube");
    let block = cube
        .replace("pred: \"cube\"", "pred: \"block\"")
        .replace("type_id: 0", "type_id: 77");
    let one = |from: &'static str, to: &'static str| vec![(from, to)];
    for (edits, field) in [
        (one("(0.1, 0.1, 0.1)", "(1e13, 0.1, 0.1)"), "shape.size.x"),
        (one("(0.1, 0.1, 0.1)", "(0.1, 1e-30, 0.1)"), "shape.size.y"),
        (one("(0.1, 0.1, 0.1)", "(0.1, 0.1, inf)"), "shape.size.z"),
        (one("density: 1.0", "density: 1e9"), "material.density"),
        (one("density: 1.0", "density: 0.0"), "material.density"),
        (one("friction: 0.5", "friction: NaN"), "material.friction"),
        (one("friction: 0.5", "friction: 1e6"), "material.friction"),
        (
            one("restitution: 0.0", "restitution: 2.0"),
            "material.restitution",
        ),
        (one("(0.85, 0.35, 0.25)", "(0.85, -1.0, 0.25)"), "colour.g"),
        // Each number in its range, the mass (9e7 kg) not.
        (
            vec![
                ("(0.1, 0.1, 0.1)", "(10.0, 10.0, 10.0)"),
                ("density: 1.0", "density: 90000.0"),
            ],
            "mass",
        ),
    ] {
        let mut text = block.clone();
        for (from, to) in edits {
            assert!(text.contains(from), "cube.ron has no {from:?}");
            text = text.replace(from, to);
        }
        object_refused("object-range", &[("bad.ron", text)], &["bad.ron", field]);
    }
}

/// A small dataset (one object, `cube.csv`) written by stackplay into `dir/ds`.
fn small_dataset(dir: &Path) -> PathBuf {
    let rows = (0..4)
        .map(|i| EpisodeRecord {
            episode: i / 2,
            reward: f64::from(i),
            ..Default::default()
        })
        .collect();
    let ds = dir.join("ds");
    Dataset::new(
        Provenance::default(),
        vec![DatasetObject::new("cube", 0, rows)],
    )
    .expect("dataset")
    .write(&ds)
    .expect("write");
    ds
}

/// `export-voxsim` of `ds` into `dir/exp`, checking that nothing was written there.
fn export(dir: &Path, ds: &Path, prefix: &str) -> Output {
    let out = dir.join("exp");
    let o = stackplay(&[
        "export-voxsim",
        "--dataset",
        s(ds),
        "--prefix",
        prefix,
        "--out",
        s(&out),
    ]);
    if !o.status.success() {
        assert!(!out.exists(), "a refused export wrote {}", out.display());
    }
    o
}

#[test]
fn a_manifest_naming_a_file_outside_its_folder_is_refused() {
    for file in ["../../etc/passwd", "/etc/passwd", "..", ""] {
        let d = tmp_dir("manifest");
        let ds = small_dataset(&d);
        let m = ds.join("manifest.json");
        let text = std::fs::read_to_string(&m).expect("manifest");
        let edited = text.replace("\"cube.csv\"", &format!("{file:?}"));
        assert_ne!(edited, text, "the manifest names no cube.csv");
        std::fs::write(&m, edited).expect("manifest");
        refused(
            &export(&d, &ds, "P"),
            &["manifest.json", "file", "not a plain name"],
        );
    }
    // A byte-order mark on a dataset's CSV is skipped.
    let d = tmp_dir("manifest-bom");
    let ds = small_dataset(&d);
    let csv = ds.join("cube.csv");
    let text = std::fs::read_to_string(&csv).expect("csv");
    std::fs::write(&csv, format!("\u{feff}{text}")).expect("csv");
    let o = export(&d, &ds, "P");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn a_prefix_that_is_a_path_is_refused_before_reading_or_writing() {
    let d = tmp_dir("prefix");
    let ds = small_dataset(&d);
    for prefix in ["../escaped", "/tmp/abs", "a/b", "..", ""] {
        refused(&export(&d, &ds, prefix), &["prefix", "not a plain name"]);
        assert!(!d.join("escaped-2cubes.csv").exists());
    }
    let logs = d.join("logs");
    std::fs::create_dir_all(&logs).expect("logs");
    std::fs::write(logs.join("P-2cubes.csv"), good_voxsim()).expect("csv");
    let out = d.join("imported");
    let o = stackplay(&[
        "import-voxsim",
        s(&logs),
        "--prefix",
        "../logs/P",
        "--out",
        s(&out),
    ]);
    refused(&o, &["prefix", "not a plain name"]);
    assert!(!out.exists());
}

#[test]
fn every_shipped_object_and_scene_is_within_its_ranges() {
    let lib = stackplay::objects::ObjectLibrary::load_dir(&root().join("assets/objects"))
        .expect("shipped objects");
    assert!(lib.names().len() >= 10, "{:?}", lib.names());
    for entry in std::fs::read_dir(root().join("scenes")).expect("scenes") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "ron") {
            stackplay::scene::Scene::load(&path)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        }
    }
}
