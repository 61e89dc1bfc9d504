//! The study file (`studies/paper.ron`): which policies to train, what to evaluate, the
//! novelty settings, the findings to judge and the paper's own numbers to compare with.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::novelty::experiment::Protocol;

/// The study `stackplay paper` runs by default, relative to the project root.
pub const DEFAULT_STUDY: &str = "studies/paper.ron";

/// One policy of the study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicySpec {
    /// Its name (the policy's and dataset's folder).
    pub name: String,
    /// The scene file, relative to the study file.
    pub scene: PathBuf,
    /// The scene preset it is trained with.
    pub preset: String,
    /// Whether it plays with every theme object afterwards, giving a dataset.
    pub evaluate: bool,
}

/// The reduced sizes of `--quick`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuickSizes {
    /// Training timesteps of every policy.
    pub train_steps: u64,
    /// Evaluation timesteps per object.
    pub timesteps: usize,
    /// Novelty repetitions.
    pub reps: usize,
    /// Classifier epochs.
    pub epochs: usize,
    /// The classifiers' loss target of the quick run (absent: the study's `until_loss`): a
    /// first look may stop sooner than the full run.
    #[serde(default)]
    pub until_loss: Option<f32>,
    /// The datasets the other encoders (`encoders`) run on with `--quick` (absent: every
    /// dataset, as the full run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub encoders_on: Option<Vec<String>>,
}

/// The sizes a run uses, from the study file (or its `quick` sizes).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Sizes {
    /// Training timesteps of every policy (`None`: each preset's own).
    pub train_steps: Option<u64>,
    /// Evaluation timesteps per object.
    pub timesteps: usize,
    /// Novelty repetitions.
    pub reps: usize,
    /// Classifier epochs at most.
    pub epochs: usize,
    /// The classifiers' loss target on our datasets.
    pub until_loss: Option<f32>,
}

/// How a finding is judged from an experiment suite's accuracies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Rule {
    /// The object is found novel, in at least this share of repetitions, in every
    /// experiment where its kind is not known.
    NovelWhereUnknown { at_least: f64 },
    /// The object is found known, in at least this share, in every experiment where its
    /// kind is known.
    KnownEverywhere { at_least: f64 },
    /// Where the object is novel, its mean accuracy with the VoxML features is at least
    /// `at_least` and at least its mean accuracy without them.
    FeaturesHelp { at_least: f64 },
}

/// A finding of the paper, judged on our numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FindingSpec {
    /// Its key in `summary.json`.
    pub key: String,
    /// The object it is about.
    pub object: String,
    /// How it is judged.
    pub rule: Rule,
}

/// A square table of object pairs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PairTable {
    /// Row and column names.
    pub objects: Vec<String>,
    /// The values, row by row.
    pub first: Vec<Vec<f64>>,
}

impl PairTable {
    /// The value for the pair (a, b), where both are in the table.
    pub fn get(&self, a: &str, b: &str) -> Option<f64> {
        let i = self.objects.iter().position(|o| o == a)?;
        let j = self.objects.iter().position(|o| o == b)?;
        self.first.get(i)?.get(j).copied()
    }
}

/// The contents of a study file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyFile {
    /// Policies, trained in order.
    pub policies: Vec<PolicySpec>,
    /// Evaluation timesteps per object.
    pub timesteps: usize,
    /// Episodes of each policy's check (mean action error).
    pub check_episodes: u32,
    /// The experiment suite, relative to the study file.
    pub suite: PathBuf,
    /// Novelty repetitions.
    pub reps: usize,
    /// Classifier epochs: the most each repetition trains (the notebooks' 500).
    pub epochs: usize,
    /// On our datasets, a repetition's training ends after the first epoch whose mean loss
    /// is at or below this (absent: every epoch). The VoxSim logs always train every epoch,
    /// as the notebooks did.
    #[serde(default)]
    pub until_loss: Option<f32>,
    /// Threshold T.
    pub threshold: f64,
    /// Novelty protocol on our datasets.
    pub protocol: Protocol,
    /// Novelty protocol on imported VoxSim logs.
    pub voxsim_protocol: Protocol,
    /// Thresholds of the sweep, ascending.
    pub sweep: Vec<f64>,
    /// Sizes of `--quick`.
    pub quick: QuickSizes,
    /// Datasets (policy names) the findings are judged on.
    pub findings_on: Vec<String>,
    /// The findings.
    pub findings: Vec<FindingSpec>,
    /// The paper's Table 1.
    pub paper_cca: PairTable,
    /// A curriculum over every order of some candidates, beyond the paper (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub curriculum: Option<CurriculumStudy>,
    /// More experiments beyond the paper (a one-class start, size features), beside the
    /// suite's (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub beyond: Option<BeyondStudy>,
    /// Encoders the suite also runs with on every dataset, beside the paper's CNN
    /// (absent: none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub encoders: Vec<crate::novelty::encoder::EncoderKind>,
}

/// A second suite of experiments a study runs beyond the paper's, on some datasets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeyondStudy {
    /// The suite file, relative to the study file.
    pub suite: String,
    /// The datasets (evaluated policies' names) it runs on.
    pub on: Vec<String>,
    /// The experiment of the study's suite its results are shown beside.
    pub beside: String,
}

/// The curriculum a study runs, with both strategies, at the study's novelty sizes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurriculumStudy {
    /// The classes known at the start.
    pub start: Vec<String>,
    /// The candidates, met in every order.
    pub candidates: Vec<String>,
    /// The datasets (evaluated policies' names) it runs on.
    pub on: Vec<String>,
    /// Repetitions of every order with `--quick` (1 unless told; the full study uses its
    /// novelty repetitions): 2 strategies x n! orders x stages trainings add up.
    #[serde(default = "one")]
    pub quick_reps: usize,
    /// The orders met with `--quick`: every order (`All`, the full run's) or the candidates'
    /// rotations (`Rotations`: n orders, each candidate once in each place).
    #[serde(default)]
    pub quick_orders: QuickOrders,
}

/// Which orders of its candidates a quick curriculum meets.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum QuickOrders {
    /// Every order (n! of them), as the full run.
    #[default]
    All,
    /// The n rotations of the candidates' list: each candidate met once first, once last.
    Rotations,
}

impl QuickOrders {
    /// The orders of `candidates` this choice meets.
    pub fn of(self, candidates: &[String]) -> Vec<Vec<String>> {
        match self {
            Self::All => crate::novelty::curriculum::all_orders(candidates),
            Self::Rotations => (0..candidates.len().max(1))
                .map(|i| {
                    let mut o = candidates.to_vec();
                    o.rotate_left(i); // i < len, or 0 for no candidates
                    o
                })
                .collect(),
        }
    }
}

fn one() -> usize {
    1
}

/// A loaded, checked study.
#[derive(Debug, Clone, PartialEq)]
pub struct Study {
    /// The file it came from.
    pub path: PathBuf,
    /// Its contents.
    pub file: StudyFile,
}

impl Study {
    /// Reads and checks a study file: policies with unique names, sizes of at least 1,
    /// ascending finite thresholds, findings judged on evaluated policies.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file: StudyFile = ConfigError::read_ron(path)?;
        check(path, &file)?;
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    /// The study with `scene` (a path from the working folder) as the scene of every
    /// evaluated policy, for its training and its evaluation: the same study on another
    /// world (`stackplay paper --scene`). Policies that are not evaluated keep theirs.
    pub fn on_scene(mut self, scene: &Path) -> Result<Self, ConfigError> {
        crate::scene::Scene::load(scene)?;
        let scene = std::path::absolute(scene).map_err(|e| ConfigError::io(scene, e))?;
        for p in self.file.policies.iter_mut().filter(|p| p.evaluate) {
            p.scene.clone_from(&scene);
        }
        Ok(self)
    }

    /// With `quick`, the datasets `quick.encoders_on` limits the other encoders to; `None`:
    /// every dataset, the VoxSim logs included.
    pub fn encoders_only_on(&self, quick: bool) -> Option<&[String]> {
        self.file.quick.encoders_on.as_deref().filter(|_| quick)
    }

    /// The sizes of a run: the study's, or its `quick` ones, with `reps` repetitions where given.
    pub fn sizes(&self, quick: bool, reps: Option<usize>) -> Sizes {
        let f = &self.file;
        let base = if quick {
            Sizes {
                train_steps: Some(f.quick.train_steps),
                timesteps: f.quick.timesteps,
                reps: f.quick.reps,
                epochs: f.quick.epochs,
                until_loss: f.quick.until_loss.or(f.until_loss),
            }
        } else {
            Sizes {
                train_steps: None,
                timesteps: f.timesteps,
                reps: f.reps,
                epochs: f.epochs,
                until_loss: f.until_loss,
            }
        };
        Sizes {
            reps: reps.unwrap_or(base.reps),
            ..base
        }
    }

    /// A path of the study file, resolved against its folder.
    pub fn resolve(&self, rel: &Path) -> PathBuf {
        self.path.parent().unwrap_or(Path::new(".")).join(rel)
    }
}

fn check(path: &Path, f: &StudyFile) -> Result<(), ConfigError> {
    let bad = |field: &str, problem: String| Err(ConfigError::invalid(path, field, problem));
    for (i, p) in f.policies.iter().enumerate() {
        if p.name.is_empty() || p.name.contains(['/', '\\']) || p.name.starts_with('.') {
            return bad("policies", format!("{:?} is not a folder name", p.name));
        }
        if f.policies[..i].iter().any(|q| q.name == p.name) {
            return bad("policies", format!("{:?} appears twice", p.name));
        }
    }
    if !f.policies.iter().any(|p| p.evaluate) {
        return bad("policies", "no policy is evaluated".to_owned());
    }
    let sizes = [
        ("timesteps", f.timesteps),
        ("reps", f.reps),
        ("epochs", f.epochs),
        ("check_episodes", f.check_episodes as usize),
        ("quick.timesteps", f.quick.timesteps),
        ("quick.reps", f.quick.reps),
        ("quick.epochs", f.quick.epochs),
        ("quick.train_steps", f.quick.train_steps as usize),
    ];
    for (field, v) in sizes {
        if v == 0 {
            return bad(field, "must be at least 1".to_owned());
        }
    }
    for (field, target) in [
        ("until_loss", f.until_loss),
        ("quick.until_loss", f.quick.until_loss),
    ] {
        if let Some(l) = target.filter(|&l| !crate::novelty::cnn::valid_loss_target(l)) {
            return bad(field, format!("{l} is not a loss above 0"));
        }
    }
    if !f.threshold.is_finite() || f.threshold < 0.0 {
        return bad("threshold", format!("{} is not a threshold", f.threshold));
    }
    if f.sweep.is_empty()
        || f.sweep.iter().any(|t| !t.is_finite() || *t <= 0.0)
        || f.sweep.windows(2).any(|w| w[0] >= w[1])
    {
        return bad(
            "sweep",
            "needs positive finite thresholds in ascending order".to_owned(),
        );
    }
    if f.curriculum.as_ref().is_some_and(|c| c.quick_reps == 0) {
        return bad("curriculum.quick_reps", "must be at least 1".to_owned());
    }
    let runs_on = f
        .curriculum
        .iter()
        .flat_map(|c| c.on.iter().map(|n| ("curriculum.on", n)))
        .chain(
            f.beyond
                .iter()
                .flat_map(|b| b.on.iter().map(|n| ("beyond.on", n))),
        )
        .chain(
            f.quick
                .encoders_on
                .iter()
                .flatten()
                .map(|n| ("quick.encoders_on", n)),
        );
    for (field, name) in runs_on {
        if !f.policies.iter().any(|p| p.evaluate && &p.name == name) {
            return bad(field, format!("{name} is not an evaluated policy"));
        }
    }
    for name in &f.findings_on {
        if !f.policies.iter().any(|p| p.evaluate && &p.name == name) {
            return bad(
                "findings_on",
                format!("{name:?} is not an evaluated policy"),
            );
        }
    }
    let k = f.paper_cca.objects.len();
    if f.paper_cca.first.len() != k || f.paper_cca.first.iter().any(|r| r.len() != k) {
        return bad("paper_cca", format!("needs {k} rows of {k} values"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_study_loads_and_its_paths_resolve() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let s = Study::load(&root.join(DEFAULT_STUDY)).expect("study");
        for p in &s.file.policies {
            assert!(s.resolve(&p.scene).exists(), "{}", p.scene.display());
        }
        assert!(s.resolve(&s.file.suite).exists());
        assert_eq!(s.file.paper_cca.get("cube", "cube"), Some(1.0));
    }

    #[test]
    fn another_scene_replaces_the_evaluated_policies_scene_and_no_other() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let s = Study::load(&root.join(DEFAULT_STUDY)).expect("study");
        let judged = root.join("scenes/voxsim-judged.ron");
        let t = s.clone().on_scene(&judged).expect("a scene");
        for (a, b) in s.file.policies.iter().zip(&t.file.policies) {
            let want = if a.evaluate {
                judged.clone()
            } else {
                s.resolve(&a.scene)
            };
            assert_eq!(t.resolve(&b.scene), want, "{}", a.name);
        }
        assert!(s.file.policies.iter().any(|p| !p.evaluate));
        let e = s
            .on_scene(&root.join("scenes/none.ron"))
            .expect_err("no scene");
        assert!(e.to_string().contains("none.ron"), "{e}");
    }

    /// The error of loading the shipped study with `from` replaced by `to`.
    fn load_error(from: &str, to: &str, name: &str) -> String {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(root.join(DEFAULT_STUDY)).expect("read");
        let broken = text.replacen(from, to, 1);
        assert_ne!(text, broken, "{from:?} is not in the study");
        let dir = std::env::temp_dir().join(format!("study-test-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("broken.ron");
        std::fs::write(&path, broken).expect("write");
        let e = Study::load(&path).expect_err("a broken study").to_string();
        let _ = std::fs::remove_dir_all(&dir);
        e
    }

    #[test]
    fn quick_rotations_meet_each_candidate_once_in_each_place() {
        let c: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        let r = QuickOrders::Rotations.of(&c);
        assert_eq!(r, [["a", "b", "c"], ["b", "c", "a"], ["c", "a", "b"]]);
        assert_eq!(QuickOrders::All.of(&c).len(), 6);
        assert_eq!(QuickOrders::Rotations.of(&[]), [Vec::<String>::new()]);
    }

    #[test]
    fn a_quick_encoder_dataset_that_is_not_evaluated_is_refused() {
        let e = load_error(
            "encoders_on: Some([\"imprecise\"])",
            "encoders_on: Some([\"perturbed\"])",
            "encoders-on",
        );
        assert!(
            e.contains("`quick.encoders_on`") && e.contains("perturbed"),
            "{e}"
        );
    }

    #[test]
    fn a_study_with_unsorted_thresholds_is_refused_with_the_field_named() {
        let e = load_error("sweep: [1.0, 2.0", "sweep: [2.0, 1.0", "sweep");
        assert!(e.contains("`sweep`") && e.contains("ascending"), "{e}");
    }

    #[test]
    fn a_quick_loss_target_of_zero_is_refused_with_the_field_named() {
        let e = load_error("until_loss: Some(0.01)", "until_loss: Some(0.0)", "quick");
        assert!(
            e.contains("`quick.until_loss`") && e.contains("not a loss"),
            "{e}"
        );
    }
}
