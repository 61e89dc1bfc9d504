//! Our own physics tells the paper's story, on a run CI can afford: with VoxSim's noise
//! (`scenes/voxsim.ron`) and the robust novelty rule, a small cube is a known cube, a
//! capsule and a cylinder are novel; on the judged scene (`scenes/voxsim-judged.ron`) the
//! same with the accurate policy, and with an imprecise one whose actions spread as those
//! of VoxSim's logs. And the behavioural fingerprint, with its bad input refused. (The
//! remedy for a uniform known class is tested on hand-made classes in
//! `src/novelty/detect.rs`.)

use std::path::{Path, PathBuf};

use crate::common;
use common::{ok, s, stackplay};

use crate::common::tmp_dir as tmp;

/// The `preset` policy's evaluation of `steps` timesteps per object on `scene`.
fn policy_eval(dir: &Path, preset: &str, scene: &str, steps: &str) -> PathBuf {
    let (pol, ds) = (dir.join(preset), dir.join(format!("{preset}-eval")));
    let common = ["--quiet", "--scene", scene];
    ok(&[
        &["train", "--preset", preset, "--out", s(&pol)],
        &common[..],
    ]
    .concat());
    let eval = [
        "eval",
        "--policy",
        s(&pol),
        "--steps",
        steps,
        "--out",
        s(&ds),
    ];
    ok(&[&eval[..], &common[..]].concat());
    ds
}

/// The imprecise policy's evaluation of `steps` timesteps per object on `scene`.
fn imprecise_eval(dir: &Path, scene: &str, steps: &str) -> PathBuf {
    policy_eval(dir, "imprecise", scene, steps)
}

/// Accuracy per candidate object of experiment `name` (known classes `known`).
fn accuracies(ds: &Path, name: &str, known: &str, protocol: &str) -> serde_json::Value {
    accuracies_with(ds, name, known, protocol, &[])
}

/// As [`accuracies`], with `extra` arguments (e.g. `--features no-voxml`).
fn accuracies_with(
    ds: &Path,
    name: &str,
    known: &str,
    protocol: &str,
    extra: &[&str],
) -> serde_json::Value {
    let args = [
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
    ];
    let out = ok(&[&args[..], extra].concat());
    let v: serde_json::Value = serde_json::from_slice(&out).expect("JSON");
    v["experiments"][0].clone()
}

fn acc(e: &serde_json::Value, object: &str) -> f64 {
    e["candidates"][object]["accuracy"]
        .as_f64()
        .expect("accuracy")
}

/// Experiment A (robust, 3 repetitions, with `extra` arguments) on `ds`, checked for the
/// paper's findings: the small cube known, the capsule and the cylinder novel.
fn paper_findings_in_a(ds: &Path, extra: &[&str]) -> serde_json::Value {
    let a = accuracies_with(ds, "A", "cube,sphere", "robust", extra);
    assert!(
        acc(&a, "small_cube") >= 2.0 / 3.0,
        "small cube not known: {a}"
    );
    assert_eq!(acc(&a, "capsule"), 1.0, "capsule not novel: {a}");
    assert!(acc(&a, "cylinder") >= 2.0 / 3.0, "cylinder not novel: {a}");
    a
}

#[test]
fn with_voxsim_noise_the_robust_rule_finds_the_small_cube_known_and_the_others_novel() {
    let dir = tmp("noise");
    let ds = imprecise_eval(&dir, "scenes/voxsim.ron", "1000");
    let a = paper_findings_in_a(&ds, &[]);
    // the robust protocol reports degenerate known classes whenever it meets one (here the
    // sphere, every episode ten misses, in some repetitions); the key is always there
    assert!(a["degenerate"].is_array(), "{a}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn with_voxsim_judging_imitated_an_accurate_policy_tells_the_cylinder_from_the_cube() {
    // On `voxsim.ron` the accurate policy stacks the cylinder first time like a cube and
    // it is found known; the attempts after a misfire (the drag) are where the two differ.
    let dir = tmp("judged");
    let ds = policy_eval(&dir, "accurate", "scenes/voxsim-judged.ron", "1000");
    // each classifier trained until a mean loss of 0.001, as `stackplay paper` trains them
    // (with 500 epochs the capsule's D in A's first repetition is 12.5, below T)
    let until = ["--until-loss", "0.001"];
    paper_findings_in_a(&ds, &until);
    // with the capsule known as well, the cylinder is still novel: the embedding of a
    // classifier trained in the notebooks' order keeps it apart from the cube
    let c = accuracies_with(&ds, "C", "cube,sphere,capsule", "robust", &until);
    assert!(acc(&c, "cylinder") >= 2.0 / 3.0, "cylinder not novel: {c}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Experiment `name` with 3 repetitions of `epochs` epochs on `ds`, as JSON.
fn short_experiment(
    ds: &Path,
    name: &str,
    known: &str,
    protocol: &str,
    epochs: &str,
) -> serde_json::Value {
    accuracies_with(ds, name, known, protocol, &["--epochs", epochs])
}

#[test]
#[ignore = "needs the VoxSim logs: set STACKPLAY_VOXSIM (README)"]
fn the_robust_protocol_differs_from_the_reference_only_against_a_degenerate_class() {
    let dir = tmp("robust-vs-reference");
    let logs = dir.join("voxsim");
    common::imported_voxsim_logs(&logs);
    // B: no known class is degenerate, so every verdict and every D is the reference's
    let (rob, re) = (
        short_experiment(&logs, "B", "cube,sphere,cylinder", "robust", "40"),
        short_experiment(&logs, "B", "cube,sphere,cylinder", "reference", "40"),
    );
    assert_eq!(rob["degenerate"], serde_json::json!([]), "{rob}");
    assert_eq!(rob["candidates"], re["candidates"]);
    assert_eq!(rob["dev_accuracy_per_rep"], re["dev_accuracy_per_rep"]);
    // A, trained as the notebooks train (500 epochs): the sphere (every episode ten
    // misses) is degenerate; the reference's D against it is undefined (an infinite outlier
    // ratio), the robust one's a number
    let (rob, re) = (
        short_experiment(&logs, "A", "cube,sphere", "robust", "500"),
        short_experiment(&logs, "A", "cube,sphere", "reference", "500"),
    );
    assert_eq!(rob["degenerate"], serde_json::json!(["sphere"]), "{rob}");
    assert_eq!(re["degenerate"], rob["degenerate"]);
    let d = |v: &serde_json::Value| v["candidates"]["capsule"]["dissimilarity"].clone();
    assert!(
        d(&re)
            .as_array()
            .is_some_and(|a| a.iter().any(|x| x.is_null())),
        "{re}"
    );
    assert!(
        d(&rob)
            .as_array()
            .is_some_and(|a| a.iter().all(|x| x.is_number())),
        "{rob}"
    );
    assert_eq!(rob["candidates"]["cylinder"], re["candidates"]["cylinder"]);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The spread of the cube's actions, `sqrt(sd_x^2 + sd_z^2)`, in a fingerprint's objects.
fn cube_action_spread(objects: &serde_json::Value) -> f64 {
    let sd = |axis: &str| {
        objects["cube"]["features"][axis]["sd"]
            .as_f64()
            .expect("sd")
    };
    sd("action_x").hypot(sd("action_z"))
}

#[test]
#[ignore = "needs the VoxSim logs: set STACKPLAY_VOXSIM (README)"]
fn on_the_judged_scene_the_imprecise_policy_acts_as_voxsims_and_tells_the_paper_story() {
    let dir = tmp("judged-imprecise");
    let ds = imprecise_eval(&dir, "scenes/voxsim-judged.ron", "1000");
    // its tremor spreads the cube's actions as VoxSim's imprecise policy did (13.4 and 10.1
    // units, 16.7 together): the accurate policy's alone spread about 5, with a 30-unit
    // tremor 43
    let logs = dir.join("voxsim");
    common::imported_voxsim_logs(&logs);
    let fp = ok(&[
        "fingerprint",
        "--dataset",
        s(&ds),
        "--reference",
        s(&logs),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&fp).expect("JSON");
    let (ours, theirs) = (
        cube_action_spread(&v["objects"]),
        cube_action_spread(&v["reference"]),
    );
    assert!(
        (ours / theirs - 1.0).abs() < 0.15,
        "cube actions spread {ours:.1} units, VoxSim's {theirs:.1}"
    );
    // the cells that a 30-unit tremor lost: the small cube known where the cube and the
    // cylinder are both known without the VoxML features (H), the cylinder novel in C
    let known = "cube,sphere,cylinder,capsule";
    let h = accuracies_with(&ds, "H", known, "robust", &["--features", "no-voxml"]);
    assert_eq!(acc(&h, "small_cube"), 1.0, "small cube not known: {h}");
    let c = accuracies(&ds, "C", "cube,sphere,capsule", "robust");
    assert!(acc(&c, "cylinder") >= 2.0 / 3.0, "cylinder not novel: {c}");
    paper_findings_in_a(&ds, &[]);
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
        s(&dir.join("imprecise")),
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

/// The width of the cube destination (`assets/objects/cube.ron`), metres.
const DEST_WIDTH: f64 = 0.1;

/// `scenes/voxsim-judged.ron` with its misfires raised to `misfire` and `start_asleep` as
/// given, readable from anywhere.
fn judged_scene(dir: &Path, misfire: f64, asleep: bool) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("scenes/voxsim-judged.ron")).expect("scene");
    let (objects, rate, rest) = (
        "\"../assets/objects\"",
        "voxsim_misfire: 0.195",
        "start_asleep: true",
    );
    assert!(text.contains(objects) && text.contains(rate) && text.contains(rest));
    let text = text
        .replace(objects, &format!("{:?}", root.join("assets/objects")))
        .replace(rate, &format!("voxsim_misfire: {misfire}"))
        .replace(rest, &format!("start_asleep: {asleep}"));
    let path = dir.join(format!("judged-{asleep}.ron"));
    std::fs::write(&path, text).expect("write scene");
    path
}

/// A run's rows, each a map from column name to value.
fn rows(path: &Path) -> Vec<std::collections::HashMap<String, f64>> {
    csv::Reader::from_path(path)
        .expect("records")
        .deserialize()
        .collect::<Result<_, _>>()
        .expect("numeric rows")
}

/// Where a row's theme was released, off the point its action chose, in destination widths.
fn release_off_choice(r: &std::collections::HashMap<String, f64>) -> [f64; 2] {
    [
        r["obs_cog_x"] - (r["action_x"] - 500.0) / 100.0,
        r["obs_cog_z"] - (r["action_z"] - 500.0) / 100.0,
    ]
}

#[test]
fn after_a_misfire_the_next_release_falls_short_toward_the_missed_theme() {
    let dir = tmp("drag");
    let out = dir.join("cube.csv");
    let scene = judged_scene(&dir, 0.5, true);
    let args = ["run", "--scene", s(&scene), "--object", "cube"];
    ok(&[
        &args[..],
        &[
            "--episodes",
            "100",
            "--seed",
            "7",
            "--quiet",
            "--out",
            s(&out),
        ],
    ]
    .concat());
    let rows = rows(&out);
    let (mut dragged, mut misfires) = (Vec::new(), 0);
    for (i, r) in rows.iter().enumerate() {
        let missed = r["reward"] == -1.0;
        if missed {
            // a misfire: set down unpushed, scored missed
            assert_eq!((r["jitter_x"], r["jitter_z"]), (0.0, 0.0), "row {i}");
            misfires += 1;
        }
        let prev = i.checked_sub(1).map(|p| &rows[p]);
        let d = release_off_choice(r);
        match prev.filter(|p| p["episode"] == r["episode"] && p["reward"] == -1.0) {
            Some(p) => {
                let axis = usize::from(d[1].abs() > d[0].abs());
                assert!(
                    d[1 - axis].abs() < 1e-3,
                    "row {i}: dragged off its axis {d:?}"
                );
                let lies = [p["centre_after_x"], p["centre_after_z"]][axis] / DEST_WIDTH;
                let chosen = (r[["action_x", "action_z"][axis]] - 500.0) / 100.0;
                assert_eq!(
                    d[axis].signum(),
                    (lies - chosen).signum(),
                    "row {i}: wrong side"
                );
                dragged.push(d[axis].abs());
            }
            None => assert!(d[0].abs() < 1e-4 && d[1].abs() < 1e-4, "row {i}: {d:?}"),
        }
    }
    let share = f64::from(misfires) / rows.len() as f64;
    assert!(
        (0.35..0.65).contains(&share),
        "misfires {misfires} of {}",
        rows.len()
    );
    assert!(
        dragged.len() >= 30,
        "only {} attempts after a misfire",
        dragged.len()
    );
    let (lo, hi) = dragged
        .iter()
        .fold((f64::MAX, 0.0f64), |(l, h), &v| (l.min(v), h.max(v)));
    // the scene's drag range (0.2, 0.55), filled: a constant or unscaled draw fails
    assert!(
        lo >= 0.2 - 1e-3 && hi <= 0.55 + 1e-3,
        "drag outside its range: {lo}..{hi}"
    );
    assert!(
        lo < 0.27 && hi > 0.48,
        "drag does not fill its range: {lo}..{hi}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The first attempt of each episode: where the theme starts.
fn first_attempts(rows: &[std::collections::HashMap<String, f64>]) -> Vec<[f64; 4]> {
    let starts = rows.iter().enumerate().filter(|(i, r)| {
        i.checked_sub(1)
            .is_none_or(|p| rows[p]["episode"] != r["episode"])
    });
    let rot = [
        "rot_before_x",
        "rot_before_y",
        "rot_before_z",
        "tilt_before",
    ];
    starts.map(|(_, r)| rot.map(|k| r[k])).collect()
}

#[test]
fn a_theme_started_asleep_meets_its_first_attempt_exactly_upright() {
    let dir = tmp("asleep");
    for asleep in [true, false] {
        let (scene, out) = (
            judged_scene(&dir, 0.195, asleep),
            dir.join(format!("{asleep}.csv")),
        );
        let args = [
            "run",
            "--scene",
            s(&scene),
            "--object",
            "cylinder",
            "--quiet",
        ];
        ok(&[
            &args[..],
            &["--episodes", "20", "--seed", "3", "--out", s(&out)],
        ]
        .concat());
        let firsts = first_attempts(&rows(&out));
        assert_eq!(firsts.len(), 20);
        for rot in firsts {
            if asleep {
                assert!(rot.iter().all(|v| *v == 0.0), "asleep but turned: {rot:?}");
            } else {
                // dropped the place gap onto the ground, it settles with the solver's tilt
                assert!(rot[3] > 1e-4, "settled without a tilt: {rot:?}");
            }
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
