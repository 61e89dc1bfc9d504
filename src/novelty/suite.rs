//! Experiment suites as data (`assets/suites/*.ron`): which objects are known and which
//! features the classifier sees in each experiment, with the accuracies the reference
//! notebooks reported, for comparison.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::experiment::ExperimentSpec;
use crate::dataset::encode::FeatureSet;
use crate::error::ConfigError;

/// Where `novelty --suite NAME` and `paper` look for suites, relative to the project root.
pub const SUITES_DIR: &str = "assets/suites";

/// One experiment of a suite.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteEntry {
    /// Experiment name (the paper's letter).
    pub name: String,
    /// Known classes (object names).
    pub known: Vec<String>,
    /// Features the classifier sees.
    pub features: FeatureSet,
    /// The network that encodes the episodes (absent: the run's, the CNN unless told).
    #[serde(default)]
    pub encoder: Option<crate::novelty::encoder::EncoderKind>,
    /// The notebooks' accuracy per candidate, where reported.
    #[serde(default)]
    pub notebook: BTreeMap<String, f64>,
    /// The notebooks' mean accuracy over the scored candidates, where reported.
    #[serde(default)]
    pub notebook_mean: Option<f64>,
}

/// The contents of a suite file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SuiteFile {
    /// Candidates averaged into each experiment's mean accuracy.
    pub scored: Vec<String>,
    /// The experiments, in order.
    pub experiments: Vec<SuiteEntry>,
}

/// A loaded suite.
#[derive(Debug, Clone, PartialEq)]
pub struct Suite {
    /// The file it came from.
    pub path: PathBuf,
    /// Its contents.
    pub file: SuiteFile,
}

impl Suite {
    /// Reads and checks a suite file: at least one experiment, unique names, known classes given.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let file: SuiteFile = ConfigError::read_ron(path)?;
        if file.experiments.is_empty() {
            return Err(ConfigError::invalid(path, "experiments", "no experiment"));
        }
        for (i, e) in file.experiments.iter().enumerate() {
            if file.experiments[..i].iter().any(|o| o.name == e.name) {
                return Err(ConfigError::invalid(
                    path,
                    "experiments",
                    format!("experiment {:?} appears twice", e.name),
                ));
            }
            if e.known.is_empty() {
                return Err(ConfigError::invalid(
                    path,
                    &format!("experiments[{}].known", e.name),
                    "no known class",
                ));
            }
        }
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    /// The experiments as specs, each a copy of `template` with the entry's name, known
    /// classes, features and the suite's scored candidates.
    pub fn specs(&self, template: &ExperimentSpec) -> Vec<ExperimentSpec> {
        self.file
            .experiments
            .iter()
            .map(|e| ExperimentSpec {
                name: e.name.clone(),
                known: e.known.clone(),
                features: e.features,
                encoder: e.encoder.unwrap_or(template.encoder),
                scored: Some(self.file.scored.clone()),
                ..template.clone()
            })
            .collect()
    }

    /// The suite `name` (`assets/suites/<name>.ron`, in the working directory or shipped)
    /// or the suite file at a `.ron` path.
    pub fn named(name: &str) -> Result<Self, ConfigError> {
        Self::load(&crate::fsutil::shipped(&suite_path(name, Path::new(""))))
    }

    /// The experiment called `name`.
    pub fn entry(&self, name: &str) -> Option<&SuiteEntry> {
        self.file.experiments.iter().find(|e| e.name == name)
    }
}

/// The file of suite `name_or_path`: a path when it names a `.ron` file, else
/// `assets/suites/<name>.ron` under `root`.
pub fn suite_path(name_or_path: &str, root: &Path) -> PathBuf {
    if name_or_path.ends_with(".ron") {
        PathBuf::from(name_or_path)
    } else {
        root.join(SUITES_DIR).join(format!("{name_or_path}.ron"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> Suite {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        Suite::load(&suite_path("paper", root)).expect("paper suite")
    }

    #[test]
    fn the_paper_suite_has_eight_experiments_with_and_without_voxml() {
        let s = paper();
        let names: Vec<&str> = s.file.experiments.iter().map(|e| e.name.as_str()).collect();
        assert_eq!(names, ["A", "B", "C", "D", "E", "F", "G", "H"]);
        let (a, e) = (&s.file.experiments[0], &s.file.experiments[4]);
        assert_eq!(a.known, e.known);
        assert_eq!(
            (a.features, e.features),
            (FeatureSet::All, FeatureSet::NoVoxml)
        );
        // each notebook mean is the mean of its cells, as the reference README prints it
        for x in &s.file.experiments {
            let cells: f64 = x.notebook.values().sum::<f64>() / x.notebook.len() as f64;
            let mean = x.notebook_mean.expect("mean");
            assert!(
                (cells - mean).abs() < 0.006,
                "{}: {cells} vs {mean}",
                x.name
            );
        }
    }

    #[test]
    fn a_suite_without_experiments_or_with_a_repeated_name_is_refused() {
        let dir = std::env::temp_dir().join(format!("suite-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let empty = dir.join("empty.ron");
        std::fs::write(&empty, "(scored: [], experiments: [])").expect("write");
        let e = Suite::load(&empty).expect_err("empty").to_string();
        assert!(e.contains("no experiment"), "{e}");
        let twice = dir.join("twice.ron");
        let x = r#"(name: "A", known: ["a"], features: "all")"#;
        std::fs::write(&twice, format!("(scored: [], experiments: [{x}, {x}])")).expect("write");
        let e = Suite::load(&twice).expect_err("twice").to_string();
        assert!(e.contains("appears twice"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
