//! BabyVW's agent options as scene data (`reward`, `use_all_attempts`, `observation`),
//! each against a hand computation.

use std::path::{Path, PathBuf};

use crate::common::{ok, s, stackplay, tmp_dir};

/// The paper's scene with each `(line, replacement)` of `edits` made (every line must be
/// there), its objects folder made absolute, written into `dir`.
fn scene_with(dir: &Path, name: &str, edits: &[(&str, &str)]) -> PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut text = std::fs::read_to_string(root.join("scenes/paper.ron"))
        .expect("scene")
        .replace(
            "objects_dir: \"../assets/objects\",",
            &format!("objects_dir: {:?},", root.join("assets/objects")),
        );
    for (line, replacement) in edits {
        assert!(text.contains(line), "the paper scene has no `{line}`");
        text = text.replace(line, replacement);
    }
    let path = dir.join(name);
    std::fs::write(&path, text).expect("scene");
    path
}

fn run_summary(scene: &Path, object: &str) -> serde_json::Value {
    let out = ok(&[
        "run",
        "--scene",
        s(scene),
        "--object",
        object,
        "--episodes",
        "8",
        "--seed",
        "3",
        "--json",
        "--quiet",
    ]);
    serde_json::from_slice(&out).expect("json")
}

#[test]
fn use_all_attempts_keeps_going_after_a_stack_and_rewards_keeping_it() {
    let d = tmp_dir("all-attempts");
    let scene = scene_with(
        &d,
        "all.ron",
        &[("use_all_attempts: false,", "use_all_attempts: true,")],
    );
    let v = run_summary(&scene, "cube");
    // Every episode uses all 10 attempts.
    assert_eq!(v["attempts"], 80, "{v}");
    // The cube stays every time: 1000 for the stack, then (2-1)^2 * 1000 / 10 * (10 - a + 1)
    // for keeping it at attempts 2..10: 1000 + 900 + ... + 100 = 5500.
    assert_eq!(v["mean_episode_reward"].as_f64(), Some(5500.0), "{v}");
    // Off (the paper's scene), the first stack ends the episode.
    let paper = run_summary(Path::new("scenes/paper.ron"), "cube");
    assert_eq!(paper["attempts"], 8, "{paper}");
}

#[test]
fn the_reward_formula_takes_babyvws_multipliers() {
    let d = tmp_dir("reward");
    let rule = [
        ("positive_multiplier: 1000.0,", "positive_multiplier: 10.0,"),
        ("negative_multiplier: 1.0,", "negative_multiplier: 2.0,"),
        ("partial_success: 0.0,", "partial_success: 0.5,"),
        ("decay: true,", "decay: false,"),
        ("touched_destination: 10.0,", "touched_destination: 0.0,"),
    ];
    let scene = scene_with(&d, "reward.ron", &rule);
    // A stack: (2-1)(2-1) * 10, no decay.
    assert_eq!(
        run_summary(&scene, "cube")["mean_episode_reward"].as_f64(),
        Some(10.0)
    );
    // The sphere never stays: ten falls of ((1-1)-1) * 2 + 0.5 = -1.5.
    let sphere = run_summary(&scene, "sphere");
    assert_eq!(sphere["stacked_fraction"].as_f64(), Some(0.0), "{sphere}");
    assert_eq!(
        sphere["mean_episode_reward"].as_f64(),
        Some(-15.0),
        "{sphere}"
    );
}

#[test]
fn a_policy_observes_what_its_scene_says_and_only_acts_where_that_is_the_same() {
    let d = tmp_dir("observation");
    let scene = scene_with(
        &d,
        "cog.ron",
        &[(
            "observation: (height: true,",
            "observation: (height: false,",
        )],
    );
    let policy = d.join("policy");
    ok(&[
        "train",
        "--scene",
        s(&scene),
        "--preset",
        "accurate",
        "--steps",
        "120",
        "--out",
        s(&policy),
        "--quiet",
    ]);
    let meta = stackplay::agents::policy::read_meta(&policy).expect("meta");
    assert_eq!(meta.obs_dim, 2);
    let info = meta.info.stacking.expect("stacking");
    assert_eq!(info.observation, ["cog_x", "cog_z"]);
    ok(&[
        "policy-check",
        "--policy",
        s(&policy),
        "--scene",
        s(&scene),
        "--object",
        "cube",
        "--episodes",
        "3",
    ]);
    // The paper's scene observes the height too: refused, naming both layouts.
    let o = stackplay(&[
        "policy-check",
        "--policy",
        s(&policy),
        "--scene",
        "scenes/paper.ron",
        "--object",
        "cube",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("cog_x, cog_z") && err.contains("stack_height, cog_x, cog_z"),
        "{err}"
    );
}

#[test]
fn an_agent_that_observes_nothing_is_a_scene_error() {
    let d = tmp_dir("blind");
    let scene = scene_with(
        &d,
        "blind.ron",
        &[(
            "observation: (height: true, centre_of_gravity: true),",
            "observation: (height: false, centre_of_gravity: false),",
        )],
    );
    let o = stackplay(&["objects", "--scene", s(&scene)]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("must observe something"),
        "{err}"
    );
}
