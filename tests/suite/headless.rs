//! The plugin runs in a bare App with `MinimalPlugins`: no window, no GPU.

use bevy::ecs::message::{MessageCursor, Messages};
use bevy::prelude::*;
use stackplay::scene::Scene;
use stackplay::sim::drive::{SimDriverPlugin, SimMode, SimRate};
use stackplay::sim::{
    AttemptCycle, AttemptFinished, EpisodeStarted, Outcome, Phase, Released, SimClock, SimSettings,
    StackingPlugin, Theme,
};

/// A minimal App running one physics step per update, as a window's real-time mode does.
fn windowless_app(scene: &Scene, theme: &str) -> App {
    let theme = scene.theme(theme).expect("theme").clone();
    let mut app = App::new();
    app.add_plugins((MinimalPlugins, TransformPlugin))
        .add_plugins(StackingPlugin {
            settings: SimSettings::new(scene, &theme),
        })
        .add_plugins(SimDriverPlugin {
            rate: SimRate::new(SimMode::Steps(1)),
        });
    app.update();
    app
}

/// Starts episode `episode` (seeded `seed`) and submits `action`.
fn episode_and_action(app: &mut App, (episode, seed): (u32, u64), action: [f32; 2]) {
    app.world_mut()
        .resource_mut::<AttemptCycle>()
        .request_episode(episode, seed);
    app.update();
    assert_eq!(app.world().resource::<AttemptCycle>().phase(), Phase::Ready);
    app.world_mut()
        .resource_mut::<AttemptCycle>()
        .submit_action(action)
        .expect("a valid action");
}

/// Updates `app` until the attempt in flight finishes (at most 200 updates).
fn finished_attempt(app: &mut App) -> Option<stackplay::sim::AttemptResult> {
    let mut cursor = MessageCursor::<AttemptFinished>::default();
    for _ in 0..200 {
        app.update();
        let messages = app.world().resource::<Messages<AttemptFinished>>();
        if let Some(r) = cursor.read(messages).last() {
            return Some(r.0);
        }
    }
    None
}

/// Where the (one) theme is.
fn theme_at(app: &mut App) -> Vec3 {
    let mut q = app.world_mut().query_filtered::<&Transform, With<Theme>>();
    q.single(app.world()).expect("one theme").translation
}

#[test]
fn plugin_runs_an_attempt_in_a_minimal_app() {
    let mut app = windowless_app(&paper(), "cube");
    episode_and_action(&mut app, (0, 1), [500.0, 500.0]);
    let r = finished_attempt(&mut app).expect("the attempt finishes within the settle limit");
    assert_eq!(r.outcome, Outcome::Stacked);
    assert_eq!(r.record.reward, 1000.0);
    assert_eq!(r.record.observation[0], 2.0);
    // The cube rests on the 0.1 m destination: its centre is 0.15 m up.
    let y = theme_at(&mut app).y;
    assert!((y - 0.15).abs() < 0.005, "theme centre at {y}");
    assert!(r.done);
}

#[test]
fn a_body_moved_mid_settle_with_touch_bodies_moves_in_the_physics_too() {
    // Rapier's sync is skipped while an attempt settles untouched; a system that moves a
    // body then says so, and the physics takes the new place (the moved cube falls to
    // the ground 1 m away, where it would otherwise have been put back on the stack).
    let mut app = windowless_app(&paper(), "cube");
    episode_and_action(&mut app, (0, 1), [500.0, 500.0]);
    for _ in 0..3 {
        app.update();
    }
    assert_eq!(
        app.world().resource::<AttemptCycle>().phase(),
        Phase::Settling
    );
    let mut q = app
        .world_mut()
        .query_filtered::<&mut Transform, With<Theme>>();
    q.single_mut(app.world_mut())
        .expect("one theme")
        .translation = Vec3::new(1.0, 0.3, 0.0);
    app.world_mut()
        .resource_mut::<AttemptCycle>()
        .touch_bodies();
    let r = finished_attempt(&mut app).expect("the attempt finishes");
    assert_eq!(r.outcome, Outcome::Fell, "{r:?}");
    let at = theme_at(&mut app);
    assert!(
        (at.x - 1.0).abs() < 0.01 && (at.y - 0.05).abs() < 0.005,
        "the cube at {at}"
    );
}

#[test]
fn an_object_chosen_mid_session_is_the_shape_its_next_episode_spawns() {
    // The window's object menu replaces the theme of a running world; the world keeps
    // the theme's collider between episodes, and must build the new object's instead.
    let scene = paper();
    let mut app = windowless_app(&scene, "cube");
    let radii = |app: &mut App| {
        let mut q = app
            .world_mut()
            .query_filtered::<&bevy_rapier3d::prelude::Collider, With<Theme>>();
        q.iter(app.world())
            .map(|c| c.as_ball().map(|b| b.radius()))
            .collect::<Vec<_>>()
    };
    episode_and_action(&mut app, (0, 1), [500.0, 500.0]);
    assert_eq!(radii(&mut app), [None], "one cube");
    let sphere = scene.theme("sphere").expect("sphere").clone();
    let stackplay::objects::Shape::Ball { diameter } = sphere.shape else {
        panic!("the paper's sphere is a ball: {:?}", sphere.shape)
    };
    app.world_mut().resource_mut::<SimSettings>().theme = sphere;
    episode_and_action(&mut app, (1, 2), [500.0, 500.0]);
    assert_eq!(radii(&mut app), [Some(diameter / 2.0)], "one sphere");
    app.world_mut().resource_mut::<SimSettings>().theme =
        scene.theme("cube").expect("cube").clone();
    episode_and_action(&mut app, (2, 3), [500.0, 500.0]);
    assert_eq!(radii(&mut app), [None], "the cube again");
}

fn paper() -> Scene {
    Scene::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper.ron"))
        .expect("scene")
}

#[test]
fn env_refuses_bad_actions_and_steps_after_the_end() {
    use stackplay::sim::episodes::{EnvError, StackEnv};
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
    use stackplay::sim::episodes::StackEnv;
    use stackplay::sim::vector::VecStackEnv;
    let scene = paper();
    let theme = scene.theme("capsule").expect("capsule");
    let mut venv = VecStackEnv::new(&scene, theme, 2);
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

/// A vector step that ends an episode starts the next one in the same round trip: the
/// episodes are those of one world stepped, then reset with the next seed.
#[test]
fn an_autoreset_vector_step_plays_the_episodes_a_single_world_plays() {
    use stackplay::sim::episodes::StackEnv;
    use stackplay::sim::vector::VecStackEnv;
    let scene = paper();
    let theme = scene.theme("cube").expect("cube");
    let mut venv = VecStackEnv::new(&scene, theme, 2);
    let mut single = StackEnv::new(&scene, theme);
    venv.reset(&[21, 22]).expect("reset");
    single.reset(21);
    // far off the destination, then on it: the cube misses, then stacks and ends the episode
    let actions = [[100.0, 100.0], [500.0, 500.0], [500.0, 500.0]];
    let mut restarted = 0;
    for (k, a) in actions.iter().enumerate() {
        let next = [31 + k as u64, 41 + k as u64];
        let steps = venv.step_autoreset(&[*a, *a], &next);
        let (vec, fresh) = steps[0].as_ref().expect("vec step");
        let one = single.step(*a).expect("step");
        assert_eq!(vec.record, one.record, "attempt {k}");
        assert_eq!(
            fresh.is_some(),
            one.done,
            "a new episode exactly when one ended"
        );
        if one.done {
            assert_eq!(single.reset(next[0]), fresh.expect("obs"));
            restarted += 1;
        }
    }
    assert!(restarted >= 1, "the centre stacks the cube at least once");
}

/// Worlds stepped asynchronously, each as soon as it is ready, play the episodes of a single
/// world given the same seeds and actions, whatever order they finish in.
#[test]
fn async_worlds_play_the_episodes_single_worlds_play() {
    use stackplay::sim::episodes::StackEnv;
    use stackplay::sim::vector::{AsyncStackEnv, Ready};
    let scene = paper();
    let theme = scene.theme("sphere").expect("sphere");
    let mut aenv = AsyncStackEnv::new(&scene, theme, 3);
    let action = |world: usize| [495.0 + 5.0 * world as f32, 505.0];
    let mut got = vec![Vec::new(); 3];
    for w in 0..3 {
        aenv.send_reset(w, 60 + w as u64).expect("reset");
    }
    while got.iter().any(|g: &Vec<_>| g.len() < 4) {
        for (w, ready) in aenv.recv(1).expect("recv") {
            if let Ready::Step(r) = ready {
                got[w].push((*r).expect("step").0.record);
            }
            if got[w].len() < 4 {
                aenv.send_step(w, action(w), 70 + w as u64).expect("step");
            }
        }
    }
    assert!(matches!(
        aenv.recv(1),
        Err(stackplay::sim::episodes::EnvError::NothingToReceive(1, 0))
    ));
    for (w, records) in got.iter().enumerate() {
        let mut env = StackEnv::new(&scene, theme);
        env.reset(60 + w as u64);
        for (k, rec) in records.iter().enumerate() {
            let s = env.step(action(w)).expect("single step");
            assert_eq!(&s.record, rec, "world {w}, attempt {k}");
            if s.done {
                env.reset(70 + w as u64);
            }
        }
    }
}

/// Two readers of the cycle's messages (say the env and a recorder) each see every message.
#[test]
fn every_reader_sees_every_attempt_message() {
    let scene = paper();
    let mut app = windowless_app(&scene, "sphere");
    app.world_mut()
        .resource_mut::<AttemptCycle>()
        .request_episode(4, 9);
    app.update();
    let started = app.world().resource::<Messages<EpisodeStarted>>();
    let mut c = MessageCursor::<EpisodeStarted>::default();
    let s: Vec<_> = c.read(started).cloned().collect();
    assert_eq!(s.len(), 1);
    assert_eq!(
        (s[0].object.as_str(), s[0].episode, s[0].seed),
        ("sphere", 4, 9)
    );
    app.world_mut()
        .resource_mut::<AttemptCycle>()
        .submit_action([520.0, 480.0])
        .expect("a valid action");
    let (mut a, mut b) = (
        MessageCursor::<AttemptFinished>::default(),
        MessageCursor::default(),
    );
    let mut released = MessageCursor::<Released>::default();
    let mut release = None;
    for _ in 0..400 {
        app.update();
        if let Some(r) = released
            .read(app.world().resource::<Messages<Released>>())
            .last()
        {
            release = Some(*r);
        }
        if !app
            .world()
            .resource::<Messages<AttemptFinished>>()
            .is_empty()
        {
            break;
        }
    }
    let messages = app.world().resource::<Messages<AttemptFinished>>();
    let first: Vec<_> = a.read(messages).map(|m| m.0).collect();
    let second: Vec<_> = b.read(messages).map(|m| m.0).collect();
    assert_eq!(first.len(), 1, "one attempt finished");
    assert_eq!(first, second, "the second reader got the same message");
    let rel = release.expect("a release message came before the result");
    assert_eq!(rel.action, [520.0, 480.0]);
    assert_eq!((rel.episode, rel.attempt), (4, 1));
    assert_eq!(first[0].record.action, [520.0, 480.0]);
    let j = first[0].record.jitter;
    assert_eq!([rel.jitter.x, rel.jitter.y, rel.jitter.z].map(f64::from), j);
    // The target lies on the destination's top (0.1 m), 20 units right of the centre.
    assert!((rel.target.y - 0.1).abs() < 1e-6, "target {:?}", rel.target);
    assert!(rel.target.x > 0.0 && rel.target.z < 0.0);
}

#[test]
fn the_driver_runs_as_many_physics_steps_as_asked() {
    let scene = paper();
    let mut app = windowless_app(&scene, "cube");
    let steps = |app: &App| app.world().resource::<SimClock>().steps;
    let before = steps(&app);
    app.world_mut().resource_mut::<SimRate>().mode = SimMode::Steps(3);
    app.update();
    assert_eq!(steps(&app), before + 3, "fast-forward: 3 steps an update");
    app.world_mut().resource_mut::<SimRate>().paused = true;
    app.update();
    assert_eq!(steps(&app), before + 3, "paused: none");
    app.world_mut().resource_mut::<SimRate>().single_step = true;
    app.update();
    app.update();
    assert_eq!(steps(&app), before + 4, "single step: exactly one");
}

#[test]
fn the_cycle_itself_refuses_bad_actions() {
    let scene = paper();
    let mut app = windowless_app(&scene, "cube");
    let mut cycle = app.world_mut().resource_mut::<AttemptCycle>();
    for bad in [
        [f32::NAN, 500.0],
        [500.0, f32::INFINITY],
        [-1.0, 0.0],
        [0.0, 1000.5],
    ] {
        assert!(cycle.submit_action(bad).is_err(), "{bad:?} was taken");
        assert!(!cycle.has_pending());
    }
    assert!(cycle.submit_action([0.0, 1000.0]).is_ok());
    assert!(cycle.has_pending());
}
