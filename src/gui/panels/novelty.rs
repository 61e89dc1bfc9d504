//! The novelty panel: a dataset, known classes, features, repetitions, threshold, protocol
//! and seed; one experiment or the suite. Results fill in as repetitions finish: verdicts
//! and D per candidate against T, the dev-test confusion, the dataset's CCA table, the
//! embeddings' PCA scatter, the OOD scores, and for a suite the accuracy bars.

use bevy_egui::egui;
use egui_plot::{Bar, BarChart, HLine, Legend, Line, MarkerShape, Plot, PlotPoints, Points};

use super::plots::{self, THRESHOLD_LINE};
use crate::analysis::stats::wilson_ci95;
use crate::dataset::encode::FeatureSet;
use crate::gui::command::{ImportCommand, JobCommand, UiCommand};
use crate::gui::jobs::novelty::{ExperimentView, NoveltyFeed};
use crate::gui::jobs::{JobKind, Jobs, read};
use crate::gui::recent::{self, Recent};
use crate::novelty::encoder::EncoderKind;
use crate::novelty::experiment::{
    DEFAULT_THRESHOLD, DecisionRule, Protocol, ThresholdChoice, Truth,
};
use crate::novelty::request::NoveltyRequest;
use crate::novelty::rule::DEFAULT_ALPHA;

/// A dataset path and when its manifest was written.
type DatasetKey = (String, Option<std::time::SystemTime>);

/// The novelty form.
#[derive(Debug, Clone)]
pub struct Form {
    dataset: String,
    /// The dataset's objects (or why they could not be read), read again when the path or
    /// its manifest changes: a dataset written after its path was typed in shows up.
    objects: Option<(DatasetKey, Result<Vec<String>, String>)>,
    known: Vec<String>,
    features: FeatureSet,
    reps: usize,
    threshold: f64,
    /// Whether T is calibrated on the known classes (at share `alpha`) instead of fixed.
    auto: bool,
    alpha: f64,
    rule: DecisionRule,
    protocol: Protocol,
    encoder: EncoderKind,
    seed: u64,
    epochs: usize,
    /// Whether training ends at `until_loss` (otherwise every epoch).
    until_loss_on: bool,
    until_loss: f32,
    out: String,
    voxsim: [String; 3],
    /// The experiment shown.
    shown: usize,
    /// Dataset directories under the working directory.
    recent: Recent,
}

impl Default for Form {
    fn default() -> Self {
        Self {
            dataset: "datasets/mine".to_owned(),
            objects: None,
            known: Vec::new(),
            features: FeatureSet::All,
            reps: 10,
            threshold: DEFAULT_THRESHOLD,
            auto: false,
            alpha: DEFAULT_ALPHA,
            rule: DecisionRule::Paper,
            protocol: Protocol::Reference,
            encoder: EncoderKind::Cnn,
            seed: 0,
            epochs: 500,
            until_loss_on: false,
            until_loss: 1e-3,
            out: String::new(),
            voxsim: [String::new(), String::new(), "datasets/voxsim".to_owned()],
            shown: 0,
            recent: Recent::new(crate::dataset::MANIFEST_FILE),
        }
    }
}

impl Form {
    /// Shows what `c` asked for (a script's job, as if typed in).
    pub fn set(&mut self, c: &NoveltyRequest) {
        self.dataset = c.dataset.display().to_string();
        if c.suite.is_none() {
            self.known = c.known.clone();
        }
        self.features = c.features;
        self.reps = c.reps;
        self.rule = c.rule;
        match c
            .threshold
            .unwrap_or_else(|| ThresholdChoice::default_for(c.rule))
        {
            ThresholdChoice::Fixed(t) => {
                self.threshold = t;
                self.auto = false;
            }
            ThresholdChoice::Auto { alpha } => {
                self.alpha = alpha;
                self.auto = true;
            }
        }
        self.protocol = c.protocol;
        self.encoder = c.encoder;
        self.seed = c.seed;
        self.epochs = c.epochs;
        self.until_loss_on = c.until_loss.is_some();
        if let Some(l) = c.until_loss {
            self.until_loss = l;
        }
        self.out = c
            .out
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_default();
    }

    fn command(&self, suite: Option<&str>) -> NoveltyRequest {
        NoveltyRequest {
            dataset: self.dataset.clone().into(),
            known: if suite.is_some() {
                Vec::new()
            } else {
                self.known.clone()
            },
            suite: suite.map(str::to_owned),
            features: self.features,
            reps: self.reps,
            threshold: Some(if self.auto {
                ThresholdChoice::Auto { alpha: self.alpha }
            } else {
                ThresholdChoice::Fixed(self.threshold)
            }),
            rule: self.rule,
            protocol: self.protocol,
            encoder: self.encoder,
            seed: self.seed,
            epochs: self.epochs,
            until_loss: self.until_loss_on.then_some(self.until_loss),
            out: (!self.out.trim().is_empty()).then(|| self.out.clone().into()),
            ..NoveltyRequest::default()
        }
    }

    /// The dataset's object names, read again when the path or its manifest changed.
    fn objects(&mut self) -> Result<Vec<String>, String> {
        let dir = std::path::Path::new(&self.dataset);
        let key = (
            self.dataset.clone(),
            std::fs::metadata(dir.join(crate::dataset::MANIFEST_FILE))
                .and_then(|m| m.modified())
                .ok(),
        );
        let stale = self.objects.as_ref().is_none_or(|(k, _)| *k != key);
        if stale {
            let names = crate::dataset::Dataset::load(dir)
                .map(|ds| ds.objects.iter().map(|o| o.name.clone()).collect())
                .map_err(|e| e.to_string());
            self.objects = Some((key, names));
        }
        self.objects
            .as_ref()
            .map_or_else(|| Ok(Vec::new()), |(_, names)| names.clone())
    }
}

fn dataset_ui(ui: &mut egui::Ui, f: &mut Form, jobs: &Jobs, out: &mut Vec<UiCommand>) {
    ui.horizontal(|ui| {
        ui.label("dataset");
        ui.text_edit_singleline(&mut f.dataset);
        let last = read(&jobs.eval).written.clone();
        if let Some(p) = last
            && ui
                .button("last evaluation")
                .on_hover_text(p.display().to_string())
                .clicked()
        {
            f.dataset = p.display().to_string();
        }
        recent::combo(ui, "recent-datasets", &mut f.recent, &mut f.dataset);
    });
    egui::CollapsingHeader::new("import VoxSim logs").show(ui, |ui| {
        for (label, text) in ["folder", "prefix", "to"].iter().zip(f.voxsim.iter_mut()) {
            ui.horizontal(|ui| {
                ui.label(*label);
                ui.text_edit_singleline(text);
            });
        }
        if ui.button("Import").clicked() {
            let [dir, prefix, to] = f.voxsim.clone();
            out.push(UiCommand::Job(JobCommand::ImportVoxsim(ImportCommand {
                dir: dir.into(),
                prefix,
                out: to.clone().into(),
            })));
            f.dataset = to;
        }
    });
}

fn form_ui(ui: &mut egui::Ui, f: &mut Form) {
    let names = f.objects();
    match &names {
        Ok(names) => {
            f.known.retain(|k| names.contains(k));
            ui.horizontal_wrapped(|ui| {
                ui.label("known classes");
                for n in names {
                    let mut on = f.known.contains(n);
                    if ui.checkbox(&mut on, n).changed() {
                        if on {
                            f.known.push(n.clone());
                        } else {
                            f.known.retain(|k| k != n);
                        }
                    }
                }
            });
        }
        Err(e) => {
            ui.colored_label(egui::Color32::from_rgb(255, 200, 80), e);
        }
    }
    egui::Grid::new("novelty-form")
        .num_columns(4)
        .show(ui, |ui| {
            ui.label("features");
            ui.horizontal(|ui| {
                ui.radio_value(&mut f.features, FeatureSet::All, "all");
                ui.radio_value(&mut f.features, FeatureSet::NoVoxml, "without VoxML");
                ui.radio_value(&mut f.features, FeatureSet::AllSize, "all + size");
            });
            ui.label("protocol");
            egui::ComboBox::from_id_salt("protocol")
                .selected_text(f.protocol.name())
                .show_ui(ui, |ui| {
                    for p in Protocol::ALL {
                        ui.selectable_value(&mut f.protocol, p, p.name());
                    }
                });
            ui.end_row();
            ui.label("repetitions");
            ui.add(egui::DragValue::new(&mut f.reps).range(1..=100));
            ui.label("threshold T");
            ui.horizontal(|ui| {
                ui.add_enabled(
                    !f.auto,
                    egui::DragValue::new(&mut f.threshold)
                        .range(0.0..=1e6)
                        .speed(0.5),
                );
                ui.checkbox(&mut f.auto, "auto").on_hover_text(
                    "calibrate T on the known classes alone: at most this share of their held-out batches judged novel",
                );
                ui.add_enabled(
                    f.auto,
                    egui::DragValue::new(&mut f.alpha)
                        .range(0.001..=0.5)
                        .speed(0.005),
                );
            });
            ui.end_row();
            ui.label("decision rule");
            egui::ComboBox::from_id_salt("rule")
                .selected_text(f.rule.name())
                .show_ui(ui, |ui| {
                    for r in DecisionRule::ALL {
                        ui.selectable_value(&mut f.rule, r, r.name());
                    }
                });
            ui.label("encoder");
            egui::ComboBox::from_id_salt("encoder")
                .selected_text(f.encoder.name())
                .show_ui(ui, |ui| {
                    for e in EncoderKind::ALL {
                        ui.selectable_value(&mut f.encoder, e, e.name());
                    }
                });
            ui.end_row();
            ui.label("seed");
            ui.add(egui::DragValue::new(&mut f.seed));
            ui.label("epochs");
            ui.add(egui::DragValue::new(&mut f.epochs).range(1..=10_000));
            ui.end_row();
            ui.checkbox(&mut f.until_loss_on, "until loss")
                .on_hover_text(
                    "end each repetition's training once an epoch's mean loss reaches this",
                );
            ui.add_enabled(
                f.until_loss_on,
                egui::DragValue::new(&mut f.until_loss)
                    .range(1e-6..=10.0)
                    .speed(1e-4)
                    .max_decimals(6),
            );
            ui.end_row();
            ui.label("write to");
            ui.add(egui::TextEdit::singleline(&mut f.out).hint_text("(nowhere)"));
            ui.end_row();
        });
}

/// Draws the panel.
pub fn ui(ui: &mut egui::Ui, f: &mut Form, jobs: &Jobs, out: &mut Vec<UiCommand>) {
    ui.heading("Novelty");
    dataset_ui(ui, f, jobs, out);
    form_ui(ui, f);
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
    scatter(ui, feed, x);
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

/// The latest repetition's embeddings on their first two principal components: known
/// classes filled, candidates hollow; hovering a point names its object and episode. Each
/// class is thinned to one point per screen point of the last frame (see
/// [`plots::thin_indices`]): thousands of episodes often lie on a few spots, and a software
/// renderer would otherwise draw every marker each frame.
fn scatter(ui: &mut egui::Ui, feed: &NoveltyFeed, x: &ExperimentView) {
    let id = format!("pca-{}", x.name);
    let cell = plots::last_cell(ui, &id);
    let series: Vec<(String, Vec<[f64; 2]>, Vec<u32>)> = feed
        .objects
        .iter()
        .enumerate()
        .map(|(o, name)| {
            let (pts, eps): (Vec<[f64; 2]>, Vec<u32>) = x
                .scatter
                .iter()
                .filter(|p| p.object == o)
                .map(|p| (p.xy, p.episode))
                .unzip();
            let keep = match cell {
                Some(c) => plots::thin_indices(&pts, c),
                None => (0..pts.len()).collect(),
            };
            let (pts, eps) = keep.iter().map(|&i| (pts[i], eps[i])).unzip();
            (name.clone(), pts, eps)
        })
        .collect();
    let lookup: Vec<(String, Vec<u32>)> = series
        .iter()
        .map(|(n, _, e)| (n.clone(), e.clone()))
        .collect();
    let shown = Plot::new(&id)
        .height(260.0)
        .legend(Legend::default())
        .x_axis_label("PC 1")
        .y_axis_label("PC 2")
        .label_formatter(move |pos| match pos {
            egui_plot::HoverPosition::NearDataPoint {
                plot_name, index, ..
            } => {
                let ep = lookup
                    .iter()
                    .find(|(n, _)| n == plot_name)
                    .and_then(|(_, e)| e.get(*index))?;
                Some(format!("{plot_name}, episode {ep}"))
            }
            egui_plot::HoverPosition::Elsewhere { .. } => None,
        })
        .show(ui, |p| {
            for (o, (name, pts, _)) in series.into_iter().enumerate() {
                let known = x.known.contains(&name);
                p.points(
                    Points::new(name, PlotPoints::from(pts))
                        .color(plots::colour(o))
                        .filled(known)
                        .shape(MarkerShape::Circle)
                        .radius(3.0),
                );
            }
        });
    plots::keep_cell(ui, &id, &shown.transform);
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
