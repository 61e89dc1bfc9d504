//! What units leave in `DIR/units/<id>/`, and how it is checked: the result files of each
//! stage (RON), the manifest of hashes every unit writes last, the failure record.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::SweepError;
use super::plan::{Stage, Unit};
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
    /// Each input unit's [`Manifest::digest`] when this unit read it.
    #[serde(default)]
    pub inputs: BTreeMap<String, String>,
}

impl Manifest {
    /// The SHA-256 of its files and their hashes (not of its times): the same outputs give
    /// the same digest however often they are made.
    pub fn digest(&self) -> String {
        let lines: String = self
            .files
            .iter()
            .map(|(f, h)| format!("{h}  {f}\n"))
            .collect();
        sha256_hex(lines.as_bytes())
    }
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

/// Why a unit's outputs do not count as done.
#[derive(Debug, Clone, PartialEq)]
pub enum Unverified {
    /// No manifest: the unit has not run (or was removed).
    NotRun,
    /// Its outputs do not match its manifest, or the manifest is incomplete.
    Corrupt(String),
    /// Its outputs are whole, but an input changed after it ran.
    Stale(String),
}

impl std::fmt::Display for Unverified {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Unverified::NotRun => write!(f, "not run"),
            Unverified::Corrupt(why) => write!(f, "{why}"),
            Unverified::Stale(why) => write!(f, "stale: {why}"),
        }
    }
}

/// The manifest of unit `id` as it lies on disk (not checked).
pub fn read_manifest(dir: &Path, id: &str) -> Result<Manifest, Unverified> {
    let path = manifest_path(dir, id);
    let text = crate::limits::read_bounded(&path, crate::limits::MAX_MANIFEST_BYTES, "manifest")
        .map_err(|e| match e {
            crate::limits::LimitError::Io { source, .. }
                if source.kind() == std::io::ErrorKind::NotFound =>
            {
                Unverified::NotRun
            }
            other => Unverified::Corrupt(other.to_string()),
        })?;
    serde_json::from_slice(&text).map_err(|e| Unverified::Corrupt(format!("manifest: {e}")))
}

/// Unit `unit`'s manifest, if its outputs are complete (every file of its outputs listed,
/// none outside them, each matching its hash) and no input changed after it ran.
pub fn verify(dir: &Path, unit: &Unit) -> Result<Manifest, Unverified> {
    let m = read_manifest(dir, &unit.id)?;
    if m.unit != unit.id {
        return Err(Unverified::Corrupt(format!(
            "its manifest is of unit {:?}",
            m.unit
        )));
    }
    check_listing(dir, unit, &m).map_err(Unverified::Corrupt)?;
    for (file, want) in &m.files {
        let bytes = std::fs::read(dir.join(file))
            .map_err(|e| Unverified::Corrupt(format!("{file}: {e}")))?;
        if &sha256_hex(&bytes) != want {
            return Err(Unverified::Corrupt(format!(
                "{file} does not match its hash in the manifest"
            )));
        }
    }
    check_inputs(dir, unit, &m).map_err(Unverified::Stale)?;
    Ok(m)
}

/// Whether every input's manifest is the one `m` recorded.
fn check_inputs(dir: &Path, unit: &Unit, m: &Manifest) -> Result<(), String> {
    for input in &unit.inputs {
        let now = read_manifest(dir, input).ok().map(|i| i.digest());
        if now.is_none() || now.as_ref() != m.inputs.get(input) {
            return Err(format!("its input {input} changed after it ran"));
        }
    }
    Ok(())
}

/// The folder every unit's manifest lies in, beside its own outputs (the merge's).
fn own_folder(unit: &Unit) -> String {
    format!("units/{}", unit.id)
}

/// Whether `m` lists files only under the unit's outputs, every file found under them
/// (but the manifest and `fsutil`'s folder marks), and what the unit's stage must leave.
fn check_listing(dir: &Path, unit: &Unit, m: &Manifest) -> Result<(), String> {
    if m.files.is_empty() {
        return Err("its manifest lists no files".to_owned());
    }
    let outputs: Vec<&Path> = unit.outputs.iter().map(Path::new).collect();
    for file in m.files.keys() {
        let p = Path::new(file);
        let plain = p
            .components()
            .all(|c| matches!(c, std::path::Component::Normal(_)));
        if !plain || !outputs.iter().any(|o| p.starts_with(o)) {
            return Err(format!("its manifest lists {file:?}, outside its outputs"));
        }
    }
    let manifest = format!("{}/manifest.json", own_folder(unit));
    // the mark `fsutil` leaves in each folder it writes is written after the manifest
    let mark =
        |f: &str| Path::new(f).file_name() == Some(std::ffi::OsStr::new(crate::fsutil::OWNER_MARK));
    for o in &unit.outputs {
        for file in files_under(dir, Path::new(o)) {
            if file != manifest && !mark(&file) && !m.files.contains_key(&file) {
                return Err(format!("{file} is not in its manifest"));
            }
        }
    }
    for want in required(unit) {
        if !m
            .files
            .keys()
            .any(|f| f == &want || f.starts_with(&format!("{want}/")))
        {
            return Err(format!("its manifest lists no {want}"));
        }
    }
    Ok(())
}

/// The files (and folders) a unit of each stage must leave, relative to the plan folder.
fn required(unit: &Unit) -> Vec<String> {
    let own = own_folder(unit);
    match unit.stage {
        Stage::Train => vec![format!("{own}/policy"), format!("{own}/policy.ron")],
        Stage::Eval => vec![format!("{own}/dataset"), format!("{own}/eval.ron")],
        Stage::Novelty => vec![format!("{own}/experiment.ron")],
        Stage::Merge => vec!["summary.json".to_owned(), "report.md".to_owned()],
    }
}

/// The files at or under `rel` in `dir`, relative to `dir` (none where it is missing).
fn files_under(dir: &Path, rel: &Path) -> Vec<String> {
    let path = dir.join(rel);
    if path.is_file() {
        return vec![rel.to_string_lossy().into_owned()];
    }
    let mut found = Vec::new();
    if path.is_dir() && list_tree(dir, &path, &mut found).is_err() {
        return Vec::new();
    }
    found
}

/// The files under `root`, relative to `base` (as [`hash_tree`] names them).
fn list_tree(base: &Path, root: &Path, out: &mut Vec<String>) -> std::io::Result<()> {
    for_each_file(base, root, &mut |rel, _| {
        out.push(rel);
        Ok(())
    })
}

/// Calls `visit` with each file under `root` (recursively): its name relative to `base`,
/// and its path.
fn for_each_file(
    base: &Path,
    root: &Path,
    visit: &mut dyn FnMut(String, &Path) -> std::io::Result<()>,
) -> std::io::Result<()> {
    for entry in std::fs::read_dir(root)? {
        let path = entry?.path();
        if path.is_dir() {
            for_each_file(base, &path, visit)?;
        } else {
            let rel = path.strip_prefix(base).unwrap_or(&path);
            visit(rel.to_string_lossy().into_owned(), &path)?;
        }
    }
    Ok(())
}

/// The hidden temporaries a stopped or killed run of `unit` may have left beside its
/// outputs and its own folder (`.<name>.tmp-…`, as `fsutil` names them).
pub fn temporaries(dir: &Path, unit: &Unit) -> Vec<PathBuf> {
    let mut targets: Vec<PathBuf> = unit.outputs.iter().map(|o| dir.join(o)).collect();
    targets.push(unit_dir(dir, &unit.id));
    targets.dedup();
    let mut out = Vec::new();
    for t in &targets {
        let (Some(parent), Some(name)) = (t.parent(), t.file_name()) else {
            continue;
        };
        let prefix = format!(".{}.tmp-", name.to_string_lossy());
        let Ok(rd) = std::fs::read_dir(parent) else {
            continue;
        };
        out.extend(
            rd.flatten()
                .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
                .map(|e| e.path()),
        );
    }
    out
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
    for_each_file(base, root, &mut |rel, path| {
        out.insert(rel, sha256_hex(&std::fs::read(path)?));
        Ok(())
    })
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

/// The bytes of the JSON file at `path`, refused past [`crate::limits::MAX_MANIFEST_BYTES`].
pub(crate) fn read_json_bytes(path: &Path) -> Result<Vec<u8>, SweepError> {
    crate::limits::read_bounded(path, crate::limits::MAX_MANIFEST_BYTES, "JSON file")
        .map_err(|e| SweepError::Config(e.into()))
}

/// Reads the JSON file at `path`.
pub(crate) fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, SweepError> {
    let bytes = read_json_bytes(path)?;
    serde_json::from_slice(&bytes).map_err(|e| SweepError::Json {
        path: path.to_path_buf(),
        msg: e.to_string(),
    })
}
