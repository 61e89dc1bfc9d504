//! The novelty panel: a dataset, known classes, features, repetitions, threshold, protocol
//! and seed (the form, `novelty_form`); one experiment or the suite, or in the curriculum
//! tab a curriculum (`curriculum`). An experiment's results fill in as repetitions finish:
//! verdicts and D per candidate against T, the dev-test confusion, the dataset's CCA table,
//! the embeddings' PCA scatter, the OOD scores, and for a suite the accuracy bars.

use bevy_egui::egui;
use egui_plot::{Bar, BarChart, HLine, Legend, Line, MarkerShape, Plot, PlotPoints, Points};

use super::novelty_form::{Mode, dataset_ui, form_ui};
use super::plots::{self, THRESHOLD_LINE};
use crate::analysis::stats::wilson_ci95;
use crate::command::{JobCommand, UiCommand};
use crate::dataset::encode::FeatureSet;
use crate::gui::jobs::novelty::{ExperimentView, NoveltyFeed};
use crate::gui::jobs::{JobKind, Jobs, read};
use crate::novelty::experiment::Truth;

pub use super::novelty_form::Form;

/// Draws the panel.
pub fn ui(ui: &mut egui::Ui, f: &mut Form, jobs: &Jobs, out: &mut Vec<UiCommand>) {
    ui.heading("Novelty");
    ui.horizontal(|ui| {
        ui.selectable_value(&mut f.mode, Mode::Experiments, "Experiments");
        ui.selectable_value(&mut f.mode, Mode::Curriculum, "Curriculum")
            .on_hover_text(
                "the classifier meets candidates one at a time and learns each class it finds",
            );
    });
    dataset_ui(ui, f, jobs, out);
    form_ui(ui, f);
    if f.mode == Mode::Curriculum {
        super::curriculum::ui(ui, f, jobs, out);
        return;
    }
    let running = jobs.running() == Some(JobKind::Novelty);
    ui.horizontal(|ui| {
        if ui
            .add_enabled(!running, egui::Button::new("Run experiment"))
            .clicked()
        {
            out.push(UiCommand::Job(JobCommand::Novelty(f.command(None))));
        }
        if ui
            .add_enabled(!running, egui::Button::new("Run the paper's suite A-H"))
            .clicked()
        {
            out.push(UiCommand::Job(JobCommand::Novelty(
                f.command(Some("paper")),
            )));
        }
    });
    let feed = read(&jobs.novelty);
    if feed.experiments.is_empty() {
        ui.label("Tick the known classes and run: results fill in as each repetition finishes.");
        return;
    }
    ui.label(&feed.title);
    if let Some(p) = &feed.written {
        ui.label(format!("results written to {}", p.display()));
    }
    if feed.experiments.len() > 1 {
        suite_bars(ui, &feed);
    }
    f.shown = f.shown.min(feed.experiments.len() - 1);
    egui::ComboBox::from_label("experiment")
        .selected_text(&feed.experiments[f.shown].name)
        .show_ui(ui, |ui| {
            for (i, x) in feed.experiments.iter().enumerate() {
                ui.selectable_value(
                    &mut f.shown,
                    i,
                    format!("{}: known {}", x.name, x.known.join(", ")),
                );
            }
        });
    experiment_ui(ui, &feed, &feed.experiments[f.shown]);
}

/// Per candidate: truth, verdict counts, accuracy with its interval, from the repetitions done.
fn candidates_ui(ui: &mut egui::Ui, feed: &NoveltyFeed, x: &ExperimentView) {
    egui::Grid::new("candidates").striped(true).show(ui, |ui| {
        for h in ["object", "truth", "novel", "known", "accuracy", "95% CI"] {
            ui.strong(h);
        }
        ui.end_row();
        for (o, name) in feed.objects.iter().enumerate() {
            let vs: Vec<_> = x.done.iter().filter_map(|r| r.verdicts.get(o)).collect();
            let Some(truth) = vs.first().map(|v| v.truth) else {
                continue;
            };
            let novel = vs.iter().filter(|v| v.novel).count();
            let right = vs
                .iter()
                .filter(|v| v.novel == (truth == Truth::Novel))
                .count();
            let (lo, hi) = wilson_ci95(right, vs.len());
            ui.label(name);
            ui.label(format!("{truth:?}").to_lowercase());
            ui.label(novel.to_string());
            ui.label((vs.len() - novel).to_string());
            ui.label(format!("{:.2}", right as f64 / vs.len() as f64));
            ui.label(format!("[{lo:.2}, {hi:.2}]"));
            ui.end_row();
        }
    });
}

/// One object's D values in the strip plot: the finite ones as dots, the infinite or
/// undefined ones as triangles at the top; each point's repetition, for hovering.
struct Strip {
    name: String,
    colour: egui::Color32,
    dots: Vec<[f64; 2]>,
    dot_reps: RepDs,
    tops: Vec<[f64; 2]>,
    top_reps: RepDs,
}

/// Repetitions and their D, in the order of a strip's points.
type RepDs = Vec<(usize, f64)>;

/// The strip plot's vertical axis: log10 D (D spans many orders of magnitude).
fn log_d(d: f64) -> f64 {
    d.max(1e-3).log10()
}

/// Each object's points of the strip plot, its repetitions spread across its column.
fn strips(feed: &NoveltyFeed, x: &ExperimentView) -> Vec<Strip> {
    let verdicts = x.done.iter().flat_map(|r| &r.verdicts);
    let top = log_d(
        verdicts
            .map(|v| v.dissimilarity)
            .filter(|d| d.is_finite())
            .fold(10.0 * x.threshold.unwrap_or(1.0), f64::max),
    ) + 0.5;
    let spread = |k: usize| {
        if x.reps > 1 {
            0.3 * (k as f64 / (x.reps - 1) as f64 - 0.5)
        } else {
            0.0
        }
    };
    let strip = |(o, name): (usize, &String)| {
        let (tops, dots): (RepDs, RepDs) = x
            .done
            .iter()
            .filter_map(|r| r.verdicts.get(o).map(|v| (r.rep, v.dissimilarity)))
            .partition(|(_, d)| !d.is_finite());
        let at = |k: usize, y: f64| [o as f64 + spread(k), y];
        Strip {
            name: name.clone(),
            colour: plots::colour(o),
            dots: dots.iter().map(|&(k, d)| at(k, log_d(d))).collect(),
            tops: tops.iter().map(|&(k, _)| at(k, top)).collect(),
            dot_reps: dots,
            top_reps: tops,
        }
    };
    feed.objects.iter().enumerate().map(strip).collect()
}

/// D of every repetition per candidate, with T marked; where D is infinite or undefined
/// (the outlier ratio is infinite) a triangle at the top stands for it. The columns name the
/// objects, so there is no legend to cover points; hovering a point names its object,
/// repetition and D.
fn strip_plot(ui: &mut egui::Ui, feed: &NoveltyFeed, x: &ExperimentView) {
    let strips = strips(feed, x);
    let infinite = |name: &str| format!("{name} (D infinite)");
    let mut lookup: Vec<(String, RepDs)> = Vec::new();
    for s in &strips {
        lookup.push((s.name.clone(), s.dot_reps.clone()));
        lookup.push((infinite(&s.name), s.top_reps.clone()));
    }
    Plot::new(format!("strip-{}", x.name))
        .height(180.0)
        .y_axis_label(match x.threshold {
            Some(t) => format!("D (log scale); line: T = {t}"),
            None => "D (log scale); T calibrated per repetition".to_owned(),
        })
        .y_axis_formatter(|m, _| format!("{:.0e}", 10f64.powf(m.value)))
        .x_axis_formatter(plots::categories(feed.objects.clone()))
        .label_formatter(move |pos| match pos {
            egui_plot::HoverPosition::NearDataPoint {
                plot_name, index, ..
            } => {
                let (rep, d) = lookup
                    .iter()
                    .find(|(n, _)| n == plot_name)
                    .and_then(|(_, r)| r.get(*index))?;
                // a D that rounds to zero (often -0 or -1e-17 from the cosines) reads 0
                let d = if d.abs() < 5e-5 { 0.0 } else { *d };
                Some(if d.is_finite() {
                    format!("{plot_name}, repetition {rep}: D = {d:.4}")
                } else {
                    format!("{plot_name}, repetition {rep}")
                })
            }
            egui_plot::HoverPosition::Elsewhere { .. } => None,
        })
        .show(ui, |p| {
            for s in strips {
                let tops = infinite(&s.name);
                p.points(
                    Points::new(s.name, PlotPoints::from(s.dots))
                        .color(s.colour)
                        .radius(3.5),
                );
                p.points(
                    Points::new(tops, PlotPoints::from(s.tops))
                        .color(s.colour)
                        .radius(5.0)
                        .shape(MarkerShape::Up),
                );
            }
            if let Some(t) = x.threshold {
                p.hline(
                    HLine::new(format!("T = {t}"), log_d(t))
                        .color(THRESHOLD_LINE)
                        .width(3.0),
                );
            }
        });
}

fn experiment_ui(ui: &mut egui::Ui, feed: &NoveltyFeed, x: &ExperimentView) {
    ui.label(format!(
        "{}: known {} | features {} | {} of {} repetitions done",
        x.name,
        x.known.join(", "),
        x.features.name(),
        x.done.len(),
        x.reps
    ));
    candidates_ui(ui, feed, x);
    strip_plot(ui, feed, x);
    ui.columns(2, |c| {
        c[0].strong("dev-test confusion (rows true, columns predicted)");
        confusion_ui(&mut c[0], feed, x);
        c[1].strong("first canonical correlation");
        match &feed.cca {
            Some(Ok(t)) => plots::heat_map(&mut c[1], &t.objects, &t.objects, &t.first, 1.0, |v| {
                format!("{v:.3}")
            }),
            Some(Err(e)) => {
                c[1].label(e);
            }
            None => {
                c[1].label("reading the dataset");
            }
        }
    });
    super::embeddings::scatter(
        ui,
        &format!("pca-{}", x.name),
        &feed.objects,
        &x.scatter,
        |n| x.known.iter().any(|k| k == n),
    );
    if let Some(r) = &x.result {
        super::novelty_scores::scores_ui(ui, r);
    }
}

fn confusion_ui(ui: &mut egui::Ui, feed: &NoveltyFeed, x: &ExperimentView) {
    let classes: Vec<String> = feed
        .objects
        .iter()
        .filter(|o| x.known.contains(o))
        .cloned()
        .collect();
    let n = classes.len();
    let mut sum = vec![vec![0.0; n]; n];
    for r in &x.done {
        for (row, add) in sum.iter_mut().zip(&r.confusion) {
            for (c, a) in row.iter_mut().zip(add) {
                *c += *a as f64;
            }
        }
    }
    let max = sum.iter().flatten().copied().fold(0.0, f64::max);
    plots::heat_map(ui, &classes, &classes, &sum, max, |v| format!("{v:.0}"));
}

/// Mean accuracy per experiment with its 95% interval, with and without VoxML side by side.
fn suite_bars(ui: &mut egui::Ui, feed: &NoveltyFeed) {
    let results: Vec<_> = feed
        .experiments
        .iter()
        .filter_map(|x| x.result.clone())
        .collect();
    let groups = crate::study::figures::pairs(&results);
    let labels = crate::study::figures::pair_labels(&groups);
    let mut bars = [Vec::new(), Vec::new()];
    let mut whiskers = Vec::new();
    for (g, group) in groups.iter().enumerate() {
        for r in group {
            let f = usize::from(r.features != FeatureSet::All);
            let at = g as f64 + if f == 0 { -0.18 } else { 0.18 };
            bars[f].push(Bar::new(at, r.mean_accuracy).width(0.34).name(&r.name));
            let ci = crate::study::summary::ExperimentSummary::of(r, None).ci95;
            whiskers.push([[at, ci[0]], [at, ci[1]]]);
        }
    }
    Plot::new("suite-bars")
        .height(200.0)
        .legend(Legend::default())
        .include_y(0.0)
        .include_y(1.05)
        .y_axis_label("mean accuracy")
        .x_axis_formatter(plots::categories(labels))
        .show(ui, |p| {
            let [all, no] = bars;
            p.bar_chart(BarChart::new("with VoxML features", all).color(plots::colour(0)));
            p.bar_chart(BarChart::new("without", no).color(plots::colour(1)));
            for w in whiskers {
                p.line(
                    Line::new("", PlotPoints::from(w.to_vec()))
                        .color(egui::Color32::BLACK)
                        .width(2.0),
                );
            }
        });
}
