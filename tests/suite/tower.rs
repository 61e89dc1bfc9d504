//! Towers of N objects (BabyVW's `numInteractableObjs` with `destSelectionMethod:
//! Highest`): `scenes/tower3.ron` builds three-cube towers, each attempt aimed from the
//! tower's top; the record rows carry the tower's height; the run's table says how often
//! each height was reached; the reward follows BabyVW's formula for three objects.

use std::path::Path;

use stackplay::agents::scripted::{Scripted, ScriptedPolicy};
use stackplay::dataset::record::EpisodeRecord;
use stackplay::observe::Silent;
use stackplay::scene::Scene;
use stackplay::sim::episodes::{EnvHooks, RunSpec, StackEnv, run_episodes};

use crate::common::{ok, s, tmp_dir};

fn tower3() -> Scene {
    Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/tower3.ron")).expect("scene")
}

/// The episodes of `rows`, each as its rows.
fn episodes(rows: &[EpisodeRecord]) -> Vec<Vec<EpisodeRecord>> {
    let mut out: Vec<Vec<EpisodeRecord>> = Vec::new();
    for r in rows {
        match out.last_mut() {
            Some(e) if e[0].episode == r.episode => e.push(*r),
            _ => out.push(vec![*r]),
        }
    }
    out
}

#[test]
fn centred_cubes_build_three_cube_towers_and_the_rows_carry_the_heights() {
    let scene = tower3();
    let theme = scene.theme("cube").expect("cube").clone();
    let (optimum, n) = (scene.file.action.optimum(), scene.file.action.n);
    let run = RunSpec {
        scene: &scene,
        theme: &theme,
        seed: 11,
        hooks: &EnvHooks::none(),
    };
    let centred = Scripted::Centred { sigma: 5.0 };
    let rows = run_episodes(
        run,
        30,
        |s| ScriptedPolicy::new(centred, optimum, n, s),
        &Silent,
    )
    .expect("run");
    let eps = episodes(&rows);
    assert_eq!(eps.len(), 30);
    let mut full = 0;
    for e in &eps {
        let heights: Vec<f64> = e.iter().map(|r| r.observation[0]).collect();
        assert!(
            heights.iter().all(|h| [1.0, 2.0, 3.0].contains(h)),
            "{heights:?}"
        );
        // The episode ends at its full tower, not before (or at its last attempt).
        let last = *heights.last().expect("a row");
        assert!(last == 3.0 || e.len() == 10, "{heights:?}");
        assert!(
            heights[..heights.len() - 1].iter().all(|h| *h < 3.0),
            "{heights:?}"
        );
        full += usize::from(last == 3.0);
        if heights == [2.0, 3.0] {
            // BabyVW's formula by hand, 3 objects, 10 attempts: 1 -> 2 at attempt 1 is
            // (2-1)(2-1) * 1000 = 1000; 2 -> 3 at attempt 2 is (3-2)(3-1) * 1000 / 10 * 9.
            assert_eq!([e[0].reward, e[1].reward], [1000.0, 1800.0]);
            assert_eq!(e[1].cum_reward, 2800.0);
        }
    }
    assert!(
        full >= 27,
        "only {full} of 30 episodes built a tower of three"
    );
    assert!(
        eps.iter()
            .any(|e| e.len() == 2 && e[1].observation[0] == 3.0),
        "no tower built in two attempts"
    );
}

#[test]
fn each_attempt_aims_from_the_towers_top() {
    // The same off-centre action, +20 units (0.2 widths) in x, every time: the second cube
    // lands 0.2 widths off the first, the third 0.2 widths off the second, 0.4 off the
    // base. The observation's centre of gravity is relative to the attempt's destination:
    // 0.2 both times, and the third cube's centre lies at 0.4 widths.
    let scene = tower3();
    let theme = scene.theme("cube").expect("cube").clone();
    let mut env = StackEnv::new(&scene, &theme);
    env.reset(3);
    let action = [520.0, 500.0];
    let first = env.step(action).expect("step");
    let second = env.step(action).expect("step");
    let width = 0.1;
    assert_eq!(first.obs[0], 2.0);
    assert_eq!(second.obs[0], 3.0);
    assert!(second.done, "a full tower ends the episode");
    assert!(
        !first.terminated && second.terminated,
        "only the full tower completes it"
    );
    for step in [&first, &second] {
        assert!((step.obs[1] - 0.2).abs() < 1e-4, "{:?}", step.obs);
        assert!(step.obs[2].abs() < 1e-4, "{:?}", step.obs);
    }
    let x = second.record.centre_after[0] / width;
    assert!(
        (x - 0.4).abs() < 0.02,
        "the third cube's centre at {x} widths"
    );
    let y = second.record.centre_after[1];
    assert!(
        (y - 0.25).abs() < 0.002,
        "the third cube's centre at height {y}"
    );
}

#[test]
fn a_learner_sees_the_full_tower_as_terminal_not_the_first_stack() {
    use stackplay::agents::Environment;
    let scene = tower3();
    let theme = scene.theme("cube").expect("cube").clone();
    let mut task = stackplay::agents::stacking::StackTask::new(&scene, &theme);
    task.reset(3);
    // (520, 500) in [0, 1000]^2 is (0.04, 0) in [-1, 1]^2.
    let first = task.step(&[0.04, 0.0]).expect("step");
    let second = task.step(&[0.04, 0.0]).expect("step");
    assert_eq!((first.terminated, first.truncated), (false, false));
    assert_eq!((second.terminated, second.truncated), (true, false));
    // Heights 2 and 3 scaled as 2(h - 1.5).
    assert_eq!((first.obs[0], second.obs[0]), (1.0, 3.0));
}

#[test]
fn run_reports_how_often_each_height_was_reached() {
    let run = |extra: &[&str]| {
        let mut args = vec!["run", "--scene", "scenes/tower3.ron", "--object", "cube"];
        args.extend([
            "--policy",
            "centred",
            "--episodes",
            "10",
            "--seed",
            "4",
            "--quiet",
        ]);
        args.extend(extra);
        ok(&args)
    };
    let text = String::from_utf8_lossy(&run(&[])).into_owned();
    assert!(text.contains("towers reached: 2 objects "), "{text}");
    assert!(text.contains(", 3 objects "), "{text}");
    let json = run(&["--json"]);
    let v: serde_json::Value = serde_json::from_slice(&json).expect("json");
    let towers = v["towers"].as_array().expect("towers");
    assert_eq!(towers.len(), 2, "{v}");
    assert_eq!(towers[0]["height"], 2);
    assert_eq!(towers[1]["height"], 3);
    let reached = |i: usize| towers[i]["fraction"].as_f64().expect("fraction");
    assert!(reached(0) >= reached(1) && reached(1) >= 0.8, "{v}");
    // The paper's scene has no tower past two: the JSON has no `towers`.
    let paper = ok(&[
        "run",
        "--object",
        "cube",
        "--episodes",
        "3",
        "--json",
        "--quiet",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&paper).expect("json");
    assert!(v.get("towers").is_none(), "{v}");
}

#[test]
fn a_tower_scene_refuses_too_few_objects_and_one_fixed_destination() {
    let d = tmp_dir("tower-bad");
    let text =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/tower3.ron"))
            .expect("scene")
            .replace(
                "objects_dir: \"../assets/objects\",",
                &format!(
                    "objects_dir: {:?},",
                    Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/objects")
                ),
            );
    for (edit, message) in [
        ("tower: (objects: 1, destination: Highest)", "tower.objects"),
        (
            "tower: (objects: 3, destination: Consistent)",
            "must be `Highest`",
        ),
    ] {
        let path = d.join("bad.ron");
        let edited = text.replace("tower: (objects: 3, destination: Highest)", edit);
        std::fs::write(&path, edited).expect("write");
        let o = crate::common::stackplay(&[
            "run",
            "--scene",
            s(&path),
            "--object",
            "cube",
            "--episodes",
            "1",
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{err}");
        assert!(err.contains(message), "{err}");
    }
}

#[test]
fn the_tower3_preset_learns_to_build_three_cube_towers() {
    use stackplay::agents::stacking::{ScenePolicy, StackTask, TrainPlan, check_records};
    use stackplay::agents::td3::{Algorithm, train};
    let scene = tower3();
    let plan = TrainPlan::new(&scene, "tower3", Algorithm::Td3, None).expect("plan");
    assert_eq!((plan.steps, plan.theme.pred.as_str()), (2000, "cube"));
    let mut env = StackTask::new(&scene, &plan.theme);
    let trainer = train(&mut env, &plan.config, plan.steps, 0, |_| {}).expect("train");
    let dir = tmp_dir("tower3-policy");
    stackplay::agents::save_trainer(&dir, &trainer, &plan.info(&scene), false).expect("save");
    let policy = ScenePolicy::load(&dir, &scene).expect("load");
    let run = RunSpec {
        scene: &scene,
        theme: &plan.theme,
        seed: 99,
        hooks: &EnvHooks::none(),
    };
    let rows = run_episodes(run, 100, |s| policy.actor(s), &Silent).expect("run");
    let check = check_records(&scene, "cube", &rows);
    eprintln!("tower3: {check:?}");
    let three = check
        .towers
        .iter()
        .find(|t| t.height == 3)
        .expect("a tower of three");
    assert!(three.fraction >= 0.8, "{check:?}");
    // Near each surface's centre (seed 0 reaches about 1 unit, a hundredth of a width).
    assert!(check.mean_abs_action_error <= 10.0, "{check:?}");
}
