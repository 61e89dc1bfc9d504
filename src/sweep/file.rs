//! The sweep file (`studies/seeds.ron`): a base study and the factors to cross, each a list
//! of values. Every combination of the values is one point of the sweep.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;
use crate::novelty::experiment::Protocol;
use crate::study::Study;

/// The factors a sweep crosses. An empty list keeps the study's own value.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Factors {
    /// Training seeds: the seed of every random choice of a point (training, evaluation,
    /// classifiers). Empty: seed 0 alone.
    #[serde(default)]
    pub seeds: Vec<u64>,
    /// Scenes of the evaluated policies (as `stackplay paper --scene`), relative to the
    /// sweep file. Empty: the study's scenes.
    #[serde(default)]
    pub scenes: Vec<PathBuf>,
    /// Thresholds T of the novelty test.
    #[serde(default)]
    pub thresholds: Vec<f64>,
    /// Novelty protocols on our datasets (`reference`, `robust`).
    #[serde(default)]
    pub protocols: Vec<Protocol>,
    /// Novelty repetitions of each experiment.
    #[serde(default)]
    pub reps: Vec<usize>,
}

/// The contents of a sweep file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepFile {
    /// The study every point runs, relative to the sweep file.
    pub study: PathBuf,
    /// The study's reduced sizes (`quick`), as `stackplay paper --quick`.
    #[serde(default)]
    pub quick: bool,
    /// The factors crossed.
    pub factors: Factors,
}

/// A loaded, checked sweep.
#[derive(Debug, Clone)]
pub struct Sweep {
    /// The file it came from.
    pub path: PathBuf,
    /// Its contents.
    pub file: SweepFile,
    /// Its study.
    pub study: Study,
}

impl Sweep {
    /// Reads a sweep file and its study, and checks the factors: no value twice, scenes
    /// that load with distinct file names, thresholds and repetitions a study accepts.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let path = std::path::absolute(path).map_err(|e| ConfigError::io(path, e))?;
        let file: SweepFile = ConfigError::read_ron(&path)?;
        let study = Study::load(&resolve(&path, &file.study))?;
        check(&path, &file.factors)?;
        for scene in &file.factors.scenes {
            crate::scene::Scene::load(&resolve(&path, scene))?;
        }
        Ok(Self { path, file, study })
    }

    /// A path of the sweep file, resolved against its folder.
    pub fn resolve(&self, rel: &Path) -> PathBuf {
        resolve(&self.path, rel)
    }
}

fn resolve(file: &Path, rel: &Path) -> PathBuf {
    file.parent().unwrap_or(Path::new(".")).join(rel)
}

/// The name a scene goes by in unit ids and reports: its file name without `.ron`.
pub fn scene_label(scene: &Path) -> String {
    scene
        .file_stem()
        .map_or_else(|| "scene".to_owned(), |s| s.to_string_lossy().into_owned())
}

fn check(path: &Path, f: &Factors) -> Result<(), ConfigError> {
    let bad = |field: &str, problem: String| Err(ConfigError::invalid(path, field, problem));
    let labels: Vec<String> = f.scenes.iter().map(|s| scene_label(s)).collect();
    let twice = |v: &[String]| {
        v.iter()
            .enumerate()
            .find(|(i, x)| v[..*i].contains(x))
            .map(|(_, x)| x.clone())
    };
    let lists = [
        (
            "factors.seeds",
            f.seeds.iter().map(u64::to_string).collect(),
        ),
        ("factors.scenes", labels),
        (
            "factors.thresholds",
            f.thresholds.iter().map(f64::to_string).collect(),
        ),
        (
            "factors.protocols",
            f.protocols.iter().map(|p| p.name().to_owned()).collect(),
        ),
        (
            "factors.reps",
            f.reps.iter().map(usize::to_string).collect(),
        ),
    ];
    for (field, values) in lists {
        if let Some(v) = twice(&values) {
            return bad(field, format!("{v} appears twice (scenes by file name)"));
        }
    }
    if let Some(t) = f.thresholds.iter().find(|t| !t.is_finite() || **t < 0.0) {
        return bad("factors.thresholds", format!("{t} is not a threshold"));
    }
    if f.reps.contains(&0) {
        return bad("factors.reps", "repetitions must be at least 1".to_owned());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load_text(text: &str) -> Result<Sweep, ConfigError> {
        let dir = tempfile::tempdir().expect("a temporary folder");
        let study = Path::new(env!("CARGO_MANIFEST_DIR")).join("studies/paper.ron");
        let path = dir.path().join("s.ron");
        std::fs::write(&path, text.replace("STUDY", &study.display().to_string())).expect("write");
        Sweep::load(&path)
    }

    #[test]
    fn the_shipped_sweeps_load() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        for name in ["studies/seeds.ron", "studies/seeds-quick.ron"] {
            let s = Sweep::load(&root.join(name)).expect(name);
            assert_eq!(s.file.factors.scenes.len(), 3, "{name}");
        }
    }

    #[test]
    fn a_value_given_twice_or_a_scene_that_does_not_load_is_refused_with_the_field_named() {
        let e = load_text(r#"(study: "STUDY", factors: (seeds: [1, 2, 1]))"#)
            .expect_err("seed 1 twice")
            .to_string();
        assert!(
            e.contains("`factors.seeds`") && e.contains("1 appears twice"),
            "{e}"
        );
        let e = load_text(r#"(study: "STUDY", factors: (thresholds: [-1.0]))"#)
            .expect_err("a negative threshold")
            .to_string();
        assert!(e.contains("`factors.thresholds`"), "{e}");
        let e = load_text(r#"(study: "STUDY", factors: (scenes: ["nowhere.ron"]))"#)
            .expect_err("no such scene")
            .to_string();
        assert!(e.contains("nowhere.ron"), "{e}");
        let e = load_text(r#"(study: "STUDY", factors: (sedes: [1]))"#)
            .expect_err("a misspelt factor")
            .to_string();
        assert!(e.contains("sedes"), "{e}");
    }
}
