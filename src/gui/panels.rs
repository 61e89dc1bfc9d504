//! The window's panels: a tab bar over the left side (the scene and play, training,
//! evaluation, novelty), a HUD and the outcome banner over the scene, and the running job's
//! progress at the bottom. Panels only draw and ask: every button pushes a `UiCommand`.

mod curriculum;
mod embeddings;
mod evaluation;
mod novelty;
mod novelty_form;
mod novelty_scores;
mod plots;
mod training;

use bevy::prelude::*;
use bevy_egui::{EguiContexts, egui};

use super::jobs::Jobs;
use super::resolution::{RenderScale, SceneImage};
use super::session::{Player, Session};
use super::{Speed, Stats};
use crate::command::{JobCommand, Panel, Play, UiCommand, WindowCommand, WorldCommand};
use crate::scene::SceneFile;
use crate::sim::drive::{SimLoad, SimMode, SimRate};
use crate::sim::{AttemptCycle, Outcome, SimClock, SimSettings};

/// What the panels keep between frames (the open tab, text fields, the forms).
#[derive(Resource, Default)]
pub struct PanelState {
    pub tab: Panel,
    policy_dir: String,
    save_dir: String,
    scene_path: String,
    seed_text: String,
    form: Option<SceneFile>,
    training: training::Form,
    evaluation: evaluation::Form,
    novelty: novelty::Form,
}

impl PanelState {
    /// Opens the panel of a job command that started, its form showing the command.
    pub fn show_job(&mut self, c: &JobCommand, themes: &[String]) {
        match c {
            JobCommand::Train(t) | JobCommand::ResumeTrain(t) => {
                self.training.set(t);
                self.tab = Panel::Training;
            }
            JobCommand::Evaluate(e) => {
                self.evaluation.set(e, themes);
                self.tab = Panel::Evaluation;
            }
            JobCommand::Novelty(n) => {
                self.novelty.set(n);
                self.tab = Panel::Novelty;
            }
            JobCommand::Curriculum(c) => {
                self.novelty.set_curriculum(c);
                self.tab = Panel::Novelty;
            }
            _ => {}
        }
    }
}

/// What the panels read.
struct View<'a> {
    session: &'a Session,
    settings: &'a SimSettings,
    cycle: &'a AttemptCycle,
    rate: &'a SimRate,
    clock: &'a SimClock,
    load: &'a SimLoad,
    speed: f32,
    render_scale: f32,
    fps: f32,
}

#[allow(clippy::too_many_arguments)]
pub fn panels(
    mut contexts: EguiContexts,
    mut state: ResMut<PanelState>,
    session: Res<Session>,
    settings: Res<SimSettings>,
    cycle: Res<AttemptCycle>,
    (rate, clock, load): (Res<SimRate>, Res<SimClock>, Res<SimLoad>),
    (speed, scale, image): (Res<Speed>, Res<RenderScale>, Res<SceneImage>),
    (stats, jobs, mut scene_rect): (Res<Stats>, Res<Jobs>, ResMut<super::resolution::SceneRect>),
    mut out: MessageWriter<UiCommand>,
) -> Result {
    let ctx = contexts.ctx_mut()?;
    let view = View {
        session: &session,
        settings: &settings,
        cycle: &cycle,
        rate: &rate,
        clock: &clock,
        load: &load,
        speed: speed.0,
        render_scale: scale.get(),
        fps: stats.fps(),
    };
    let mut asked = Vec::new();
    let mut root = egui::Ui::new(
        ctx.clone(),
        "workbench".into(),
        egui::UiBuilder::new()
            .layer_id(egui::LayerId::background())
            .max_rect(ctx.viewport_rect()),
    );
    job_bar_ui(&mut root, &jobs, session.hint.as_deref(), &mut asked);
    let tab = state.tab;
    // each tab its own panel, so each keeps its own width
    egui::Panel::left(format!("panel-{}", tab.name()))
        .resizable(true)
        .default_size(if tab == Panel::Scene { 300.0 } else { 560.0 })
        .show(&mut root, |ui| {
            tabs_ui(ui, &mut state, &mut asked);
            ui.separator();
            egui::ScrollArea::vertical().show(ui, |ui| match tab {
                Panel::Scene => {
                    controls_ui(ui, &mut state, &view, &mut asked);
                    ui.separator();
                    scene_ui(ui, &mut state, &view, &mut asked);
                    ui.separator();
                    attempts_ui(ui, &mut state, &view, &mut asked);
                }
                Panel::Training => training::ui(ui, &mut state.training, &view, &jobs, &mut asked),
                Panel::Evaluation => {
                    evaluation::ui(ui, &mut state.evaluation, &view, &jobs, &mut asked);
                }
                Panel::Novelty => novelty::ui(ui, &mut state.novelty, &jobs, &mut asked),
            });
        });
    hud_ui(ctx, &view);
    // the 3D view draws only where no panel covers it (software renderers pay per pixel)
    let free = root.available_rect_before_wrap();
    scene_rect.0 = Some(Rect::new(free.min.x, free.min.y, free.max.x, free.max.y));
    // below scale 1 the view is an image, stretched over the free rect
    if let Some(texture) = image.texture {
        let uv = egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0));
        root.painter()
            .image(texture, free, uv, egui::Color32::WHITE);
    }
    out.write_batch(asked);
    Ok(())
}

fn tabs_ui(ui: &mut egui::Ui, state: &mut PanelState, out: &mut Vec<UiCommand>) {
    ui.horizontal(|ui| {
        for t in Panel::ALL {
            let label = match t {
                Panel::Scene => "Scene",
                Panel::Training => "Training",
                Panel::Evaluation => "Evaluation",
                Panel::Novelty => "Novelty",
            };
            if ui.selectable_label(state.tab == t, label).clicked() {
                out.push(UiCommand::Window(WindowCommand::OpenPanel(t)));
            }
        }
    });
}

/// The running job's progress, its Pause and Stop, and the recording toggle, under every tab.
fn job_bar_ui(root: &mut egui::Ui, jobs: &Jobs, hint: Option<&str>, out: &mut Vec<UiCommand>) {
    egui::Panel::bottom("jobs").show(root, |ui| {
        if let Some(h) = hint {
            ui.colored_label(egui::Color32::from_rgb(255, 200, 80), h);
        }
        ui.horizontal(|ui| {
            match jobs.running() {
                Some(kind) => {
                    let (done, total) = progress(jobs, kind);
                    let frac = if total > 0 {
                        done as f32 / total as f32
                    } else {
                        0.0
                    };
                    ui.label(format!(
                        "{} {:.0} s",
                        kind.noun(),
                        jobs.running_seconds().unwrap_or(0.0)
                    ));
                    ui.add(
                        egui::ProgressBar::new(frac)
                            .desired_width(260.0)
                            .text(format!("{done}/{total}")),
                    );
                    let paused = jobs.paused();
                    if ui
                        .button(if paused { "Continue" } else { "Pause" })
                        .clicked()
                    {
                        out.push(UiCommand::Job(JobCommand::Pause(!paused)));
                    }
                    if ui.button("Stop").clicked() {
                        out.push(UiCommand::Job(JobCommand::Stop));
                    }
                }
                None => {
                    let last = jobs.history.last().map_or_else(
                        || "no job yet".to_owned(),
                        |r| {
                            let status = format!("{:?}", r.status).to_lowercase();
                            format!(
                                "last job: {} {status} after {:.1} s",
                                r.kind.noun(),
                                r.seconds
                            )
                        },
                    );
                    ui.label(last);
                }
            }
            ui.separator();
            recording_ui(ui, jobs, out);
        });
    });
}

/// Work done and in all of the running job, in its own units.
fn progress(jobs: &Jobs, kind: super::jobs::JobKind) -> (u64, u64) {
    use super::jobs::{JobKind, read};
    match kind {
        JobKind::Train => {
            let f = read(&jobs.train);
            (f.steps_done, f.total)
        }
        JobKind::Evaluate => {
            let f = read(&jobs.eval);
            let done: usize = f.objects.iter().map(|o| o.records.len()).sum();
            (done as u64, (f.attempts * f.objects.len()) as u64)
        }
        JobKind::Novelty => {
            let f = read(&jobs.novelty);
            (f.epochs_done, f.epochs_total)
        }
        JobKind::Curriculum => {
            let f = read(&jobs.curriculum);
            (f.epochs_done, f.epochs_total)
        }
    }
}

fn recording_ui(ui: &mut egui::Ui, jobs: &Jobs, out: &mut Vec<UiCommand>) {
    let id = egui::Id::new("recording-path");
    let mut path: String = ui
        .data_mut(|d| d.get_temp(id))
        .unwrap_or_else(|| "session.rrd".to_owned());
    match &jobs.recorder {
        Some((_, at)) => {
            ui.label(format!("recording to {at}"));
            if ui.button("Stop recording").clicked() {
                out.push(UiCommand::Job(JobCommand::Record(None)));
            }
        }
        None => {
            ui.add(egui::TextEdit::singleline(&mut path).desired_width(140.0));
            if ui
                .button("Record")
                .on_hover_text("the scene from now on, and every job started while recording")
                .clicked()
            {
                out.push(UiCommand::Job(JobCommand::Record(Some(
                    path.clone().into(),
                ))));
            }
        }
    }
    ui.data_mut(|d| d.insert_temp(id, path));
}

fn controls_ui(ui: &mut egui::Ui, state: &mut PanelState, v: &View, out: &mut Vec<UiCommand>) {
    ui.heading("stackplay");
    ui.horizontal(|ui| {
        let paused = v.rate.paused;
        if ui
            .button(if paused { "▶ Resume" } else { "⏸ Pause" })
            .clicked()
        {
            out.push(UiCommand::World(WorldCommand::Pause(!paused)));
        }
        if ui.button("Step").clicked() {
            out.push(UiCommand::World(WorldCommand::Step));
        }
        if ui.button("Reset episode").clicked() {
            out.push(UiCommand::World(WorldCommand::ResetEpisode));
        }
    });
    let ff = matches!(v.rate.mode, SimMode::FastForward { .. });
    ui.horizontal(|ui| {
        let mut speed = v.speed;
        let slider = ui.add_enabled(
            !ff,
            egui::Slider::new(&mut speed, 0.1..=1.0).text("× real time"),
        );
        if slider.changed() {
            out.push(UiCommand::World(WorldCommand::SetSpeed(speed)));
        }
    });
    let mut fast = ff;
    if ui.checkbox(&mut fast, "Fast-forward").changed() {
        out.push(UiCommand::World(WorldCommand::FastForward(fast)));
    }
    let mut scale = v.render_scale;
    let slider = egui::Slider::new(&mut scale, RenderScale::MIN..=1.0)
        .text("3D resolution")
        .custom_formatter(|s, _| format!("{:.0}%", s * 100.0));
    if ui.add(slider).changed() {
        out.push(UiCommand::Window(WindowCommand::RenderScale(scale)));
    }
    egui::ComboBox::from_label("theme")
        .selected_text(&v.settings.theme.pred)
        .show_ui(ui, |ui| {
            for t in &v.session.scene.file.themes {
                if ui
                    .selectable_label(*t == v.settings.theme.pred, t)
                    .clicked()
                {
                    out.push(UiCommand::World(WorldCommand::SelectObject(t.clone())));
                }
            }
        });
    ui.horizontal(|ui| {
        ui.label(format!("seed {}", v.session.seed));
        ui.add(egui::TextEdit::singleline(&mut state.seed_text).desired_width(60.0));
        if ui.button("Set").clicked()
            && let Ok(s) = state.seed_text.trim().parse()
        {
            out.push(UiCommand::World(WorldCommand::Seed(s)));
        }
    });
    ui.label(format!("playing: {}", v.session.player.label()));
    ui.horizontal(|ui| {
        if ui.button("Centred").clicked() {
            out.push(UiCommand::World(WorldCommand::PlayPolicy(Play::Centred)));
        }
        if ui.button("Random").clicked() {
            out.push(UiCommand::World(WorldCommand::PlayPolicy(Play::Random)));
        }
        if !matches!(v.session.player, Player::Person) && ui.button("Stop").clicked() {
            out.push(UiCommand::World(WorldCommand::StopPolicy));
        }
    });
    if let Some(p) = path_field_ui(ui, &mut state.policy_dir, "policy directory", "Play") {
        out.push(UiCommand::World(WorldCommand::PlayPolicy(Play::from(p))));
    }
    if ui.button("Reset camera (R)").clicked() {
        out.push(UiCommand::Window(WindowCommand::ResetCamera));
    }
}

/// A path field with a button; the path when the button is pressed on a non-empty field.
fn path_field_ui(ui: &mut egui::Ui, text: &mut String, hint: &str, button: &str) -> Option<String> {
    ui.horizontal(|ui| {
        ui.add(
            egui::TextEdit::singleline(text)
                .hint_text(hint)
                .desired_width(170.0),
        );
        (ui.button(button).clicked() && !text.is_empty()).then(|| text.clone())
    })
    .inner
}

fn drag(ui: &mut egui::Ui, label: &str, value: &mut f32, speed: f64) {
    ui.horizontal(|ui| {
        ui.label(label);
        ui.add(egui::DragValue::new(value).speed(speed));
    });
}

fn scene_ui(ui: &mut egui::Ui, state: &mut PanelState, v: &View, out: &mut Vec<UiCommand>) {
    egui::CollapsingHeader::new("Physics, jitter and settling").show(ui, |ui| {
        let form = state.form.get_or_insert_with(|| v.settings.scene.clone());
        drag(ui, "gravity (m/s²)", &mut form.physics.gravity, 0.1);
        drag(
            ui,
            "angular damping",
            &mut form.physics.angular_damping,
            0.05,
        );
        drag(ui, "linear damping", &mut form.physics.linear_damping, 0.05);
        drag(ui, "jitter base (N s)", &mut form.jitter.base, 1e-5);
        ui.checkbox(
            &mut form.jitter.scale_with_footprint,
            "jitter scales with footprint",
        );
        drag(ui, "settle limit (s)", &mut form.settle.limit_s, 0.1);
        drag(ui, "quiet for (s)", &mut form.settle.quiet_s, 0.01);
        drag(ui, "on the ground for (s)", &mut form.settle.ground_s, 0.01);
        drag(
            ui,
            "still below (m/s)",
            &mut form.settle.linear_threshold,
            0.001,
        );
        drag(
            ui,
            "still below (rad/s)",
            &mut form.settle.angular_threshold,
            0.01,
        );
        ui.horizontal(|ui| {
            ui.label("attempts per episode");
            ui.add(egui::DragValue::new(&mut form.attempts_per_episode).range(1..=100));
        });
        ui.horizontal(|ui| {
            if ui.button("Apply").clicked() {
                out.push(UiCommand::World(WorldCommand::EditScene(Box::new(
                    form.clone(),
                ))));
            }
            if ui.button("Undo edits").clicked() {
                *form = v.settings.scene.clone();
            }
        });
        if let Some(p) = path_field_ui(
            ui,
            &mut state.scene_path,
            "scenes/mine.ron",
            "Save as scene",
        ) {
            out.push(UiCommand::World(WorldCommand::SaveScene(p.into())));
        }
    });
}

fn outcome_colour(o: Outcome) -> egui::Color32 {
    match o {
        Outcome::Stacked => egui::Color32::from_rgb(90, 200, 110),
        Outcome::Fell => egui::Color32::from_rgb(240, 170, 60),
        Outcome::Missed => egui::Color32::from_rgb(230, 80, 80),
    }
}

fn attempts_ui(ui: &mut egui::Ui, state: &mut PanelState, v: &View, out: &mut Vec<UiCommand>) {
    ui.label(format!(
        "This session: {} attempts",
        v.session.attempts.len()
    ));
    if let Some(p) = path_field_ui(
        ui,
        &mut state.save_dir,
        "recordings/my-play",
        "Save as dataset",
    ) {
        out.push(UiCommand::World(WorldCommand::SaveAttempts(p.into())));
    }
    egui::Grid::new("attempts").striped(true).show(ui, |ui| {
        for h in ["who", "object", "ep", "action", "outcome", "reward"] {
            ui.strong(h);
        }
        ui.end_row();
        for a in v.session.attempts.iter().rev().take(200) {
            ui.label(format!("{:?}", a.by).to_lowercase());
            ui.label(&a.object);
            ui.label(a.record.episode.to_string());
            ui.label(format!(
                "({:.0}, {:.0})",
                a.record.action[0], a.record.action[1]
            ));
            ui.colored_label(outcome_colour(a.outcome), format!("{:?}", a.outcome));
            ui.label(format!("{}", a.record.reward));
            ui.end_row();
        }
    });
}

fn hud_ui(ctx: &egui::Context, v: &View) {
    let s = v.session;
    let cum = v.cycle.cum_reward();
    let sim_per_wall = if v.load.wall.as_secs_f32() > 0.0 && v.fps > 0.0 {
        v.load.steps as f32 * v.clock.dt * v.fps
    } else {
        0.0
    };
    egui::Area::new("hud".into())
        .anchor(egui::Align2::RIGHT_TOP, egui::vec2(-12.0, 12.0))
        .show(ctx, |ui| {
            egui::Frame::popup(ui.style()).show(ui, |ui| {
                ui.label(format!("object   {}", v.settings.theme.pred));
                ui.label(format!(
                    "episode  {}   attempt {}",
                    v.cycle.episode(),
                    v.cycle.attempt()
                ));
                ui.label(format!("reward   {cum}"));
                let objects = v.settings.scene.tower.objects;
                if objects > 2 {
                    ui.label(format!("tower    {} of {objects}", v.cycle.height()));
                }
                if let Some(aim) = &s.aim {
                    ui.label(format!(
                        "aiming   ({:.1}, {:.1})",
                        aim.action[0], aim.action[1]
                    ));
                }
                ui.label(format!("sim time {:.2} s", v.clock.seconds()));
                ui.label(format!(
                    "speed    {sim_per_wall:.2}× real time, {} steps/frame, {:.0} fps",
                    v.load.steps, v.fps
                ));
            });
        });
    if let Some(a) = &s.last {
        let text = format!(
            "{}  {}",
            match a.outcome {
                Outcome::Stacked => "STACKED",
                Outcome::Fell => "FELL",
                Outcome::Missed => "MISSED",
            },
            a.record.reward
        );
        egui::Area::new("banner".into())
            .anchor(egui::Align2::CENTER_TOP, egui::vec2(120.0, 16.0))
            .show(ctx, |ui| {
                ui.label(
                    egui::RichText::new(text)
                        .size(28.0)
                        .strong()
                        .color(outcome_colour(a.outcome)),
                );
            });
    }
}
