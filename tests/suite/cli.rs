//! The command line as a user runs it: outputs, JSON keys, and bad input refused whole.

use std::path::PathBuf;

use crate::common;
use common::stackplay;

use crate::common::tmp_path as tmp;

#[test]
fn run_writes_records_and_prints_the_summary_as_json() {
    let out = tmp("cube.csv");
    let o = stackplay(&[
        "run",
        "--object",
        "cube",
        "--episodes",
        "5",
        "--seed",
        "3",
        "--quiet",
        "--json",
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).expect("one JSON object");
    for key in [
        "object",
        "episodes",
        "attempts",
        "stacked_fraction",
        "first_attempt_fraction",
        "mean_episode_reward",
    ] {
        assert!(v.get(key).is_some(), "missing {key}: {v}");
    }
    assert_eq!(v["episodes"], 5);
    let text = std::fs::read_to_string(&out).expect("records");
    let mut lines = text.lines();
    assert!(
        lines
            .next()
            .expect("header")
            .starts_with("episode,theme_type,dest_type,rot_before_x")
    );
    assert_eq!(
        lines.count() as u64,
        v["attempts"].as_u64().expect("attempts")
    );
    let _ = std::fs::remove_file(out);
}

#[test]
fn unknown_object_is_one_clear_error_and_writes_nothing() {
    let out = tmp("none.csv");
    let o = stackplay(&[
        "run",
        "--object",
        "teapot",
        "--quiet",
        "--out",
        out.to_str().expect("utf8"),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("unknown object `teapot`") && err.contains("cube"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(!out.exists());
}

#[test]
fn malformed_scene_names_file_and_place() {
    let scene = tmp("bad.ron");
    std::fs::write(&scene, "Scene(\n  name: \"x\",\n  destination: 5,\n)").expect("write");
    let o = stackplay(&[
        "run",
        "--scene",
        scene.to_str().expect("utf8"),
        "--object",
        "cube",
        "--quiet",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.ron:3:"), "{err}");
    let _ = std::fs::remove_file(scene);
}

#[test]
fn objects_lists_every_object_file() {
    let o = stackplay(&["objects"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for name in std::fs::read_dir(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("assets/objects"))
        .expect("dir")
    {
        let path = name.expect("entry").path();
        let stem = path
            .file_stem()
            .expect("stem")
            .to_string_lossy()
            .into_owned();
        assert!(text.contains(&stem), "{stem} missing from:\n{text}");
    }
}

#[test]
#[ignore = "needs the VoxSim logs: set STACKPLAY_VOXSIM (README)"]
fn a_novelty_run_that_cannot_give_a_result_is_one_line_before_any_training() {
    let ds = tmp("voxsim");
    common::imported_voxsim_logs(&ds);
    let out = tmp("novelty-out");
    for (arg, says) in [
        ("--reps=0", "0 repetitions of 500 epochs"),
        ("--threshold=NaN", "threshold NaN"),
        ("--threshold=-1", "threshold -1"),
        ("--threshold=auto:1", "calibration share 1"),
        ("--threshold=auto:0", "calibration share 0"),
        ("--until-loss=0", "training until loss 0"),
        ("--until-loss=NaN", "training until loss NaN"),
    ] {
        let o = stackplay(&[
            "novelty",
            "--dataset",
            ds.to_str().expect("utf8"),
            "--known",
            "cube,sphere",
            arg,
            "--quiet",
            "--out",
            out.to_str().expect("utf8"),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{arg} ran: {err}");
        assert!(err.contains(says) && err.lines().count() == 1, "{err}");
        assert!(!out.exists(), "{arg} wrote {}", out.display());
    }
    let _ = std::fs::remove_dir_all(ds);
}
