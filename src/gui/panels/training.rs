//! The training panel: preset, algorithm, steps and seed; Start, Pause, Stop and Resume;
//! the reward curve and the losses as training runs.

use std::sync::atomic::Ordering;

use bevy_egui::egui;
use egui_plot::{Legend, Line, Plot, PlotPoints};

use super::View;
use super::plots::{self, TRAIN_LINE};
use crate::agents::td3::Algorithm;
use crate::command::{JobCommand, TrainCommand, UiCommand};
use crate::gui::jobs::train::TrainFeed;
use crate::gui::jobs::{JobKind, Jobs, read};

/// The training form.
#[derive(Debug, Clone)]
pub struct Form {
    preset: String,
    algo: Algorithm,
    /// 0: the preset's.
    steps: u64,
    seed: u64,
    out: String,
    /// A policy directory to start from (fine-tuning); empty: fresh networks.
    init_from: String,
    losses: bool,
}

impl Default for Form {
    fn default() -> Self {
        Self {
            preset: String::new(),
            algo: Algorithm::Td3,
            steps: 0,
            seed: 0,
            out: "policies/mine".to_owned(),
            init_from: String::new(),
            losses: false,
        }
    }
}

impl Form {
    /// Shows what `c` asked for (a script's job, as if typed in).
    pub fn set(&mut self, c: &TrainCommand) {
        self.preset = c.preset.clone();
        self.algo = c.algo;
        self.steps = c.steps.unwrap_or(self.steps);
        self.seed = c.seed;
        self.out = c.out.display().to_string();
        self.init_from = c
            .init_from
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_default();
    }

    fn command(&self) -> TrainCommand {
        TrainCommand {
            preset: self.preset.clone(),
            algo: self.algo,
            steps: (self.steps > 0).then_some(self.steps),
            seed: self.seed,
            out: self.out.clone().into(),
            init_from: (!self.init_from.trim().is_empty()).then(|| self.init_from.trim().into()),
        }
    }
}

fn form_ui(ui: &mut egui::Ui, f: &mut Form, v: &View) {
    let presets = &v.session.scene.file.presets;
    if !presets.contains_key(&f.preset)
        && let Some((name, p)) = presets.iter().next()
    {
        f.preset = name.clone();
        f.steps = p.steps;
    }
    egui::Grid::new("train-form").num_columns(2).show(ui, |ui| {
        ui.label("preset");
        egui::ComboBox::from_id_salt("preset")
            .selected_text(&f.preset)
            .show_ui(ui, |ui| {
                for (name, p) in presets {
                    if ui.selectable_label(*name == f.preset, name).clicked() {
                        f.preset = name.clone();
                        f.steps = p.steps;
                    }
                }
            });
        ui.end_row();
        ui.label("algorithm");
        ui.horizontal(|ui| {
            ui.radio_value(&mut f.algo, Algorithm::Td3, "TD3");
            ui.radio_value(&mut f.algo, Algorithm::Ddpg, "DDPG");
        });
        ui.end_row();
        ui.label("steps");
        ui.add(
            egui::DragValue::new(&mut f.steps)
                .range(1..=1_000_000)
                .speed(10),
        );
        ui.end_row();
        ui.label("seed");
        ui.add(egui::DragValue::new(&mut f.seed));
        ui.end_row();
        ui.label("policy directory");
        ui.text_edit_singleline(&mut f.out);
        ui.end_row();
        ui.label("start from");
        ui.add(
            egui::TextEdit::singleline(&mut f.init_from).hint_text("fresh (or a policy directory)"),
        )
        .on_hover_text("fine-tune: begin with this policy's networks, as `train --init-from`");
        ui.end_row();
    });
}

/// Draws the panel.
pub fn ui(ui: &mut egui::Ui, f: &mut Form, v: &View, jobs: &Jobs, out: &mut Vec<UiCommand>) {
    ui.heading("Training");
    form_ui(ui, f, v);
    let training = jobs.running() == Some(JobKind::Train);
    ui.horizontal(|ui| buttons_ui(ui, f, jobs, training, out));
    let feed = read(&jobs.train);
    if feed.title.is_empty() {
        ui.label("Start trains a policy here as `stackplay train` does; the policy directory is written when it ends.");
        return;
    }
    ui.label(&feed.title);
    progress_ui(ui, &feed, training);
    ui.horizontal(|ui| {
        ui.selectable_value(&mut f.losses, false, "Reward");
        ui.selectable_value(&mut f.losses, true, "Losses");
    });
    if f.losses {
        losses_plot(ui, &feed);
    } else {
        plots::reward_plot(
            ui,
            "train-reward",
            &feed.episodes,
            TRAIN_LINE,
            "timestep",
            300.0,
        );
    }
}

/// Start, Resume, Pause (or Continue), Stop and the watch toggle.
fn buttons_ui(ui: &mut egui::Ui, f: &Form, jobs: &Jobs, training: bool, out: &mut Vec<UiCommand>) {
    if ui
        .add_enabled(!training, egui::Button::new("Start"))
        .clicked()
    {
        out.push(UiCommand::Job(JobCommand::Train(f.command())));
    }
    if ui
        .add_enabled(!training, egui::Button::new("Resume"))
        .on_hover_text("continue the stopped run in the policy directory")
        .clicked()
    {
        out.push(UiCommand::Job(JobCommand::ResumeTrain(f.command())));
    }
    let paused = jobs.paused();
    if ui
        .add_enabled(
            training,
            egui::Button::new(if paused { "Continue" } else { "Pause" }),
        )
        .clicked()
    {
        out.push(UiCommand::Job(JobCommand::Pause(!paused)));
    }
    if ui
        .add_enabled(training, egui::Button::new("Stop"))
        .on_hover_text("save a checkpoint that Resume continues")
        .clicked()
    {
        out.push(UiCommand::Job(JobCommand::Stop));
    }
    let mut watch = jobs.watch.load(Ordering::Relaxed);
    if ui.checkbox(&mut watch, "watch (real speed)").changed() {
        out.push(UiCommand::Job(JobCommand::WatchTraining(watch)));
    }
}

/// Steps done of the run's total, updates per second and, while it trains, the time left.
fn progress_ui(ui: &mut egui::Ui, feed: &TrainFeed, training: bool) {
    let frac = if feed.total > 0 {
        feed.steps_done as f32 / feed.total as f32
    } else {
        0.0
    };
    let left = feed
        .seconds_left()
        .filter(|_| training)
        .map_or_else(String::new, |s| format!(", {s:.0} s left"));
    ui.add(egui::ProgressBar::new(frac).text(format!(
        "{}/{} steps, {:.0} updates/s{left}",
        feed.steps_done,
        feed.total,
        feed.updates_per_second()
    )));
}

/// The critic's and the actor's loss by timestep, each thinned to what the plot's last
/// frame could show apart (one loss an update: a long run has tens of thousands).
fn losses_plot(ui: &mut egui::Ui, feed: &TrainFeed) {
    let id = "train-losses";
    let cell = plots::last_cell(ui, id);
    let thin = |line: &[[f64; 2]]| match cell {
        Some(c) => plots::thin_line(line, c[0]),
        None => line.to_vec(),
    };
    let (critic, actor) = (thin(&feed.critic_loss), thin(&feed.actor_loss));
    let shown = Plot::new(id)
        .height(300.0)
        .legend(Legend::default())
        .x_axis_label("timestep")
        .y_axis_label("loss")
        .show(ui, |p| {
            p.line(
                Line::new("critic", PlotPoints::from(critic))
                    .color(TRAIN_LINE)
                    .width(2.0),
            );
            p.line(
                Line::new("actor", PlotPoints::from(actor))
                    .color(plots::colour(0))
                    .width(2.0),
            );
        });
    plots::keep_cell(ui, id, &shown.transform);
}
