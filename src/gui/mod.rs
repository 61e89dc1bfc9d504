//! The workbench window: the same `StackingPlugin` as headless, plus rendering, an orbit
//! camera, egui panels and a script runner. It holds no experiment logic: it asks the
//! library (the attempt cycle, policies, datasets) and shows what comes back.

pub mod apply;
mod egui_shader;
pub mod jobs;
pub mod panels;
pub mod recent;
pub mod resolution;
pub mod session;
pub mod view;

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};

use bevy::ecs::message::{MessageCursor, Messages};
use bevy::prelude::*;
use bevy::window::WindowResolution;
use bevy_egui::{EguiPlugin, EguiPrimaryContextPass};

use crate::command::{JobCommand, ScriptCommand, UiCommand, WindowCommand, WorldCommand};
use crate::scene::Scene;
use crate::sim::drive::{DriveSet, SimDriverPlugin, SimMode, SimRate};
use crate::sim::{AttemptCycle, AttemptFinished, Released, SimClock, SimSettings, StackingPlugin};
use session::Session;

/// How the workbench starts.
#[derive(Debug, Clone)]
pub struct GuiOptions {
    pub scene: Scene,
    /// The theme to start with [default: the scene's first].
    pub object: Option<String>,
    pub seed: u64,
    /// Commands to run in order (`--script`).
    pub script: Vec<UiCommand>,
    /// Where to write frame times and attempts at exit (`--stats`).
    pub stats: Option<PathBuf>,
    /// Window size in logical pixels.
    pub size: (u32, u32),
    /// The 3D view's resolution as a fraction of the window's (`--render-scale`).
    pub render_scale: resolution::RenderScale,
    /// Hooks that join the window's world (a rerun recorder).
    pub hooks: crate::sim::episodes::EnvHooks,
}

/// Errors of opening the workbench.
#[derive(Debug, thiserror::Error)]
pub enum GuiError {
    #[error(
        "no display to open the window on (DISPLAY is not set); run it under `xvfb-run -a stackplay gui`, or use the headless commands (`stackplay run`, `train`, `eval`)"
    )]
    NoDisplay,
    #[error(transparent)]
    Config(#[from] crate::error::ConfigError),
}

/// The speed chosen for real-time play (kept while fast-forwarding).
#[derive(Resource, Debug, Clone, Copy, PartialEq)]
pub struct Speed(pub f32);

/// Frame times and where they go at exit.
#[derive(Resource, Default)]
pub struct Stats {
    frame_ms: Vec<f32>,
    path: Option<PathBuf>,
}

impl Stats {
    /// Frames per second over the last 30 frames.
    pub fn fps(&self) -> f32 {
        let last: Vec<f32> = self.frame_ms.iter().rev().take(30).copied().collect();
        let mean = last.iter().sum::<f32>() / last.len().max(1) as f32;
        if mean > 0.0 { 1000.0 / mean } else { 0.0 }
    }

    fn summary(&self, world: &World) -> serde_json::Value {
        let session = world.resource::<Session>();
        // The first frames (shader compilation, the first layout) are not play.
        let mut ms: Vec<f32> = self.frame_ms.iter().skip(10).copied().collect();
        ms.sort_by(f32::total_cmp);
        let pick = |q: f64| {
            ms.get(((ms.len() as f64 - 1.0) * q).round() as usize)
                .copied()
                .unwrap_or(0.0)
        };
        let attempts: Vec<serde_json::Value> = session
            .attempts
            .iter()
            .map(|a| {
                serde_json::json!({
                    "object": a.object,
                    "action": a.record.action,
                    "outcome": format!("{:?}", a.outcome).to_lowercase(),
                    "reward": a.record.reward,
                    "by": a.by,
                })
            })
            .collect();
        serde_json::json!({
            "frames": self.frame_ms.len(),
            "frame_ms_median": pick(0.5),
            "frame_ms_p95": pick(0.95),
            "frame_ms": self.frame_ms,
            "render_scale": world.resource::<resolution::RenderScale>().get(),
            "attempts": attempts,
            "jobs": world.resource::<jobs::Jobs>().records(),
        })
    }

    /// Writes the stats file, if one was asked for.
    fn write(&self, world: &World) {
        let Some(path) = &self.path else {
            return;
        };
        let json = self.summary(world).to_string();
        if let Err(e) = crate::fsutil::write_file_atomic(path, json.as_bytes()) {
            eprintln!("warning: cannot write {}: {e}", path.display());
        }
    }
}

fn count_frames(time: Res<Time<Real>>, mut stats: ResMut<Stats>) {
    stats.frame_ms.push(time.delta_secs() * 1000.0);
}

/// Moves the session on each frame, before the physics runs.
fn drive_session(
    mut session: ResMut<Session>,
    mut cycle: ResMut<AttemptCycle>,
    (settings, clock, rate): (Res<SimSettings>, Res<SimClock>, Res<SimRate>),
    mut last_steps: Local<u64>,
) {
    let dt = (clock.steps - *last_steps) as f32 * clock.dt;
    *last_steps = clock.steps;
    let fast = matches!(rate.mode, SimMode::FastForward { .. });
    session.advance(&mut cycle, &settings, dt, fast);
}

/// Takes what the attempt cycle published this frame.
fn observe_cycle(
    mut session: ResMut<Session>,
    settings: Res<SimSettings>,
    mut finished: MessageReader<AttemptFinished>,
    mut released: MessageReader<Released>,
) {
    if let Some(r) = released.read().last() {
        session.released = Some(*r);
    }
    let done: Vec<AttemptFinished> = finished.read().copied().collect();
    if !done.is_empty() {
        session.take_finished(&settings.theme.pred, &done);
    }
}

/// What the script's current command waits for.
#[derive(Debug, Clone, PartialEq)]
enum Wait {
    Frames(u32),
    /// An attempt judged (or the click refused).
    Judged {
        before: usize,
        frames: u32,
    },
    /// A file written after the command (its modification time, if it was there before).
    File(PathBuf, Option<std::time::SystemTime>),
    /// The running job has ended.
    Job,
    /// The running training has taken `steps` steps, or (after a frame for the job to
    /// start) no training runs.
    TrainSteps {
        steps: u64,
        frames: u32,
    },
}

/// The script's commands, each started when the one before has finished.
#[derive(Resource, Default)]
struct Script {
    queue: VecDeque<UiCommand>,
    wait: Option<Wait>,
    /// Frames the next command (a screenshot) has waited for the pipelines.
    held: u32,
    /// Frames in a row with every pipeline compiled.
    ready_frames: u32,
}

/// The most frames a screenshot waits for the pipelines (then it is taken anyway).
const MAX_PIPELINE_WAIT: u32 = 600;
/// Frames in a row with every pipeline compiled before a screenshot is taken: new
/// pipelines are queued over the first frames (the panels', then the meshes').
const READY_FRAMES: u32 = 5;

/// Render pipelines not yet compiled, counted by the render world every frame (`usize::MAX`
/// before any exists). A screenshot waits until there have been none for a few frames: on
/// a loaded machine the ground's or the panels' pipeline can still be compiling many frames
/// after they first appear, and the picture would lack them.
#[derive(Resource, Clone)]
struct PipelinesCompiling(Arc<AtomicUsize>);

impl Default for PipelinesCompiling {
    /// Not ready until the render world has counted.
    fn default() -> Self {
        Self(Arc::new(AtomicUsize::new(usize::MAX)))
    }
}

fn count_compiling(
    cache: Res<bevy::render::render_resource::PipelineCache>,
    count: Res<PipelinesCompiling>,
) {
    let waiting = if cache.pipelines().next().is_none() {
        usize::MAX
    } else {
        cache.waiting_pipelines().count()
    };
    count.0.store(waiting, Ordering::Relaxed);
}

fn modified(p: &Path) -> Option<std::time::SystemTime> {
    std::fs::metadata(p).and_then(|m| m.modified()).ok()
}

fn run_script(
    mut script: ResMut<Script>,
    (session, jobs, compiling): (Res<Session>, Res<jobs::Jobs>, Res<PipelinesCompiling>),
    mut out: MessageWriter<UiCommand>,
) {
    script.ready_frames = match compiling.0.load(Ordering::Relaxed) {
        0 => script.ready_frames.saturating_add(1),
        _ => 0,
    };
    if let Some(w) = &mut script.wait {
        let done = match w {
            Wait::Frames(n) => {
                *n = n.saturating_sub(1);
                *n == 0
            }
            Wait::Judged { before, frames } => {
                *frames += 1;
                session.attempts.len() > *before
                    || (*frames > 2 && session.aim.is_none() && session.in_flight.is_none())
            }
            Wait::File(p, before) => modified(p).is_some_and(|t| Some(t) != *before),
            Wait::Job => jobs.running().is_none(),
            Wait::TrainSteps { steps, frames } => {
                *frames += 1;
                let training = jobs.running() == Some(jobs::JobKind::Train);
                (*frames > 2 && !training) || jobs::read(&jobs.train).steps_done >= *steps
            }
        };
        if !done {
            return;
        }
        script.wait = None;
    }
    let shot_next = matches!(
        script.queue.front(),
        Some(UiCommand::Window(WindowCommand::Screenshot(_)))
    );
    if shot_next && script.ready_frames < READY_FRAMES && script.held < MAX_PIPELINE_WAIT {
        script.held += 1;
        return;
    }
    script.held = 0;
    let Some(next) = script.queue.pop_front() else {
        return;
    };
    script.wait = Some(match &next {
        UiCommand::World(WorldCommand::ClickAction(..) | WorldCommand::ClickScreen(..)) => {
            Wait::Judged {
                before: session.attempts.len(),
                frames: 0,
            }
        }
        UiCommand::Window(WindowCommand::Screenshot(p)) => Wait::File(p.clone(), modified(p)),
        UiCommand::Script(ScriptCommand::WaitFrames(n)) => Wait::Frames((*n).max(1)),
        UiCommand::Script(ScriptCommand::WaitJob) | UiCommand::Job(JobCommand::Stop) => Wait::Job,
        UiCommand::Script(ScriptCommand::WaitTrainSteps(n)) => Wait::TrainSteps {
            steps: *n,
            frames: 0,
        },
        _ => Wait::Frames(1),
    });
    out.write(next);
}

/// As the window closes: stops the running job (waiting for it), writes the recording and
/// the stats file.
fn finish_on_exit(world: &mut World, mut cursor: Local<MessageCursor<AppExit>>) {
    let exiting = cursor.read(world.resource::<Messages<AppExit>>()).count() > 0;
    if !exiting {
        return;
    }
    crate::recording::capture::stop_live(world);
    jobs::stop_on_exit(&mut world.resource_mut::<jobs::Jobs>());
    if !world.resource::<Stats>().frame_ms.is_empty() {
        world.resource::<Stats>().write(world);
    }
}

/// The workbench: the stacking world, its view, the panels and the script runner.
pub struct WorkbenchPlugin {
    pub options: GuiOptions,
    pub settings: SimSettings,
}

impl Plugin for WorkbenchPlugin {
    fn build(&self, app: &mut App) {
        let o = &self.options;
        app.add_plugins(EguiPlugin::default())
            .add_plugins(egui_shader::EguiShaderPlugin)
            .add_plugins(StackingPlugin {
                settings: self.settings.clone(),
            })
            .add_plugins(SimDriverPlugin {
                rate: SimRate::new(SimMode::RealTime { speed: 1.0 }),
            })
            .add_plugins(view::ViewPlugin)
            .add_message::<UiCommand>()
            .insert_resource(Session::new(o.scene.clone(), o.seed))
            .insert_resource(Speed(1.0))
            .insert_resource(o.render_scale)
            .insert_resource(Stats {
                frame_ms: Vec::new(),
                path: o.stats.clone(),
            })
            .insert_resource(Script {
                queue: o.script.iter().cloned().collect(),
                ..default()
            })
            .init_resource::<panels::PanelState>()
            .init_resource::<jobs::Jobs>()
            .add_systems(
                Update,
                (run_script, apply::apply_commands, drive_session)
                    .chain()
                    .before(DriveSet),
            )
            .add_systems(Update, (observe_cycle, jobs::poll_jobs).after(DriveSet))
            .add_systems(EguiPrimaryContextPass, panels::panels)
            .add_systems(Last, (count_frames, finish_on_exit).chain());
        crate::recording::capture::allow_live(app);
        let compiling = PipelinesCompiling::default();
        app.insert_resource(compiling.clone());
        if let Some(render) = app.get_sub_app_mut(bevy::render::RenderApp) {
            render.insert_resource(compiling).add_systems(
                bevy::render::Render,
                count_compiling.in_set(bevy::render::RenderSystems::Cleanup),
            );
        }
    }
}

/// Whether a display is there to open a window on.
fn has_display() -> bool {
    std::env::var_os("DISPLAY").is_some_and(|d| !d.is_empty())
}

/// What a panic said (its message, when it was a string).
pub fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    payload
        .downcast_ref::<String>()
        .cloned()
        .or_else(|| payload.downcast_ref::<&str>().map(|s| (*s).to_owned()))
        .unwrap_or_default()
}

/// Turns a failure to open the window or find a GPU adapter into one line and exit status 2.
fn install_window_panic_hook() {
    std::panic::set_hook(Box::new(|info| {
        let msg = panic_text(info.payload());
        let first = msg.lines().next().unwrap_or("unknown failure");
        let window_trouble = [
            "GPU", "adapter", "display", "Display", "winit", "Vulkan", "surface",
        ]
        .iter()
        .any(|k| msg.contains(k));
        if !window_trouble {
            let at = info
                .location()
                .map(|l| format!(" at {l}"))
                .unwrap_or_default();
            eprintln!("error: the workbench stopped: {first}{at}");
            std::process::exit(101);
        }
        eprintln!(
            "error: cannot open the workbench window ({first}); it needs a display and a Vulkan driver (Mesa's software one works: `apt-get install mesa-vulkan-drivers libvulkan1`, then `xvfb-run -a stackplay gui`); the headless commands (`stackplay run`, `train`, `eval`) need neither"
        );
        std::process::exit(2);
    }));
}

/// Opens the workbench and runs it until the window closes or the script quits.
pub fn run(options: GuiOptions) -> Result<(), GuiError> {
    if !has_display() {
        return Err(GuiError::NoDisplay);
    }
    let theme_name = options
        .object
        .clone()
        .or_else(|| options.scene.file.themes.first().cloned())
        .unwrap_or_else(|| options.scene.destination.pred.clone());
    let theme = options.scene.theme(&theme_name)?.clone();
    let settings = SimSettings::new(&options.scene, &theme);
    install_window_panic_hook();
    let (w, h) = options.size;
    let mut app = App::new();
    app.add_plugins(DefaultPlugins.set(WindowPlugin {
        primary_window: Some(Window {
            title: format!("stackplay — {}", options.scene.file.name),
            resolution: WindowResolution::new(w, h).with_scale_factor_override(1.0),
            ..default()
        }),
        ..default()
    }));
    let hooks = options.hooks.clone();
    app.add_plugins(WorkbenchPlugin { options, settings });
    let key = crate::sim::episodes::EnvKey {
        object: theme_name,
        order: 0,
    };
    hooks.attach(&mut app, &key);
    app.run();
    // The world (and a recorder's capture in it) goes before the caller finishes the recording.
    drop(app);
    drop(hooks);
    Ok(())
}
