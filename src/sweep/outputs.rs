//! What units leave in `DIR/units/<id>/`, and how it is checked: the result files of each
//! stage (RON), the manifest of hashes every unit writes last, the failure record.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::SweepError;
use crate::study::plan::PairTable;
use crate::study::summary::{ExperimentSummary, PolicySummary};

/// The manifest every finished unit writes last: its files and their SHA-256.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// The unit.
    pub unit: String,
    /// Each output file (relative to the plan folder) and its SHA-256, in hex.
    pub files: BTreeMap<String, String>,
    /// Wall seconds the unit took (for the report's costs; not part of any result).
    pub seconds: f64,
}

/// What a train unit leaves beside its policy folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainOutput {
    /// How the policy does.
    pub summary: PolicySummary,
    /// Reward of each training episode.
    pub curve: Vec<f64>,
}

/// What an eval unit leaves beside its dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalOutput {
    /// Episodes per object.
    pub episodes: BTreeMap<String, usize>,
    /// The dataset's CCA table.
    pub cca: PairTable,
}

/// What a novelty unit leaves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NoveltyOutput {
    /// The experiment's summary, as `summary.json` of `stackplay paper` has it.
    pub summary: ExperimentSummary,
    /// `[T, mean accuracy]` at each threshold of the study's sweep.
    pub threshold_sweep: Vec<[f64; 2]>,
}

/// The folder of unit `id`'s outputs.
pub fn unit_dir(dir: &Path, id: &str) -> PathBuf {
    dir.join("units").join(id)
}

pub(crate) fn manifest_path(dir: &Path, id: &str) -> PathBuf {
    unit_dir(dir, id).join("manifest.json")
}

/// The record a failed unit leaves (`DIR/failed/<id>.json`) until it runs again.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Failure {
    /// The error.
    pub error: String,
    /// Where the unit's output went.
    pub log: String,
}

/// The failure record of unit `id`.
pub fn failure_path(dir: &Path, id: &str) -> PathBuf {
    dir.join("failed").join(format!("{id}.json"))
}

/// Whether unit `id`'s outputs are complete and match its manifest; the first problem
/// otherwise.
pub fn verify(dir: &Path, id: &str) -> Result<Manifest, String> {
    let path = manifest_path(dir, id);
    let text = std::fs::read(&path).map_err(|_| "not run".to_owned())?;
    let m: Manifest = serde_json::from_slice(&text).map_err(|e| format!("manifest: {e}"))?;
    for (file, want) in &m.files {
        let bytes = std::fs::read(dir.join(file)).map_err(|e| format!("{file}: {e}"))?;
        if &sha256_hex(&bytes) != want {
            return Err(format!("{file} does not match its hash in the manifest"));
        }
    }
    Ok(m)
}

/// The SHA-256 of `bytes`, in hex.
pub(crate) fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The files under `root` (recursively), relative to `base`, with their SHA-256.
pub(crate) fn hash_tree(
    base: &Path,
    root: &Path,
    out: &mut BTreeMap<String, String>,
) -> std::io::Result<()> {
    for entry in std::fs::read_dir(root)? {
        let path = entry?.path();
        if path.is_dir() {
            hash_tree(base, &path, out)?;
        } else {
            let rel = path.strip_prefix(base).unwrap_or(&path);
            let bytes = std::fs::read(&path)?;
            out.insert(rel.to_string_lossy().into_owned(), sha256_hex(&bytes));
        }
    }
    Ok(())
}

/// Writes `value` as pretty JSON to `path`, whole.
pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), SweepError> {
    let mut bytes = serde_json::to_vec_pretty(value).map_err(|e| SweepError::Json {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })?;
    bytes.push(b'\n');
    crate::fsutil::write_file_atomic(path, &bytes).map_err(|e| SweepError::io(path, e))
}

/// Writes `value` as RON to `path`, whole. The units' results are RON because RON writes
/// and reads every f64 exactly (serde_json's default reader may be one ulp off), so the
/// merge sees the very numbers a unit computed.
pub(crate) fn write_ron<T: Serialize>(path: &Path, value: &T) -> Result<(), SweepError> {
    let mut text =
        ron::ser::to_string_pretty(value, ron::ser::PrettyConfig::default()).map_err(|e| {
            SweepError::Json {
                path: path.to_path_buf(),
                msg: e.to_string(),
            }
        })?;
    text.push('\n');
    crate::fsutil::write_file_atomic(path, text.as_bytes()).map_err(|e| SweepError::io(path, e))
}

/// Reads the RON file at `path`.
pub(crate) fn read_ron<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, SweepError> {
    Ok(crate::error::ConfigError::read_ron(path)?)
}

/// Reads the JSON file at `path`.
pub(crate) fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, SweepError> {
    let bytes = std::fs::read(path).map_err(|e| SweepError::io(path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| SweepError::Json {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })
}
