//! Objects beyond the paper's five: shapes built from data (an egg, a mesh split into
//! convex parts), each usable by every command with no code of its own.

use std::path::{Path, PathBuf};

use stackplay::objects::{ObjectLibrary, Shape, load_object};
use stackplay::sim::geometry::local_aabb;

use crate::common::{ok, s, stackplay, tmp_dir};

/// A U-shaped block (3 x 2 units, a 1 x 1 notch from the top), `depth` units deep: a
/// closed, concave mesh whose triangles turn counter-clockwise seen from outside.
fn u_block_obj(depth: f32) -> String {
    let outline = [
        (0.0, 0.0),
        (3.0, 0.0),
        (3.0, 2.0),
        (2.0, 2.0),
        (2.0, 1.0),
        (1.0, 1.0),
        (1.0, 2.0),
        (0.0, 2.0),
    ];
    let mut obj = String::new();
    for z in [0.0, depth] {
        for (x, y) in outline {
            obj += &format!("v {x} {y} {z}\n");
        }
    }
    // The outline as six counter-clockwise triangles (1-based vertices of the back face).
    let face = [
        [1, 6, 7],
        [1, 7, 8],
        [1, 2, 5],
        [1, 5, 6],
        [2, 3, 4],
        [2, 4, 5],
    ];
    for [a, b, c] in face {
        obj += &format!("f {} {} {}\n", a + 8, b + 8, c + 8);
        obj += &format!("f {a} {c} {b}\n");
    }
    for i in 0..8 {
        let (a, b) = (i + 1, (i + 1) % 8 + 1);
        obj += &format!("f {a} {b} {}\nf {a} {} {}\n", b + 8, b + 8, a + 8);
    }
    obj
}

/// A folder with the shipped cube, a U block from `u.obj` (2 cm units), and a copy of the
/// paper's scene that uses them.
fn u_block_world(dir: &Path) -> PathBuf {
    let u_block = r#"Object(pred: "u_block", type_id: 42, head: "rectangular_prism", rotat_sym: [],
    concavity: Concave, embodiment: (movable: true),
    shape: Mesh(file: "u.obj", scale: 0.02, decomposition: (resolution: 48, concavity: 0.005, max_parts: 8)),
    material: (density: 2.0, friction: 0.5, restitution: 0.0))"#;
    let files = [
        ("u.obj", u_block_obj(1.0)),
        ("u_block.ron", u_block.to_owned()),
    ];
    let scene = ("u.ron", "\"cube\", \"u_block\"");
    crate::common::local_world(dir, &files, scene, |t| t)
}

#[test]
fn a_concave_mesh_written_beside_its_object_file_is_split_and_stacked() {
    let d = tmp_dir("mesh");
    let scene = u_block_world(&d);
    let def = load_object(&d.join("objects/u_block.ron")).expect("mesh object");
    let Shape::Mesh { data, .. } = &def.shape else {
        panic!("not a mesh: {:?}", def.shape);
    };
    assert_eq!((data.vertices.len(), data.triangles.len()), (16, 28));
    // The notch makes the block concave: one convex hull would fill it in.
    assert!(data.parts.len() >= 2, "{} parts", data.parts.len());
    // Extents are the mesh's, scaled: 6 x 4 x 2 cm, from the origin.
    let (lo, hi) = local_aabb(&def.shape);
    assert!(lo.abs().max_element() < 1e-6, "{lo}");
    assert!(
        (hi - bevy::math::Vec3::new(0.06, 0.04, 0.02))
            .abs()
            .max_element()
            < 1e-6
    );
    let out = ok(&[
        "run",
        "--scene",
        s(&scene),
        "--object",
        "u_block",
        "--episodes",
        "20",
        "--seed",
        "7",
        "--json",
        "--quiet",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&out).expect("json");
    assert_eq!(v["episodes"], 20);
    // Put down centred on its flat bottom it stands, as a box would.
    assert!(
        v["first_attempt_fraction"].as_f64().expect("fraction") >= 0.9,
        "{v}"
    );
}

#[test]
fn a_missing_mesh_file_is_one_line_naming_it() {
    let d = tmp_dir("nomesh");
    let scene = u_block_world(&d);
    std::fs::remove_file(d.join("objects/u.obj")).expect("remove");
    let o = stackplay(&["objects", "--scene", s(&scene)]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("u_block.ron") && err.contains("u.obj") && err.trim().lines().count() == 1,
        "{err}"
    );
}

#[test]
fn the_shipped_later_objects_load_with_their_babyvw_type_ids() {
    let lib =
        ObjectLibrary::load_dir(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/objects"))
            .expect("objects");
    for (name, id) in [
        ("egg", 5),
        ("rect_prism", 6),
        ("cone", 7),
        ("pyramid", 8),
        ("banana", 9),
    ] {
        assert_eq!(lib.get(name).expect(name).type_id, id, "{name}");
    }
    let Shape::Mesh { data, .. } = &lib.get("banana").expect("banana").shape else {
        panic!("the banana is a mesh");
    };
    assert!(data.parts.len() >= 3, "a bent banana needs several parts");
}

#[test]
fn the_later_objects_go_through_eval_cca_and_novelty_with_no_code_of_their_own() {
    let d = tmp_dir("later-study");
    let (policy, ds) = (d.join("policy"), d.join("ds"));
    ok(&[
        "train",
        "--preset",
        "accurate",
        "--steps",
        "150",
        "--out",
        s(&policy),
        "--quiet",
    ]);
    ok(&[
        "eval",
        "--policy",
        s(&policy),
        "--objects",
        "cube,egg,cone,banana",
        "--steps",
        "1000",
        "--out",
        s(&ds),
        "--quiet",
    ]);
    let cca: serde_json::Value =
        serde_json::from_slice(&ok(&["cca", "--dataset", s(&ds), "--json"])).expect("cca json");
    let text = cca.to_string();
    for name in ["egg", "cone", "banana"] {
        assert!(
            text.contains(name),
            "{name} missing from the CCA table: {text}"
        );
    }
    let v: serde_json::Value = serde_json::from_slice(&ok(&[
        "novelty",
        "--dataset",
        s(&ds),
        "--known",
        "cube,egg",
        "--reps",
        "1",
        "--epochs",
        "20",
        "--json",
        "--quiet",
    ]))
    .expect("novelty json");
    let candidates = &v["experiments"][0]["candidates"];
    for name in ["cone", "banana"] {
        assert_eq!(candidates[name]["truth"], "novel", "{name}: {candidates}");
        assert_eq!(
            candidates[name]["verdicts"].as_array().map(Vec::len),
            Some(1)
        );
    }
}

#[test]
fn an_open_or_inside_out_mesh_is_one_line_not_a_crash() {
    let d = tmp_dir("badmesh");
    let scene = u_block_world(&d);
    let obj = u_block_obj(1.0);
    let open: String = obj
        .lines()
        .filter(|l| *l != "f 9 14 15")
        .map(|l| format!("{l}\n"))
        .collect();
    assert_ne!(open, obj, "the face to drop is in the mesh");
    let flipped: String = obj
        .lines()
        .map(|l| match l.strip_prefix("f ") {
            Some(f) => {
                let v: Vec<&str> = f.split(' ').collect();
                format!("f {} {} {}\n", v[0], v[2], v[1])
            }
            None => format!("{l}\n"),
        })
        .collect();
    for (text, expect) in [(open, "not closed"), (flipped, "counter-clockwise")] {
        std::fs::write(d.join("objects/u.obj"), text).expect("mesh");
        let o = stackplay(&["objects", "--scene", s(&scene)]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(expect),
            "{expect}: {err}"
        );
        assert_eq!(err.trim().lines().count(), 1, "{err}");
    }
}
