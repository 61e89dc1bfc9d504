//! Where commands take effect: one exclusive system applies every `UiCommand` of the
//! frame in order, whoever sent it (a button, a click, a key, a script line).

use bevy::ecs::message::{MessageCursor, Messages};
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy::window::PrimaryWindow;
use bevy_rapier3d::prelude::{QueryFilter, RapierConfiguration, ReadRapierContext};

use std::sync::atomic::Ordering;

use super::Speed;
use super::command::UiCommand;
use super::jobs::{Jobs, eval, novelty, train};
use super::panels::{PanelState, Tab};
use super::session::{Actor, Player, Session};
use super::view::Orbit;
use crate::agents::scripted::Scripted;
use crate::agents::stacking::ScenePolicy;
use crate::scene::SceneFile;
use crate::sim::drive::{SimMode, SimRate};
use crate::sim::{AttemptCycle, SimSettings, Theme};

/// The frame budget of fast-forward: physics steps run until this much wall time is spent.
pub const FAST_FORWARD_BUDGET_MS: f32 = 22.0;

/// Applies the frame's commands.
pub fn apply_commands(world: &mut World, mut cursor: Local<MessageCursor<UiCommand>>) {
    let commands: Vec<UiCommand> = cursor
        .read(world.resource::<Messages<UiCommand>>())
        .cloned()
        .collect();
    for c in commands {
        apply(world, c);
    }
}

fn hint(world: &mut World, text: impl Into<String>) {
    world.resource_mut::<Session>().hint = Some(text.into());
}

fn new_episode(world: &mut World) {
    world.resource_scope(|world, mut session: Mut<Session>| {
        session.aim = None;
        let mut cycle = world.resource_mut::<AttemptCycle>();
        session.start_episode(&mut cycle);
    });
}

fn apply(world: &mut World, command: UiCommand) {
    match command {
        UiCommand::SelectObject(name) => select_object(world, &name),
        UiCommand::Seed(seed) => {
            world.resource_mut::<Session>().seed = seed;
            new_episode(world);
        }
        UiCommand::ClickAction(x, z) => aim(world, [x, z]),
        UiCommand::ClickScreen(x, y) => click_screen(world, Vec2::new(x, y)),
        UiCommand::Step => world.resource_mut::<SimRate>().single_step = true,
        UiCommand::Pause(p) => world.resource_mut::<SimRate>().paused = p,
        UiCommand::SetSpeed(s) => {
            let speed = s.clamp(0.1, 1.0);
            world.resource_mut::<Speed>().0 = speed;
            world.resource_mut::<SimRate>().mode = SimMode::RealTime { speed };
        }
        UiCommand::FastForward(on) => fast_forward(world, on),
        UiCommand::PlayPolicy(p) => play(world, &p),
        UiCommand::StopPolicy => world.resource_mut::<Session>().player = Player::Person,
        UiCommand::ResetEpisode => new_episode(world),
        UiCommand::ResetCamera => *world.resource_mut::<Orbit>() = Orbit::default(),
        UiCommand::Shadows(on) => super::view::set_shadows(world, on),
        UiCommand::RenderScale(s) => match super::resolution::RenderScale::new(s) {
            Ok(scale) => world.insert_resource(scale),
            Err(e) => hint(world, e.to_string()),
        },
        UiCommand::SaveAttempts(dir) => {
            let result = world
                .resource::<Session>()
                .save_attempts(std::path::Path::new(&dir));
            match result {
                Ok(ds) => hint(
                    world,
                    format!("saved {} objects to {dir}", ds.objects.len()),
                ),
                Err(e) => hint(world, format!("not saved: {e}")),
            }
        }
        UiCommand::SaveScene(path) => save_scene(world, &path),
        UiCommand::Screenshot(path) => {
            world
                .spawn(Screenshot::primary_window())
                .observe(save_to_disk(path));
        }
        UiCommand::EditScene(file) => edit_scene(world, *file),
        UiCommand::WaitFrames(_) | UiCommand::WaitJob => {}
        UiCommand::OpenPanel(name) => open_panel(world, &name),
        c @ (UiCommand::Train(_)
        | UiCommand::ResumeTrain(_)
        | UiCommand::Evaluate(_)
        | UiCommand::Novelty(_)) => start_job(world, &c),
        UiCommand::StopJob => world.resource::<Jobs>().stop(),
        UiCommand::PauseJob(on) => world.resource::<Jobs>().pause(on),
        UiCommand::WatchTraining(on) => world.resource::<Jobs>().watch.store(on, Ordering::Relaxed),
        UiCommand::Record(path) => record(world, path),
        UiCommand::ImportVoxsim(dir, prefix, out) => {
            let result = crate::dataset::voxsim::import_voxsim_to(
                std::path::Path::new(&dir),
                &prefix,
                std::path::Path::new(&out),
            );
            match result {
                Ok(ds) => hint(
                    world,
                    format!("imported {} objects into {out}", ds.objects.len()),
                ),
                Err(e) => hint(world, format!("not imported: {e}")),
            }
        }
        // The stats file is written once, as the app exits (`finish_on_exit`).
        UiCommand::Quit => {
            world.write_message(AppExit::Success);
        }
    }
}

fn open_panel(world: &mut World, name: &str) {
    match Tab::named(name) {
        Some(t) => world.resource_mut::<PanelState>().tab = t,
        None => hint(
            world,
            format!("no panel {name:?} (scene, training, evaluation, novelty)"),
        ),
    }
}

/// Starts a job as its panel's button does, and shows its panel with the command in its
/// form; says why it did not start.
fn start_job(world: &mut World, c: &UiCommand) {
    let scene = world.resource::<Session>().scene.clone();
    let mut jobs = world.resource_mut::<Jobs>();
    let started = match c {
        UiCommand::Train(t) => train::start(&mut jobs, &scene, t, false),
        UiCommand::ResumeTrain(t) => train::start(&mut jobs, &scene, t, true),
        UiCommand::Evaluate(e) => eval::start(&mut jobs, &scene, e),
        UiCommand::Novelty(n) => novelty::start(&mut jobs, n),
        _ => Ok(()),
    };
    match started {
        Ok(()) => {
            // A recorded job's world takes the recording's `world/` while it runs.
            if world.resource::<Jobs>().job_is_recording() {
                crate::recording::capture::stop_live(world);
            }
            world
                .resource_mut::<PanelState>()
                .show_job(c, &scene.file.themes);
        }
        Err(e) => hint(world, e),
    }
}

/// Turns the recording of the session on (to `path`: the window's world from now on and
/// every job started while it is on) or off (writing the file).
fn record(world: &mut World, path: Option<String>) {
    let message = match path {
        Some(p) => start_recording(world, p),
        None => stop_recording(world),
    };
    hint(world, message);
}

fn start_recording(world: &mut World, path: String) -> String {
    if world.resource::<Jobs>().recorder.is_some() {
        return "already recording".to_owned();
    }
    let options = crate::recording::RecorderOptions {
        file: Some(std::path::PathBuf::from(&path)),
        every: 1,
        application: "stackplay gui",
        ..Default::default()
    };
    match crate::recording::Recorder::open(&options) {
        Ok(opened) => match opened.recorder {
            Some(r) => {
                r.record_live(world);
                world.resource_mut::<Jobs>().recorder = Some((r, path.clone()));
                format!("recording the session to {path}")
            }
            None => format!("cannot record to {path}: {}", opened.warnings.join("; ")),
        },
        Err(e) => format!("cannot record: {e}"),
    }
}

fn stop_recording(world: &mut World) -> String {
    if world.resource::<Jobs>().job_is_recording() {
        return super::jobs::RECORDING_BUSY.to_owned();
    }
    crate::recording::capture::stop_live(world);
    match world.resource_mut::<Jobs>().finish_recording() {
        Ok(Some(p)) => format!("recording written to {p}"),
        Ok(None) => "not recording".to_owned(),
        Err(e) => e,
    }
}

fn fast_forward(world: &mut World, on: bool) {
    let speed = world.resource::<Speed>().0;
    world.resource_mut::<SimRate>().mode = if on {
        SimMode::FastForward {
            budget_ms: FAST_FORWARD_BUDGET_MS,
        }
    } else {
        SimMode::RealTime { speed }
    };
}

fn select_object(world: &mut World, name: &str) {
    let def = world.resource::<Session>().scene.theme(name).cloned();
    match def {
        Ok(def) => {
            world.resource_mut::<SimSettings>().theme = def;
            new_episode(world);
        }
        Err(e) => hint(world, e.to_string()),
    }
}

fn aim(world: &mut World, action: [f32; 2]) {
    world.resource_scope(|world, mut session: Mut<Session>| {
        let cycle = world.resource::<AttemptCycle>();
        session.aim(cycle, action, Actor::Person);
    });
}

/// What a click needs to see: the camera, the physics, the theme (looked through), the window.
type ClickParams = (
    Query<'static, 'static, (&'static Camera, &'static GlobalTransform), With<Camera3d>>,
    ReadRapierContext<'static, 'static>,
    Query<'static, 'static, Entity, With<Theme>>,
    Query<'static, 'static, &'static Window, With<PrimaryWindow>>,
);

/// A click in the window: a ray from the camera into the scene; where it meets the
/// destination or the ground becomes the action (the theme itself is looked through).
fn click_screen(world: &mut World, at: Vec2) {
    let scale = *world.resource::<super::resolution::RenderScale>();
    let rect = world.resource::<super::view::SceneRect>().0;
    let mut state: bevy::ecs::system::SystemState<ClickParams> =
        bevy::ecs::system::SystemState::new(world);
    let Ok((cameras, rapier, theme, windows)) = state.get(world) else {
        return hint(world, "the scene is not ready for clicks yet");
    };
    let inside = windows
        .single()
        .is_ok_and(|w| at.x >= 0.0 && at.y >= 0.0 && at.x <= w.width() && at.y <= w.height());
    let hit = (|| {
        let (camera, transform) = cameras.single().ok()?;
        let at = scale.camera_point(at, rect);
        let ray = camera.viewport_to_world(transform, at).ok()?;
        let ctx = rapier.single().ok()?;
        let mut filter = QueryFilter::default();
        if let Ok(t) = theme.single() {
            filter = filter.exclude_collider(t);
        }
        let (_, toi) = ctx.cast_ray(ray.origin, *ray.direction, 100.0, true, filter)?;
        Some(ray.origin + *ray.direction * toi)
    })();
    match hit {
        Some(point) if inside => {
            let action = world.resource::<SimSettings>().action_at(point);
            aim(world, action);
        }
        _ => hint(
            world,
            "the click hit nothing: click on the destination's top (or beside it to miss)",
        ),
    }
}

fn play(world: &mut World, what: &str) {
    let player = match what {
        "centred" => Ok(Player::Scripted(Scripted::Centred { sigma: 5.0 })),
        "random" => Ok(Player::Scripted(Scripted::Random)),
        dir => {
            let path = std::path::PathBuf::from(dir);
            ScenePolicy::load(&path, &world.resource::<Session>().scene)
                .map(|p| Player::Trained(Box::new(p), path))
                .map_err(|e| e.to_string())
        }
    };
    match player {
        Ok(p) => world.resource_mut::<Session>().player = p,
        Err(e) => hint(world, format!("cannot play {what}: {e}")),
    }
}

/// Applies edited scene values: settling, jitter and rules at once, gravity to the physics
/// context, damping from the next episode on.
fn edit_scene(world: &mut World, file: SceneFile) {
    let gravity = file.physics.gravity;
    world.resource_mut::<SimSettings>().scene = file;
    let mut q = world.query::<&mut RapierConfiguration>();
    for mut c in q.iter_mut(world) {
        c.gravity = Vec3::new(0.0, gravity, 0.0);
    }
    new_episode(world);
}

fn save_scene(world: &mut World, path: &str) {
    let mut file = world.resource::<SimSettings>().scene.clone();
    let objects = world.resource::<Session>().scene.objects.dir.clone();
    // The saved scene finds the same objects wherever it is written.
    file.objects_dir = std::fs::canonicalize(&objects)
        .unwrap_or(objects)
        .to_string_lossy()
        .into_owned();
    let text = ron::ser::to_string_pretty(&file, ron::ser::PrettyConfig::default());
    let result = text
        .map_err(|e| e.to_string())
        .and_then(|t| {
            crate::fsutil::write_file_atomic(std::path::Path::new(path), t.as_bytes())
                .map_err(|e| e.to_string())
        })
        .and_then(|()| {
            crate::scene::Scene::load(std::path::Path::new(path)).map_err(|e| e.to_string())
        });
    match result {
        Ok(_) => hint(world, format!("scene saved to {path}")),
        Err(e) => hint(world, format!("scene not saved: {e}")),
    }
}
