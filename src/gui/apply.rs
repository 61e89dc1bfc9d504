//! Where commands take effect: one exclusive system applies every `UiCommand` of the
//! frame in order, whoever sent it (a button, a click, a key, a script line): the world's,
//! the window's and the jobs' commands each in a function of their own.

use bevy::ecs::message::{MessageCursor, Messages};
use bevy::prelude::*;
use bevy::render::view::screenshot::{Screenshot, save_to_disk};
use bevy::window::PrimaryWindow;
use bevy_rapier3d::prelude::{QueryFilter, RapierConfiguration, ReadRapierContext};

use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

use super::Speed;
use super::jobs::{Jobs, curriculum, eval, novelty, train};
use super::panels::PanelState;
use super::session::{Actor, Player, Session};
use super::view::Orbit;
use crate::agents::scripted::Scripted;
use crate::agents::stacking::ScenePolicy;
use crate::command::{JobCommand, Play, ScriptCommand, UiCommand, WindowCommand, WorldCommand};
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
        UiCommand::World(c) => apply_world(world, c),
        UiCommand::Window(c) => apply_window(world, c),
        UiCommand::Job(c) => apply_job(world, c),
        UiCommand::Script(
            ScriptCommand::WaitFrames(_)
            | ScriptCommand::WaitJob
            | ScriptCommand::WaitTrainSteps(_),
        ) => {}
        // The stats file is written once, as the app exits (`finish_on_exit`).
        UiCommand::Script(ScriptCommand::Quit) => {
            world.write_message(AppExit::Success);
        }
    }
}

fn apply_world(world: &mut World, command: WorldCommand) {
    match command {
        WorldCommand::SelectObject(name) => select_object(world, &name),
        WorldCommand::Seed(seed) => {
            world.resource_mut::<Session>().seed = seed;
            new_episode(world);
        }
        WorldCommand::ClickAction(x, z) => aim(world, [x, z]),
        WorldCommand::ClickScreen(x, y) => click_screen(world, Vec2::new(x, y)),
        WorldCommand::Step => world.resource_mut::<SimRate>().single_step = true,
        WorldCommand::Pause(p) => world.resource_mut::<SimRate>().paused = p,
        WorldCommand::SetSpeed(s) => {
            let speed = s.clamp(0.1, 1.0);
            world.resource_mut::<Speed>().0 = speed;
            world.resource_mut::<SimRate>().mode = SimMode::RealTime { speed };
        }
        WorldCommand::FastForward(on) => fast_forward(world, on),
        WorldCommand::PlayPolicy(p) => play(world, p),
        WorldCommand::StopPolicy => world.resource_mut::<Session>().player = Player::Person,
        WorldCommand::ResetEpisode => new_episode(world),
        WorldCommand::EditScene(file) => edit_scene(world, *file),
        WorldCommand::SaveAttempts(dir) => {
            let result = world.resource::<Session>().save_attempts(&dir);
            let message = match result {
                Ok(ds) => format!("saved {} objects to {}", ds.objects.len(), dir.display()),
                Err(e) => format!("not saved: {e}"),
            };
            hint(world, message);
        }
        WorldCommand::SaveScene(path) => save_scene(world, &path),
    }
}

fn apply_window(world: &mut World, command: WindowCommand) {
    match command {
        WindowCommand::OpenPanel(panel) => world.resource_mut::<PanelState>().tab = panel,
        WindowCommand::ResetCamera => *world.resource_mut::<Orbit>() = Orbit::default(),
        WindowCommand::Shadows(on) => super::view::set_shadows(world, on),
        WindowCommand::RenderScale(s) => match super::resolution::RenderScale::new(s) {
            Ok(scale) => world.insert_resource(scale),
            Err(e) => hint(world, e.to_string()),
        },
        WindowCommand::Screenshot(path) => {
            world
                .spawn(Screenshot::primary_window())
                .observe(save_to_disk(path));
        }
    }
}

fn apply_job(world: &mut World, command: JobCommand) {
    match command {
        JobCommand::Stop => world.resource::<Jobs>().stop(),
        JobCommand::Pause(on) => world.resource::<Jobs>().pause(on),
        JobCommand::WatchTraining(on) => {
            world.resource::<Jobs>().watch.store(on, Ordering::Relaxed)
        }
        JobCommand::Record(path) => record(world, path),
        JobCommand::ImportVoxsim(i) => {
            let result = crate::dataset::voxsim::import_voxsim_to(&i.dir, &i.prefix, &i.out);
            let message = match result {
                Ok(ds) => format!(
                    "imported {} objects into {}",
                    ds.objects.len(),
                    i.out.display()
                ),
                Err(e) => format!("not imported: {e}"),
            };
            hint(world, message);
        }
        c @ (JobCommand::Train(_)
        | JobCommand::ResumeTrain(_)
        | JobCommand::Evaluate(_)
        | JobCommand::Novelty(_)
        | JobCommand::Curriculum(_)) => start_job(world, &c),
    }
}

/// Starts a job as its panel's button does, and shows its panel with the command in its
/// form; says why it did not start.
fn start_job(world: &mut World, c: &JobCommand) {
    let scene = world.resource::<Session>().scene.clone();
    let mut jobs = world.resource_mut::<Jobs>();
    let started = match c {
        JobCommand::Train(t) => train::start(&mut jobs, &scene, t, false),
        JobCommand::ResumeTrain(t) => train::start(&mut jobs, &scene, t, true),
        JobCommand::Evaluate(e) => eval::start(&mut jobs, &scene, e),
        JobCommand::Novelty(n) => novelty::start(&mut jobs, n),
        JobCommand::Curriculum(c) => curriculum::start(&mut jobs, c),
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
fn record(world: &mut World, path: Option<PathBuf>) {
    let message = match path {
        Some(p) => start_recording(world, p),
        None => stop_recording(world),
    };
    hint(world, message);
}

fn start_recording(world: &mut World, path: PathBuf) -> String {
    if world.resource::<Jobs>().recorder.is_some() {
        return "already recording".to_owned();
    }
    let options = crate::recording::RecorderOptions {
        file: Some(path.clone()),
        every: 1,
        application: "stackplay gui",
        ..Default::default()
    };
    match crate::recording::Recorder::open(&options) {
        Ok(opened) => match opened.recorder {
            Some(r) => {
                r.record_live(world);
                let shown = path.display().to_string();
                world.resource_mut::<Jobs>().recorder = Some((r, shown.clone()));
                format!("recording the session to {shown}")
            }
            None => format!(
                "cannot record to {}: {}",
                path.display(),
                opened.warnings.join("; ")
            ),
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
/// destination, the tower's top or the ground becomes the action, aimed from the attempt's
/// destination (the theme itself is looked through).
fn click_screen(world: &mut World, at: Vec2) {
    let scale = *world.resource::<super::resolution::RenderScale>();
    let rect = world.resource::<super::resolution::SceneRect>().0;
    let active = world.resource::<AttemptCycle>().active_theme();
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
        if let Some(t) = active.and_then(|e| theme.get(e).ok()) {
            filter = filter.exclude_collider(t);
        }
        let (_, toi) = ctx.cast_ray(ray.origin, *ray.direction, 100.0, true, filter)?;
        Some(ray.origin + *ray.direction * toi)
    })();
    match hit {
        Some(point) if inside => {
            let settings = world.resource::<SimSettings>();
            let surface = world.resource::<AttemptCycle>().surface(settings);
            let action = settings.action_at(point, &surface);
            aim(world, action);
        }
        _ => hint(
            world,
            "the click hit nothing: click on the destination's top (or beside it to miss)",
        ),
    }
}

fn play(world: &mut World, what: Play) {
    let player = match what {
        Play::Centred => Ok(Player::Scripted(Scripted::Centred { sigma: 5.0 })),
        Play::Random => Ok(Player::Scripted(Scripted::Random)),
        Play::Trained(path) => ScenePolicy::load(&path, &world.resource::<Session>().scene)
            .map(|p| Player::Trained(Box::new(p), path.clone()))
            .map_err(|e| format!("cannot play {}: {e}", path.display())),
    };
    match player {
        Ok(p) => world.resource_mut::<Session>().player = p,
        Err(e) => hint(world, e),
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

/// Saves the session's scene values (`Scene::save`: the saved scene finds the same
/// objects wherever it is written, and is read back before it counts as saved).
fn save_scene(world: &mut World, path: &Path) {
    let file = world.resource::<SimSettings>().scene.clone();
    let objects = world.resource::<Session>().scene.objects.dir.clone();
    let message = match crate::scene::Scene::save(&file, &objects, path) {
        Ok(_) => format!("scene saved to {}", path.display()),
        Err(e) => format!("scene not saved: {e}"),
    };
    hint(world, message);
}
