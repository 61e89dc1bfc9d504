//! Learning to stack: the paper's three policies from our own physics, and evaluation runs
//! that produce datasets whose canonical correlations show the paper's pattern.

use std::path::Path;

use stackplay::agents::stacking::{
    PolicyCheck, ScenePolicy, StackTask, TrainPlan, check_records, evaluate_objects,
};
use stackplay::agents::td3::{Algorithm, train};
use stackplay::agents::{Environment, save_trainer};
use stackplay::analysis::cca::cca_table;
use stackplay::dataset::{Dataset, DatasetObject, Provenance};
use stackplay::observe::Silent;
use stackplay::scene::Scene;
use stackplay::sim::episodes::{EnvHooks, RunSpec, run_episodes};

fn scene(name: &str) -> Scene {
    Scene::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("scenes")
            .join(name),
    )
    .expect("scene")
}

use crate::common::{Tmp, tmp_path as tmp};

/// Trains `preset` with TD3 (seed 0, the preset's 2000 steps) and saves it to a temp dir.
fn trained(scene: &Scene, preset: &str, steps: Option<u64>, seed: u64) -> Tmp {
    let plan = TrainPlan::new(scene, preset, Algorithm::Td3, steps).expect("plan");
    let mut env = StackTask::new(scene, &plan.theme);
    let trainer = train(&mut env, &plan.config, plan.steps, seed, |_| {}).expect("train");
    let dir = tmp(&format!("{preset}-{seed}-{}", plan.steps));
    save_trainer(&dir, &trainer, &plan.info(scene), false).expect("save");
    dir
}

fn check(scene: &Scene, dir: &Path, episodes: u32) -> PolicyCheck {
    let policy = ScenePolicy::load(dir, scene).expect("load");
    let theme = scene.destination.clone();
    let run = RunSpec {
        scene,
        theme: &theme,
        seed: 99,
        hooks: &EnvHooks::none(),
    };
    let rows = run_episodes(run, episodes, |s| policy.actor(s), &Silent).expect("run");
    check_records(scene, &theme.pred, &rows)
}

/// Misses and falls: attempts that did not end in a stack.
fn failures(c: &PolicyCheck) -> f64 {
    (c.attempts as f64 - c.stacked_fraction * c.episodes as f64) / c.episodes as f64
}

#[test]
fn the_three_presets_learn_what_the_paper_describes() {
    let paper = scene("paper.ron");
    let accurate_dir = trained(&paper, "accurate", None, 0);
    let accurate = check(&paper, &accurate_dir, 100);
    eprintln!("accurate: {accurate:?}");
    assert!(accurate.mean_abs_action_error <= 10.0, "{accurate:?}");
    assert!(accurate.stacked_fraction >= 0.98, "{accurate:?}");
    assert!(accurate.mean_episode_reward >= 900.0, "{accurate:?}");

    let imprecise_dir = trained(&paper, "imprecise", None, 0);
    let imprecise = check(&paper, &imprecise_dir, 100);
    eprintln!("imprecise: {imprecise:?}");
    assert!(imprecise.stacked_fraction >= 0.80, "{imprecise:?}");
    assert!(
        failures(&imprecise) > failures(&accurate),
        "imprecise {imprecise:?} vs accurate {accurate:?}"
    );

    let perturbed_scene = scene("perturbed.ron");
    let perturbed_dir = trained(&perturbed_scene, "perturbed", None, 0);
    let perturbed = check(&perturbed_scene, &perturbed_dir, 100);
    eprintln!("perturbed: {perturbed:?}");
    for m in perturbed.mean_action {
        assert!((m - 750.0).abs() <= 15.0, "{perturbed:?}");
    }
    // A policy knows its optimum: using it on another scene is refused.
    assert!(ScenePolicy::load(&perturbed_dir, &paper).is_err());

    // The paper's evaluation from our own physics, and its CCA pattern, on data where the
    // correlations are not all 1: the imprecise policy with VoxSim's observation noise (the
    // greedy accurate policy makes cube, cylinder and small cube episodes alike, 1.000).
    let voxsim = scene("voxsim.ron");
    let noisy_dir = trained(&voxsim, "imprecise", None, 0);
    let policy = ScenePolicy::load(&noisy_dir, &voxsim).expect("load");
    let objects: Vec<_> = voxsim
        .file
        .themes
        .iter()
        .map(|n| voxsim.theme(n).expect("theme").clone())
        .collect();
    let runs = evaluate_objects(
        &voxsim,
        &policy,
        &objects,
        1000,
        0,
        &EnvHooks::none(),
        &Silent,
    )
    .expect("eval");
    let parts = objects
        .iter()
        .zip(runs)
        .map(|(o, rows)| DatasetObject::new(o.pred.clone(), o.type_id, rows))
        .collect();
    let ds_dir = tmp("imprecise-eval");
    let ds = Dataset::create(&ds_dir, Provenance::default(), parts).expect("dataset");
    let t = cca_table(&ds, 1000, 1).expect("cca");
    let at = |a: &str, b: &str| {
        let i = t.objects.iter().position(|o| o == a).expect("a");
        let j = t.objects.iter().position(|o| o == b).expect("b");
        t.first[i][j]
    };
    eprintln!("cca {:?}: {:?}", t.objects, t.first);
    assert!(
        at("cube", "cylinder") < 0.999,
        "the pattern is asserted on correlations below 1: {:?}",
        t.first
    );
    let cube_row: Vec<f64> = ["sphere", "cylinder", "capsule", "small_cube"]
        .iter()
        .map(|o| at("cube", o))
        .collect();
    let second_highest = {
        let mut v = cube_row.clone();
        v.sort_by(|a, b| b.total_cmp(a));
        v[1]
    };
    assert!(
        at("cube", "cylinder") >= second_highest && at("cube", "small_cube") >= second_highest,
        "{cube_row:?}"
    );
    assert!(
        at("cube", "sphere") <= cube_row.iter().copied().fold(f64::INFINITY, f64::min),
        "{cube_row:?}"
    );
    for o in ["cube", "cylinder", "small_cube"] {
        assert!(at("sphere", "capsule") >= at("sphere", o), "sphere row");
    }
    let _ = std::fs::remove_dir_all(noisy_dir);
    for d in [accurate_dir, imprecise_dir, perturbed_dir, ds_dir] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn same_seed_same_weights_and_same_dataset() {
    let paper = scene("paper.ron");
    let a = trained(&paper, "accurate", Some(300), 5);
    let weights = |d: &Path| std::fs::read(d.join("weights.safetensors")).expect("weights");
    let wa = weights(&a);
    let b = trained(&paper, "accurate", Some(300), 5);
    assert_eq!(wa, weights(&b), "same seed, other weights");
    let c = trained(&paper, "accurate", Some(300), 6);
    assert_ne!(wa, weights(&c), "another seed gave the same weights");
    let eval = |dir: &Path, out: &str| {
        let policy = ScenePolicy::load(dir, &paper).expect("load");
        let objects = vec![paper.theme("capsule").expect("capsule").clone()];
        let runs = evaluate_objects(
            &paper,
            &policy,
            &objects,
            200,
            3,
            &EnvHooks::none(),
            &Silent,
        )
        .expect("eval");
        let path = tmp(out);
        let parts = vec![DatasetObject::new(
            "capsule",
            objects[0].type_id,
            runs.into_iter().next().expect("one"),
        )];
        Dataset::create(&path, Provenance::default(), parts).expect("dataset");
        let bytes = std::fs::read(path.join("capsule.csv")).expect("csv");
        let _ = std::fs::remove_dir_all(&path);
        bytes
    };
    assert_eq!(eval(&a, "da"), eval(&b, "db"));
    let env = StackTask::new(&paper, paper.theme("cube").expect("cube"));
    assert_eq!((env.obs_dim(), env.act_dim()), (3, 2));
    for d in [a, b, c] {
        let _ = std::fs::remove_dir_all(d);
    }
}

/// The greedy actions of the policy in `dir` on a grid of observations.
fn greedy(dir: &Path) -> Vec<Vec<f32>> {
    let p = stackplay::agents::policy::load_policy(dir, 3, 2).expect("policy");
    [[0.5, 0.0, 0.0], [1.0, 0.3, -0.2], [0.5, -0.8, 0.6]]
        .iter()
        .map(|o| p.act(o).expect("act"))
        .collect()
}

#[test]
fn init_from_starts_with_the_parents_networks_and_names_it() {
    let root = tmp("init-from");
    std::fs::create_dir_all(&root).expect("dir");
    let (parent, child, resumed) = (root.join("parent"), root.join("child"), root.join("r"));
    let train = |extra: &[&str]| {
        let mut args = vec!["train", "--preset", "accurate", "--quiet", "--json"];
        args.extend_from_slice(extra);
        crate::common::stackplay(&args)
    };
    assert!(
        train(&["--steps", "150", "--out", crate::common::s(&parent)])
            .status
            .success()
    );
    // 50 steps on another scene: fewer than TD3's 100 learning-start steps, so no update yet.
    let o = train(&[
        "--scene",
        "scenes/voxsim.ron",
        "--steps",
        "50",
        "--seed",
        "4",
        "--init-from",
        crate::common::s(&parent),
        "--out",
        crate::common::s(&child),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(greedy(&child), greedy(&parent));
    let meta = stackplay::agents::policy::read_meta(&child).expect("meta");
    let info = meta.info.stacking.expect("stacking");
    let p = info.parent.expect("the child names its parent");
    assert_eq!(
        (
            p.dir.as_str(),
            p.scene_name.as_str(),
            p.steps,
            info.scene_name.as_str()
        ),
        (crate::common::s(&parent), "paper", 150, "voxsim")
    );
    assert_eq!(info.observation, ["stack_height", "cog_x", "cog_z"]);
    // A parent that observes something else is refused, naming both layouts.
    let json = parent.join("policy.json");
    let text = std::fs::read_to_string(&json).expect("json");
    let other = text.replace("\"cog_z\"", "\"cog_y\"");
    assert_ne!(other, text, "policy.json lists the observation");
    std::fs::write(&json, other).expect("write");
    let o = train(&[
        "--steps",
        "50",
        "--init-from",
        crate::common::s(&parent),
        "--out",
        crate::common::s(&resumed),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("cog_y") && err.contains("cog_z"),
        "{err}"
    );
    assert!(
        !resumed.exists(),
        "a refused fine-tuning wrote {}",
        resumed.display()
    );
}
