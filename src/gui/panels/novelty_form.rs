//! The novelty panel's form, shared by its two tabs: a dataset (or VoxSim logs to import),
//! the known (start) classes, features, repetitions, threshold, rule, protocol, encoder,
//! seed and epochs. The experiments tab sends it as a [`NoveltyRequest`], the curriculum tab
//! as a [`CurriculumRequest`], the requests `stackplay novelty` and `stackplay curriculum`
//! make.

use bevy_egui::egui;

use super::curriculum::CurriculumTab;
use crate::command::{ImportCommand, JobCommand, UiCommand};
use crate::dataset::encode::FeatureSet;
use crate::gui::jobs::{Jobs, read};
use crate::gui::recent::{self, Recent};
use crate::novelty::curriculum::CurriculumRequest;
use crate::novelty::encoder::EncoderKind;
use crate::novelty::experiment::{DEFAULT_THRESHOLD, DecisionRule, Protocol, ThresholdChoice};
use crate::novelty::request::NoveltyRequest;
use crate::novelty::rule::DEFAULT_ALPHA;

/// The panel's two tabs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// One experiment or the suite A-H.
    #[default]
    Experiments,
    /// A curriculum over orders of candidates.
    Curriculum,
}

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
    pub(super) shown: usize,
    /// The tab shown.
    pub(super) mode: Mode,
    /// The curriculum tab's own settings and what it shows.
    pub(super) curriculum: CurriculumTab,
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
            protocol: Protocol::default(),
            encoder: EncoderKind::Cnn,
            seed: 0,
            epochs: 500,
            until_loss_on: false,
            until_loss: 1e-3,
            out: String::new(),
            voxsim: [String::new(), String::new(), "datasets/voxsim".to_owned()],
            shown: 0,
            mode: Mode::Experiments,
            curriculum: CurriculumTab::default(),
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
        self.set_threshold(
            c.threshold
                .unwrap_or_else(|| ThresholdChoice::default_for(c.rule)),
        );
        self.protocol = c.protocol;
        self.encoder = c.encoder;
        self.seed = c.seed;
        self.epochs = c.epochs;
        self.set_until_loss(c.until_loss);
        self.set_out(c.out.as_deref());
        self.mode = Mode::Experiments;
    }

    /// Shows the curriculum `c` asked for, in the curriculum tab.
    pub fn set_curriculum(&mut self, c: &CurriculumRequest) {
        self.dataset = c.dataset.display().to_string();
        self.known = c.start.clone();
        self.features = c.features;
        self.reps = c.reps;
        self.set_threshold(c.threshold_choice());
        self.protocol = c.protocol;
        self.encoder = c.encoder;
        self.seed = c.seed;
        self.epochs = c.epochs;
        self.set_until_loss(c.until_loss);
        self.set_out(c.out.as_deref());
        self.curriculum.set(c);
        self.mode = Mode::Curriculum;
    }

    fn set_threshold(&mut self, t: ThresholdChoice) {
        match t {
            ThresholdChoice::Fixed(t) => {
                self.threshold = t;
                self.auto = false;
            }
            ThresholdChoice::Auto { alpha } => {
                self.alpha = alpha;
                self.auto = true;
            }
        }
    }

    fn set_until_loss(&mut self, l: Option<f32>) {
        self.until_loss_on = l.is_some();
        if let Some(l) = l {
            self.until_loss = l;
        }
    }

    fn set_out(&mut self, out: Option<&std::path::Path>) {
        self.out = out.map(|p| p.display().to_string()).unwrap_or_default();
    }

    fn threshold_choice(&self) -> ThresholdChoice {
        if self.auto {
            ThresholdChoice::Auto { alpha: self.alpha }
        } else {
            ThresholdChoice::Fixed(self.threshold)
        }
    }

    fn out_dir(&self) -> Option<std::path::PathBuf> {
        (!self.out.trim().is_empty()).then(|| self.out.clone().into())
    }

    /// The curriculum the form and the curriculum tab ask for.
    pub(super) fn curriculum_request(&self) -> CurriculumRequest {
        CurriculumRequest {
            dataset: self.dataset.clone().into(),
            start: self.known.clone(),
            order: self.curriculum.order.clone(),
            strategy: self.curriculum.strategy,
            threshold: Some(self.threshold_choice()),
            features: self.features,
            protocol: self.protocol,
            encoder: self.encoder,
            reps: self.reps,
            seed: self.seed,
            epochs: self.epochs,
            until_loss: self.until_loss_on.then_some(self.until_loss),
            threads: 0,
            out: self.out_dir(),
        }
    }

    /// The experiment (or, with `suite`, the suite) the form asks for.
    pub(super) fn command(&self, suite: Option<&str>) -> NoveltyRequest {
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
            threshold: Some(self.threshold_choice()),
            rule: self.rule,
            protocol: self.protocol,
            encoder: self.encoder,
            seed: self.seed,
            epochs: self.epochs,
            until_loss: self.until_loss_on.then_some(self.until_loss),
            out: self.out_dir(),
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

/// The dataset's path, the last evaluation's and recent ones, and the VoxSim import.
pub(super) fn dataset_ui(ui: &mut egui::Ui, f: &mut Form, jobs: &Jobs, out: &mut Vec<UiCommand>) {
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

/// The classes and the settings of a run.
pub(super) fn form_ui(ui: &mut egui::Ui, f: &mut Form) {
    let names = f.objects();
    match &names {
        Ok(names) => {
            f.known.retain(|k| names.contains(k));
            ui.horizontal_wrapped(|ui| {
                ui.label(match f.mode {
                    Mode::Experiments => "known classes",
                    Mode::Curriculum => "start classes",
                });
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
            combo(ui, "protocol", &mut f.protocol, &Protocol::ALL, Protocol::name);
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
            // a curriculum judges each batch by the paper's D
            ui.add_enabled_ui(f.mode == Mode::Experiments, |ui| {
                combo(ui, "rule", &mut f.rule, &DecisionRule::ALL, DecisionRule::name);
            });
            ui.label("encoder");
            combo(ui, "encoder", &mut f.encoder, &EncoderKind::ALL, EncoderKind::name);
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

/// A drop-down of `all`, each by its name.
fn combo<T: Copy + PartialEq>(
    ui: &mut egui::Ui,
    id: &str,
    value: &mut T,
    all: &[T],
    name: fn(T) -> &'static str,
) {
    egui::ComboBox::from_id_salt(id)
        .selected_text(name(*value))
        .show_ui(ui, |ui| {
            for &v in all {
                ui.selectable_value(value, v, name(v));
            }
        });
}
