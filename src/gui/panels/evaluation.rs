//! The evaluation panel: a policy, the objects it plays with, timesteps and seed; per object
//! its progress, its reward per episode with the running mean, and a summary table.

use bevy_egui::egui;

use super::View;
use super::plots::{self, EVAL_LINE};
use crate::command::{EvalCommand, JobCommand, UiCommand};
use crate::gui::jobs::{JobKind, Jobs, read};
use crate::gui::recent::{self, Recent};
use crate::sim::behaviour::{RunSummary, episode_rewards};

/// The evaluation form.
#[derive(Debug, Clone)]
pub struct Form {
    policy: String,
    /// Objects left out (all are in by default).
    unticked: Vec<String>,
    steps: usize,
    seed: u64,
    out: String,
    /// Policy directories under the working directory.
    recent: Recent,
}

impl Default for Form {
    fn default() -> Self {
        Self {
            policy: "policies/mine".to_owned(),
            unticked: Vec::new(),
            steps: 1000,
            seed: 0,
            out: "datasets/mine".to_owned(),
            recent: Recent::new(crate::agents::policy::POLICY_JSON),
        }
    }
}

impl Form {
    /// Shows what `c` asked for (a script's job, as if typed in).
    pub fn set(&mut self, c: &EvalCommand, themes: &[String]) {
        self.policy = c.policy.display().to_string();
        self.unticked = themes
            .iter()
            .filter(|t| !c.objects.is_empty() && !c.objects.contains(t))
            .cloned()
            .collect();
        self.steps = c.steps;
        self.seed = c.seed;
        self.out = c.out.display().to_string();
    }
}

fn form_ui(ui: &mut egui::Ui, f: &mut Form, v: &View, jobs: &Jobs) {
    egui::Grid::new("eval-form").num_columns(2).show(ui, |ui| {
        ui.label("policy directory");
        ui.horizontal(|ui| {
            ui.text_edit_singleline(&mut f.policy);
            let recent = read(&jobs.train).out.display().to_string();
            if !recent.is_empty()
                && recent != f.policy
                && ui.button("last trained").on_hover_text(&recent).clicked()
            {
                f.policy = recent;
            }
            recent::combo(ui, "recent-policies", &mut f.recent, &mut f.policy);
        });
        ui.end_row();
        ui.label("objects");
        ui.horizontal_wrapped(|ui| {
            for t in &v.session.scene.file.themes {
                let mut on = !f.unticked.contains(t);
                if ui.checkbox(&mut on, t).changed() {
                    if on {
                        f.unticked.retain(|u| u != t);
                    } else {
                        f.unticked.push(t.clone());
                    }
                }
            }
        });
        ui.end_row();
        ui.label("timesteps per object");
        ui.add(
            egui::DragValue::new(&mut f.steps)
                .range(1..=100_000)
                .speed(10),
        );
        ui.end_row();
        ui.label("seed");
        ui.add(egui::DragValue::new(&mut f.seed));
        ui.end_row();
        ui.label("dataset directory");
        ui.text_edit_singleline(&mut f.out);
        ui.end_row();
    });
}

/// Draws the panel.
pub fn ui(ui: &mut egui::Ui, f: &mut Form, v: &View, jobs: &Jobs, out: &mut Vec<UiCommand>) {
    ui.heading("Evaluation");
    form_ui(ui, f, v, jobs);
    let running = jobs.running() == Some(JobKind::Evaluate);
    if ui
        .add_enabled(!running, egui::Button::new("Start"))
        .clicked()
    {
        let objects = v
            .session
            .scene
            .file
            .themes
            .iter()
            .filter(|t| !f.unticked.contains(t))
            .cloned()
            .collect();
        out.push(UiCommand::Job(JobCommand::Evaluate(EvalCommand {
            policy: f.policy.clone().into(),
            objects,
            steps: f.steps,
            seed: f.seed,
            out: f.out.clone().into(),
        })));
    }
    let feed = read(&jobs.eval);
    if feed.title.is_empty() {
        ui.label("Start lets the policy play as `stackplay eval` does and writes the dataset.");
        return;
    }
    ui.label(&feed.title);
    if let Some(p) = &feed.written {
        ui.label(format!("dataset written to {}", p.display()));
    }
    table_ui(ui, &feed.objects, v.settings.scene.tower.objects);
    for o in &feed.objects {
        let frac = o.records.len() as f32 / feed.attempts.max(1) as f32;
        ui.add(egui::ProgressBar::new(frac).text(format!(
            "{}: {}/{}",
            o.name,
            o.records.len(),
            feed.attempts
        )));
        let rewards: Vec<[f64; 2]> = episode_rewards(&o.records)
            .into_iter()
            .enumerate()
            .map(|(k, r)| [k as f64, r])
            .collect();
        let line = EVAL_LINE;
        plots::reward_plot(
            ui,
            &format!("eval-{}", o.name),
            &rewards,
            line,
            "episode",
            160.0,
        );
    }
}

/// The evaluation's figures per object; in a tower scene with a column for the full tower.
fn table_ui(ui: &mut egui::Ui, objects: &[crate::gui::jobs::eval::EvalObject], world: u32) {
    egui::Grid::new("eval-table").striped(true).show(ui, |ui| {
        for h in [
            "object",
            "episodes",
            "stacked",
            "first attempt",
            "mean reward",
        ] {
            ui.strong(h);
        }
        if world > 2 {
            ui.strong(format!("tower of {world}"));
        }
        ui.end_row();
        for o in objects {
            let s = RunSummary::of(&o.name, &o.records, world);
            ui.label(&o.name);
            ui.label(s.episodes.to_string());
            ui.label(format!("{:.1}%", 100.0 * s.stacked_fraction));
            ui.label(format!("{:.1}%", 100.0 * s.first_attempt_fraction));
            ui.label(format!("{:.1}", s.mean_episode_reward));
            if let Some(full) = s.towers.last() {
                ui.label(format!("{:.1}%", 100.0 * full.fraction));
            }
            ui.end_row();
        }
    });
}
