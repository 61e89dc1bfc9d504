//! The physical plausibility the study rests on: with the centred policy (sigma 5), how
//! often each object of the paper's scene ends an episode stacked.

use std::path::Path;

use stackplay::agents::scripted::{Scripted, ScriptedPolicy};
use stackplay::observe::Silent;
use stackplay::scene::Scene;
use stackplay::sim::behaviour::RunSummary;
use stackplay::sim::episodes::{EnvHooks, RunSpec, run_episodes};

const EPISODES: u32 = 100;
const SEED: u64 = 2021;

fn summary(scene: &Scene, name: &str) -> RunSummary {
    let theme = scene.theme(name).expect("object").clone();
    let (optimum, n) = (scene.file.action.optimum(), scene.file.action.n);
    let kind = Scripted::Centred { sigma: 5.0 };
    let run = RunSpec {
        scene,
        theme: &theme,
        seed: SEED,
        hooks: &EnvHooks::none(),
    };
    let rows = run_episodes(
        run,
        EPISODES,
        |s| ScriptedPolicy::new(kind, optimum, n, s),
        &Silent,
    )
    .expect("run");
    let s = RunSummary::of(name, &rows, scene.file.tower.objects);
    eprintln!("{name}: {s:?}");
    s
}

#[test]
fn stackability_follows_the_papers_order() {
    let scene = Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper.ron"))
        .expect("scene");
    let cube = summary(&scene, "cube");
    let small = summary(&scene, "small_cube");
    let sphere = summary(&scene, "sphere");
    let cylinder = summary(&scene, "cylinder");
    let capsule = summary(&scene, "capsule");
    for s in [&cube, &small] {
        assert!(s.stacked_fraction >= 0.95, "{s:?}");
        assert!(s.first_attempt_fraction >= 0.90, "{s:?}");
    }
    assert!(sphere.stacked_fraction <= 0.02, "{sphere:?}");
    assert!(cylinder.stacked_fraction >= 0.60, "{cylinder:?}");
    assert!(
        (0.05..=0.50).contains(&capsule.stacked_fraction),
        "{capsule:?}"
    );
    assert!(cube.stacked_fraction >= cylinder.stacked_fraction);
    assert!(cylinder.stacked_fraction > capsule.stacked_fraction);
    assert!(capsule.stacked_fraction > sphere.stacked_fraction);
}

#[test]
fn the_later_babyvw_objects_stand_topple_or_roll_as_their_shapes_do() {
    let scene = Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper.ron"))
        .expect("scene");
    // Flat-bottomed, put down centred: they stand at once.
    for name in ["rect_prism", "cone", "pyramid"] {
        let s = summary(&scene, name);
        assert!(s.first_attempt_fraction >= 0.95, "{s:?}");
    }
    // An egg on its end topples, then stays on its side on the cube's top.
    let egg = summary(&scene, "egg");
    assert!(egg.first_attempt_fraction <= 0.1, "{egg:?}");
    assert!(egg.stacked_fraction >= 0.9, "{egg:?}");
    // The bent banana does not always stay first time, but does in most episodes.
    let banana = summary(&scene, "banana");
    assert!(
        (0.3..0.95).contains(&banana.first_attempt_fraction),
        "{banana:?}"
    );
}
