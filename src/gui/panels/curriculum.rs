//! The novelty panel's curriculum tab: the order of candidates (or `all`) and the strategy,
//! beside the panel's form; then, as stages end, each stage's verdict and the embeddings of
//! every object met so far (start classes filled, candidates hollow), stage by stage for
//! any order and repetition; once done, every order's verdicts with their intervals and
//! what the start classes kept, stage by stage.

use bevy_egui::egui;
use egui_plot::{Legend, Line, Plot, PlotPoints};

use super::novelty_form::Form;
use super::plots::{self, HELD_OUT_LINE, START_LINE};
use crate::command::{JobCommand, UiCommand};
use crate::gui::jobs::curriculum::CurriculumFeed;
use crate::gui::jobs::{JobKind, Jobs, read};
use crate::novelty::curriculum::{CurriculumRequest, CurriculumResult, OrderResult, Strategy};
use crate::novelty::experiment::Truth;

/// The tab's own settings and which stage it shows.
#[derive(Debug, Clone)]
pub struct CurriculumTab {
    /// `all` or one comma-separated order of candidates.
    pub(super) order: String,
    pub(super) strategy: Strategy,
    /// The order, repetition and stage shown.
    shown_order: usize,
    rep: usize,
    stage: usize,
}

impl Default for CurriculumTab {
    fn default() -> Self {
        Self {
            order: "all".to_owned(),
            strategy: Strategy::Finetune,
            shown_order: 0,
            rep: 0,
            stage: usize::MAX,
        }
    }
}

impl CurriculumTab {
    /// Shows what `c` asked for, from its first order's last stage.
    pub(super) fn set(&mut self, c: &CurriculumRequest) {
        *self = Self {
            order: c.order.clone(),
            strategy: c.strategy,
            ..Self::default()
        };
    }
}

/// Draws the tab under the panel's form.
pub(super) fn ui(ui: &mut egui::Ui, f: &mut Form, jobs: &Jobs, out: &mut Vec<UiCommand>) {
    ui.horizontal(|ui| {
        ui.label("order");
        ui.add(
            egui::TextEdit::singleline(&mut f.curriculum.order)
                .hint_text("all, or e.g. cylinder,capsule,small_cube"),
        );
        for s in Strategy::ALL {
            ui.radio_value(&mut f.curriculum.strategy, s, s.name());
        }
    });
    let running = jobs.running() == Some(JobKind::Curriculum);
    if ui
        .add_enabled(!running, egui::Button::new("Run curriculum"))
        .clicked()
    {
        out.push(UiCommand::Job(JobCommand::Curriculum(
            f.curriculum_request(),
        )));
    }
    let feed = read(&jobs.curriculum);
    if feed.orders.is_empty() {
        ui.label("Tick the start classes, name an order and run: each stage shows as it ends.");
        return;
    }
    ui.label(&feed.title);
    if let Some(p) = &feed.written {
        ui.label(format!("results written to {}", p.display()));
    }
    let tab = &mut f.curriculum;
    tab.shown_order = tab.shown_order.min(feed.orders.len() - 1);
    let shown = feed
        .result
        .as_ref()
        .and_then(|r| Some((r, r.orders.get(tab.shown_order)?)));
    match shown {
        Some((r, o)) => {
            orders_table(ui, r);
            held_out_plot(ui, o);
        }
        None => {
            let all = feed.orders.len() * feed.reps * (feed.candidates + 1);
            ui.label(format!("{} of {all} stages done", feed.stages.len()));
        }
    }
    stage_ui(ui, tab, &feed);
    if let Some((_, o)) = shown {
        stages_table(ui, o);
    }
}

/// Per order: its verdicts' accuracy with the interval, and the start classes' held-out
/// accuracy before and after.
fn orders_table(ui: &mut egui::Ui, r: &CurriculumResult) {
    egui::Grid::new("curriculum-orders")
        .striped(true)
        .show(ui, |ui| {
            for h in [
                "order",
                "verdicts right",
                "95% CI",
                "all right",
                "start held-out",
                "forgetting",
            ] {
                ui.strong(h);
            }
            ui.end_row();
            for o in &r.orders {
                ui.label(o.order.join(" -> "));
                ui.label(format!("{:.2}", o.accuracy));
                ui.label(format!("[{:.2}, {:.2}]", o.ci95[0], o.ci95[1]));
                ui.label(format!("{:.2}", o.all_right));
                let end = o.start_dev_accuracy - o.forgetting;
                ui.label(format!("{:.2} -> {end:.2}", o.start_dev_accuracy));
                ui.label(format!("{:.2}", o.forgetting));
                ui.end_row();
            }
        });
}

/// The chosen order, repetition and stage: its verdict and its embeddings.
fn stage_ui(ui: &mut egui::Ui, tab: &mut CurriculumTab, feed: &CurriculumFeed) {
    ui.horizontal(|ui| {
        ui.label("order");
        egui::ComboBox::from_id_salt("curriculum-order-shown")
            .selected_text(feed.orders[tab.shown_order].replace('-', " -> "))
            .show_ui(ui, |ui| {
                for (i, o) in feed.orders.iter().enumerate() {
                    ui.selectable_value(&mut tab.shown_order, i, o.replace('-', " -> "));
                }
            });
        ui.label("repetition");
        ui.add(egui::DragValue::new(&mut tab.rep).range(0..=feed.reps.saturating_sub(1)));
        tab.stage = tab.stage.min(feed.candidates);
        ui.add(egui::Slider::new(&mut tab.stage, 0..=feed.candidates).text("stage"));
    });
    let label = &feed.orders[tab.shown_order];
    let shown = feed
        .stages
        .iter()
        .find(|s| s.order == *label && s.rep == tab.rep && s.stage == tab.stage);
    let Some(s) = shown else {
        ui.label("that stage has not ended yet");
        return;
    };
    ui.label(s.verdict.as_deref().map_or_else(
        || format!("stage 0: the start classes {}", feed.start.join(", ")),
        str::to_owned,
    ));
    super::embeddings::scatter(
        ui,
        &format!("curriculum-{label}-{}-{}", tab.rep, tab.stage),
        &feed.objects,
        &s.scatter,
        |n| feed.start.iter().any(|k| k == n),
    );
}

/// Per stage of an order, over the repetitions: the verdicts and the held-out accuracy.
fn stages_table(ui: &mut egui::Ui, o: &OrderResult) {
    egui::Grid::new("curriculum-stages")
        .striped(true)
        .show(ui, |ui| {
            for h in [
                "stage",
                "candidate",
                "truth",
                "right",
                "95% CI",
                "judged novel",
                "held-out",
            ] {
                ui.strong(h);
            }
            ui.end_row();
            for (k, st) in o.stages.iter().enumerate() {
                ui.label((k + 1).to_string());
                ui.label(&st.candidate);
                ui.label(match st.truth {
                    Truth::Novel => "novel",
                    Truth::Known => "known",
                });
                ui.label(format!("{:.2}", st.accuracy));
                ui.label(format!("[{:.2}, {:.2}]", st.ci95[0], st.ci95[1]));
                ui.label(format!("{:.2}", st.novel_share));
                ui.label(format!("{:.2}", st.dev_accuracy));
                ui.end_row();
            }
        });
}

/// Held-out accuracy of the order shown after each stage (0: the start classes alone), on
/// every class and on the start classes: what learning the candidates cost.
fn held_out_plot(ui: &mut egui::Ui, o: &OrderResult) {
    let at = |f: fn(&crate::novelty::curriculum::StageSummary) -> f64| -> Vec<[f64; 2]> {
        std::iter::once([0.0, o.start_dev_accuracy])
            .chain(
                o.stages
                    .iter()
                    .enumerate()
                    .map(|(k, s)| [(k + 1) as f64, f(s)]),
            )
            .collect()
    };
    let names = std::iter::once("start".to_owned())
        .chain(o.stages.iter().map(|s| s.candidate.clone()))
        .collect();
    Plot::new(format!("curriculum-held-out-{}", o.order.join("-")))
        .height(160.0)
        .legend(Legend::default())
        .include_y(0.0)
        .include_y(1.0)
        .y_axis_label("held-out accuracy")
        .x_axis_formatter(plots::categories(names))
        .show(ui, |p| {
            p.line(
                Line::new("every class", PlotPoints::from(at(|s| s.dev_accuracy)))
                    .color(HELD_OUT_LINE)
                    // wider, under the start classes' line, so both show where they meet
                    .width(6.0),
            );
            p.line(
                Line::new(
                    "start classes",
                    PlotPoints::from(at(|s| s.start_dev_accuracy)),
                )
                .color(START_LINE)
                .width(2.5),
            );
        });
}
