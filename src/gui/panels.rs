//! The window's panels: controls, scene values and the session's attempts on the left, a
//! HUD and the outcome banner over the scene. Panels only draw and ask: every button
//! pushes a `UiCommand`.

use bevy::prelude::*;
use bevy_egui::{EguiContexts, egui};

use super::command::UiCommand;
use super::session::{Player, Session};
use super::{Speed, Stats};
use crate::scene::SceneFile;
use crate::sim::drive::{SimLoad, SimMode, SimRate};
use crate::sim::{AttemptCycle, Outcome, SimClock, SimSettings};

/// What the panels keep between frames (text fields, the scene form).
#[derive(Resource, Default)]
pub struct PanelState {
    policy_dir: String,
    save_dir: String,
    scene_path: String,
    seed_text: String,
    form: Option<SceneFile>,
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
    speed: Res<Speed>,
    stats: Res<Stats>,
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
    egui::Panel::left("controls")
        .resizable(true)
        .default_size(300.0)
        .show(&mut root, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                controls_ui(ui, &mut state, &view, &mut asked);
                ui.separator();
                scene_ui(ui, &mut state, &view, &mut asked);
                ui.separator();
                attempts_ui(ui, &mut state, &view, &mut asked);
            });
        });
    hud_ui(ctx, &view);
    out.write_batch(asked);
    Ok(())
}

fn controls_ui(ui: &mut egui::Ui, state: &mut PanelState, v: &View, out: &mut Vec<UiCommand>) {
    ui.heading("stackplay");
    ui.horizontal(|ui| {
        let paused = v.rate.paused;
        if ui
            .button(if paused { "▶ Resume" } else { "⏸ Pause" })
            .clicked()
        {
            out.push(UiCommand::Pause(!paused));
        }
        if ui.button("Step").clicked() {
            out.push(UiCommand::Step);
        }
        if ui.button("Reset episode").clicked() {
            out.push(UiCommand::ResetEpisode);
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
            out.push(UiCommand::SetSpeed(speed));
        }
    });
    let mut fast = ff;
    if ui.checkbox(&mut fast, "Fast-forward").changed() {
        out.push(UiCommand::FastForward(fast));
    }
    egui::ComboBox::from_label("theme")
        .selected_text(&v.settings.theme.pred)
        .show_ui(ui, |ui| {
            for t in &v.session.scene.file.themes {
                if ui
                    .selectable_label(*t == v.settings.theme.pred, t)
                    .clicked()
                {
                    out.push(UiCommand::SelectObject(t.clone()));
                }
            }
        });
    ui.horizontal(|ui| {
        ui.label(format!("seed {}", v.session.seed));
        ui.add(egui::TextEdit::singleline(&mut state.seed_text).desired_width(60.0));
        if ui.button("Set").clicked()
            && let Ok(s) = state.seed_text.trim().parse()
        {
            out.push(UiCommand::Seed(s));
        }
    });
    ui.label(format!("playing: {}", v.session.player.label()));
    ui.horizontal(|ui| {
        if ui.button("Centred").clicked() {
            out.push(UiCommand::PlayPolicy("centred".into()));
        }
        if ui.button("Random").clicked() {
            out.push(UiCommand::PlayPolicy("random".into()));
        }
        if !matches!(v.session.player, Player::Person) && ui.button("Stop").clicked() {
            out.push(UiCommand::StopPolicy);
        }
    });
    if let Some(p) = path_field_ui(ui, &mut state.policy_dir, "policy directory", "Play") {
        out.push(UiCommand::PlayPolicy(p));
    }
    if ui.button("Reset camera (R)").clicked() {
        out.push(UiCommand::ResetCamera);
    }
    if let Some(h) = &v.session.hint {
        ui.colored_label(egui::Color32::from_rgb(255, 200, 80), h);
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
                out.push(UiCommand::EditScene(Box::new(form.clone())));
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
            out.push(UiCommand::SaveScene(p));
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
        out.push(UiCommand::SaveAttempts(p));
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
