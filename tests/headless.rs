//! The plugin runs in a bare App with `MinimalPlugins`: no window, no GPU.

use bevy::prelude::*;
use stackplay::scene::Scene;
use stackplay::sim::{AttemptCycle, Outcome, Phase, SimSettings, StackingPlugin, Theme};

#[test]
fn plugin_runs_an_attempt_in_a_minimal_app() {
    let scene =
        Scene::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper.ron"))
            .expect("scene");
    let theme = scene.theme("cube").expect("cube").clone();
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, TransformPlugin))
        .add_plugins(StackingPlugin {
            settings: SimSettings::new(&scene, &theme),
        });
    app.update();
    app.world_mut()
        .resource_mut::<AttemptCycle>()
        .request_episode(0, 1);
    app.update();
    assert_eq!(app.world().resource::<AttemptCycle>().phase(), Phase::Ready);
    app.world_mut()
        .resource_mut::<AttemptCycle>()
        .submit_action([500.0, 500.0]);
    let mut result = None;
    for _ in 0..200 {
        app.update();
        if let Some(r) = app
            .world_mut()
            .resource_mut::<AttemptCycle>()
            .take_finished()
        {
            result = Some(r);
            break;
        }
    }
    let r = result.expect("the attempt finishes within the settle limit");
    assert_eq!(r.outcome, Outcome::Stacked);
    assert_eq!(r.record.reward, 1000.0);
    assert_eq!(r.record.observation[0], 2.0);
    // The cube rests on the 0.1 m destination: its centre is 0.15 m up.
    let mut q = app.world_mut().query_filtered::<&Transform, With<Theme>>();
    let y = q.single(app.world()).expect("one theme").translation.y;
    assert!((y - 0.15).abs() < 0.005, "theme centre at {y}");
    assert!(r.done);
}

fn paper() -> Scene {
    Scene::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper.ron"))
        .expect("scene")
}

#[test]
fn env_refuses_bad_actions_and_steps_after_the_end() {
    use stackplay::env::{EnvError, StackEnv};
    let scene = paper();
    let mut env = StackEnv::new(&scene, scene.theme("cube").expect("cube"));
    assert!(matches!(env.step([500.0, 500.0]), Err(EnvError::NotReset)));
    env.reset(3);
    assert!(matches!(
        env.step([f32::NAN, 500.0]),
        Err(EnvError::ActionOutOfRange(..))
    ));
    assert!(matches!(
        env.step([500.0, 1000.5]),
        Err(EnvError::ActionOutOfRange(..))
    ));
    // A far miss: the cube lands on the ground, nowhere near the destination.
    let miss = env.step([0.0, 0.0]).expect("miss");
    assert_eq!(
        (miss.outcome, miss.reward, miss.done),
        (Outcome::Missed, -1.0, false)
    );
    assert_eq!(miss.obs[0], 1.0);
    let hit = env.step([500.0, 500.0]).expect("stack");
    assert_eq!(
        (hit.outcome, hit.reward, hit.done),
        (Outcome::Stacked, 900.0, true)
    );
    assert_eq!(hit.record.cum_reward, 899.0);
    assert_eq!(hit.record.cum_mean_reward, 449.5);
    assert!(matches!(
        env.step([500.0, 500.0]),
        Err(EnvError::EpisodeOver)
    ));
}

#[test]
fn vectorised_envs_match_single_ones() {
    use stackplay::env::{StackEnv, VecStackEnv};
    let scene = paper();
    let theme = scene.theme("capsule").expect("capsule");
    let venv = VecStackEnv::new(&scene, theme, 2);
    venv.reset(&[11, 12]).expect("reset");
    let actions = [[495.0, 503.0], [520.0, 480.0]];
    let steps = venv.step(&actions);
    for (i, seed) in [11u64, 12].into_iter().enumerate() {
        let mut env = StackEnv::new(&scene, theme);
        env.reset(seed);
        let single = env.step(actions[i]).expect("step");
        let vec = steps[i].as_ref().expect("vec step");
        assert_eq!(single.record, vec.record);
    }
}
