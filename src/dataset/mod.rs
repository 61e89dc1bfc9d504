//! Datasets: a directory with `manifest.json` and one CSV (with header) per theme object.
//!
//! The directory is written whole or not at all ([`crate::fsutil::write_dir_atomic`]);
//! loading validates every row, so a malformed file is one error naming file and line.

pub mod encode;
pub mod io;
pub mod record;
pub mod voxsim;
pub mod voxsim_later;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

pub use record::{COLUMN_NAMES, EpisodeRecord, RECORD_COLUMNS};

/// Version of the dataset directory layout written into the manifest.
pub const FORMAT_VERSION: u32 = 1;

/// Errors of dataset reading, validation and writing; each names its file and, where it
/// applies, the 1-based line.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// An operating-system error on `path`.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A row with the wrong number of fields.
    #[error("{path}:{line}: expected {expected} columns, found {found}")]
    ColumnCount {
        path: PathBuf,
        line: u64,
        expected: usize,
        found: usize,
    },
    /// A field that is not a finite number.
    #[error("{path}:{line}: column {column} is not a finite number: {text:?}")]
    NotANumber {
        path: PathBuf,
        line: u64,
        column: usize,
        text: String,
    },
    /// An episode, theme or destination id that is not a whole, non-negative number.
    #[error(
        "{path}:{line}: ids (episode, theme type, destination type) must be whole non-negative numbers"
    )]
    BadId { path: PathBuf, line: u64 },
    /// An object (class) without any row.
    #[error("{path}:{line}: no rows of theme type {type_id} (empty class)")]
    EmptyClass {
        path: PathBuf,
        line: u64,
        type_id: u32,
    },
    /// Rows of one episode that are not contiguous.
    #[error(
        "{path}:{line}: rows of episode {episode} are scattered (the episode already ended at line {previous_line})"
    )]
    ScatteredEpisode {
        path: PathBuf,
        line: u64,
        episode: u32,
        previous_line: u64,
    },
    /// A row of another theme type inside an object's file.
    #[error("{path}:{line}: theme type {found}, expected {expected}")]
    WrongThemeType {
        path: PathBuf,
        line: u64,
        expected: u32,
        found: u32,
    },
    /// A header row that differs from [`COLUMN_NAMES`].
    #[error("{path}:{line}: header differs from the record columns ({detail})")]
    BadHeader {
        path: PathBuf,
        line: u64,
        detail: String,
    },
    /// A manifest that cannot be parsed or does not match its CSV files.
    #[error("{path}: {detail}")]
    Manifest { path: PathBuf, detail: String },
    /// A dataset that cannot be built (duplicate or unusable object names, ...).
    #[error("invalid dataset: {0}")]
    Invalid(String),
}

impl From<std::io::Error> for DatasetError {
    fn from(source: std::io::Error) -> Self {
        DatasetError::Io {
            path: PathBuf::new(),
            source,
        }
    }
}

/// Where a dataset came from; free-form so that both importers and the simulator can fill it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// What produced the rows, e.g. `"voxsim-import"` or `"stackplay run"`.
    pub source: String,
    /// Scene file or name the rows were recorded in.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene: Option<String>,
    /// Policy (agent) that acted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<String>,
    /// Seed of the run that recorded the rows.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Anything else worth keeping (e.g. the imported directory and prefix).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub notes: Option<String>,
}

/// One object's entry in the manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectEntry {
    /// Object name, unique in the dataset (the name experiments refer to).
    pub name: String,
    /// Theme type id written in column 1 of every row.
    pub type_id: u32,
    /// The class this object belongs to when judging novelty (a small cube is a `cube`);
    /// absent means the object is its own class.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<String>,
    /// CSV file name inside the dataset directory.
    pub file: String,
    /// Number of rows (attempts) in the file.
    pub rows: usize,
    /// Number of episodes in the file.
    pub episodes: usize,
}

/// `manifest.json`: provenance, program version, column names and the objects.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// Layout version ([`FORMAT_VERSION`]).
    pub format: u32,
    /// Version of the program that wrote the dataset.
    pub program_version: String,
    /// Where the rows came from.
    pub provenance: Provenance,
    /// Column names of every CSV, in record order.
    pub columns: Vec<String>,
    /// The objects, in dataset order.
    pub objects: Vec<ObjectEntry>,
}

/// The rows of one theme object.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetObject {
    /// Unique object name.
    pub name: String,
    /// Theme type id of every row.
    pub type_id: u32,
    /// Class for novelty truth; `None` = its own name.
    pub kind: Option<String>,
    /// Rows in episode order; the rows of one episode are contiguous.
    pub records: Vec<EpisodeRecord>,
}

impl DatasetObject {
    /// An object that is its own class.
    pub fn new(name: impl Into<String>, type_id: u32, records: Vec<EpisodeRecord>) -> Self {
        Self {
            name: name.into(),
            type_id,
            kind: None,
            records,
        }
    }

    /// The class this object counts as when judging novelty.
    pub fn kind(&self) -> &str {
        self.kind.as_deref().unwrap_or(&self.name)
    }

    /// Number of episodes (runs of equal episode numbers).
    pub fn episode_count(&self) -> usize {
        count_episodes(&self.records)
    }
}

/// Number of runs of equal episode numbers.
pub fn count_episodes(records: &[EpisodeRecord]) -> usize {
    let mut n = 0;
    let mut prev = None;
    for r in records {
        if prev != Some(r.episode) {
            n += 1;
            prev = Some(r.episode);
        }
    }
    n
}

/// A loaded or freshly built dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Provenance of the rows.
    pub provenance: Provenance,
    /// Objects in dataset order.
    pub objects: Vec<DatasetObject>,
}

/// Manifest file name inside a dataset directory.
pub const MANIFEST_FILE: &str = "manifest.json";

impl Dataset {
    /// Builds a dataset, checking names (unique, non-empty), non-empty objects, theme types
    /// and contiguous episodes.
    pub fn new(provenance: Provenance, objects: Vec<DatasetObject>) -> Result<Self, DatasetError> {
        if objects.is_empty() {
            return Err(DatasetError::Invalid(
                "a dataset needs at least one object".into(),
            ));
        }
        let mut files = std::collections::BTreeSet::new();
        for (i, o) in objects.iter().enumerate() {
            if o.name.trim().is_empty() || o.name.contains(',') {
                return Err(DatasetError::Invalid(format!(
                    "object name {:?} must be non-empty and contain no comma",
                    o.name
                )));
            }
            if objects[..i].iter().any(|p| p.name == o.name) {
                return Err(DatasetError::Invalid(format!(
                    "duplicate object name {:?}",
                    o.name
                )));
            }
            if !files.insert(io::file_name_for(&o.name)) {
                return Err(DatasetError::Invalid(format!(
                    "object name {:?} maps to the same file name as another",
                    o.name
                )));
            }
            let path = PathBuf::from(io::file_name_for(&o.name));
            io::validate_records(&path, &o.records, o.type_id, |i| i as u64 + 2)?;
        }
        Ok(Self {
            provenance,
            objects,
        })
    }

    /// Builds a dataset from `objects` and writes it to `path` in one step (the simulator's
    /// entry point); the directory appears whole or not at all.
    pub fn create(
        path: &Path,
        provenance: Provenance,
        objects: Vec<DatasetObject>,
    ) -> Result<Self, DatasetError> {
        let ds = Self::new(provenance, objects)?;
        ds.write(path)?;
        Ok(ds)
    }

    /// The manifest describing this dataset.
    pub fn manifest(&self) -> Manifest {
        Manifest {
            format: FORMAT_VERSION,
            program_version: env!("CARGO_PKG_VERSION").to_owned(),
            provenance: self.provenance.clone(),
            columns: COLUMN_NAMES.iter().map(|s| (*s).to_owned()).collect(),
            objects: self
                .objects
                .iter()
                .map(|o| ObjectEntry {
                    name: o.name.clone(),
                    type_id: o.type_id,
                    kind: o.kind.clone(),
                    file: io::file_name_for(&o.name),
                    rows: o.records.len(),
                    episodes: o.episode_count(),
                })
                .collect(),
        }
    }

    /// Writes the directory atomically (replacing an old one at `path`).
    pub fn write(&self, path: &Path) -> Result<(), DatasetError> {
        io::write_dataset(self, path)
    }

    /// Loads and validates a dataset directory.
    pub fn load(path: &Path) -> Result<Self, DatasetError> {
        io::load_dataset(path)
    }

    /// The object called `name`.
    pub fn object(&self, name: &str) -> Option<&DatasetObject> {
        self.objects.iter().find(|o| o.name == name)
    }

    /// Object names in dataset order.
    pub fn object_names(&self) -> Vec<&str> {
        self.objects.iter().map(|o| o.name.as_str()).collect()
    }
}
