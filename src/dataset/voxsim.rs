//! VoxSim's CSV files, one per theme object, named `<prefix>-<suffix>.csv` (or
//! `<prefix>-<suffix>-<anything>.csv`, as BabyVW's later data gathering named them), in
//! either layout: the 2021 one (28 columns, no header) or the later one
//! ([`super::voxsim_later`]), told apart by each file's first row; import into a
//! [`Dataset`] and export back in either.
//!
//! The table [`VOXSIM_FILES`] is the one place in the program that names the objects of
//! the original study and of BabyVW's later data set: it is a description of those files,
//! not experiment logic.

use std::path::{Path, PathBuf};

use super::io::{parse_row, read_csv_rows, records_to_csv, validate_records};
use super::voxsim_later::{self, Layout};
use super::{Dataset, DatasetError, DatasetObject, Provenance};
use crate::fsutil::write_dir_atomic;

/// One file of the VoxSim layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VoxsimFile {
    /// File name after `<prefix>-`, without `.csv`.
    pub suffix: &'static str,
    /// Theme type id of the rows kept from that file.
    pub type_id: u32,
    /// Object name in the imported dataset.
    pub object: &'static str,
    /// Class the object counts as for novelty truth (`None`: its own).
    pub kind: Option<&'static str>,
}

/// The files of a VoxSim evaluation: the paper's five, in the reference order, then the
/// later data set's (`DataGatherer.cs`), with BabyVW's type ids.
pub const VOXSIM_FILES: [VoxsimFile; 10] = [
    VoxsimFile {
        suffix: "2cubes",
        type_id: 0,
        object: "cube",
        kind: None,
    },
    VoxsimFile {
        suffix: "cube_sphere",
        type_id: 1,
        object: "sphere",
        kind: None,
    },
    VoxsimFile {
        suffix: "cube_cylinder",
        type_id: 2,
        object: "cylinder",
        kind: None,
    },
    VoxsimFile {
        suffix: "cube_capsule",
        type_id: 3,
        object: "capsule",
        kind: None,
    },
    VoxsimFile {
        suffix: "bigcube_smallcube",
        type_id: 4,
        object: "small_cube",
        kind: Some("cube"),
    },
    later("cube_egg", 5, "egg"),
    later("cube_rectprism", 6, "rect_prism"),
    later("cube_cone", 7, "cone"),
    later("cube_pyramid", 8, "pyramid"),
    later("cube_banana", 9, "banana"),
];

const fn later(suffix: &'static str, type_id: u32, object: &'static str) -> VoxsimFile {
    VoxsimFile {
        suffix,
        type_id,
        object,
        kind: None,
    }
}

/// Reads one VoxSim file in either layout, keeping the rows whose theme type is
/// `type_id`. Every row is checked; kept rows must form contiguous episodes.
pub fn read_voxsim_file(
    path: &Path,
    type_id: u32,
) -> Result<Vec<super::EpisodeRecord>, DatasetError> {
    let (_, mut rows) = read_csv_rows(path, false)?;
    let Some((line, first)) = rows.first() else {
        return Err(DatasetError::Invalid(format!(
            "{}: no rows",
            path.display()
        )));
    };
    let parsed = match voxsim_later::detect(path, *line, first)? {
        Layout::Original => rows
            .iter()
            .map(|(line, fields)| Ok((*line, parse_row(path, *line, fields)?)))
            .collect::<Result<Vec<_>, DatasetError>>()?,
        Layout::Later { observation } => {
            rows.remove(0);
            voxsim_later::records(path, &rows, observation)?
        }
    };
    let mut lines = Vec::new();
    let mut records = Vec::new();
    for (line, r) in parsed {
        if r.theme_type == type_id {
            records.push(r);
            lines.push(line);
        }
    }
    let end_line = rows.last().map_or(1, |(l, _)| l + 1);
    validate_records(path, &records, type_id, |i| {
        lines.get(i).copied().unwrap_or(end_line)
    })?;
    Ok(records)
}

/// Path of the VoxSim file for `suffix` in `dir`.
pub fn voxsim_path(dir: &Path, prefix: &str, suffix: &str) -> PathBuf {
    dir.join(format!("{prefix}-{suffix}.csv"))
}

/// The file for `suffix` in `dir`: `<prefix>-<suffix>.csv`, else the one
/// `<prefix>-<suffix>-*.csv` (BabyVW's later names add the run's settings); `None` if
/// there is neither, an error if several match.
fn find_voxsim_file(
    dir: &Path,
    prefix: &str,
    suffix: &str,
) -> Result<Option<PathBuf>, DatasetError> {
    let exact = voxsim_path(dir, prefix, suffix);
    if exact.exists() {
        return Ok(Some(exact));
    }
    let start = format!("{prefix}-{suffix}-");
    let entries = std::fs::read_dir(dir).map_err(|source| DatasetError::Io {
        path: dir.to_owned(),
        source,
    })?;
    let mut found: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(&start) && n.ends_with(".csv"))
        })
        .collect();
    found.sort();
    match found.len() {
        0 => Ok(None),
        1 => Ok(found.pop()),
        _ => Err(DatasetError::Invalid(format!(
            "{} files match {}; keep one",
            found.len(),
            dir.join(format!("{start}*.csv")).display()
        ))),
    }
}

/// The layout `export_voxsim` writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum ExportLayout {
    /// The 2021 files: no header, 28 columns.
    #[default]
    Original,
    /// `StackingAgent.WriteOutSample`'s: a header, 41 columns.
    Later,
}

/// Refuses a `prefix` that is not a plain name (`../x` would read or write outside
/// `dir`), before anything is read or written; the message names `dir`.
pub fn check_prefix(dir: &Path, prefix: &str) -> Result<(), DatasetError> {
    crate::fsutil::plain_name("prefix", prefix).map_err(|e| DatasetError::Manifest {
        path: dir.to_owned(),
        detail: e.to_string(),
    })
}

/// Imports the VoxSim files `<dir>/<prefix>-*.csv` that exist (at least one must).
/// The prefix must be a plain name ([`check_prefix`]).
pub fn import_voxsim(dir: &Path, prefix: &str) -> Result<Dataset, DatasetError> {
    check_prefix(dir, prefix)?;
    let mut objects = Vec::new();
    for f in &VOXSIM_FILES {
        let Some(path) = find_voxsim_file(dir, prefix, f.suffix)? else {
            continue;
        };
        let records = read_voxsim_file(&path, f.type_id)?;
        objects.push(DatasetObject {
            name: f.object.to_owned(),
            type_id: f.type_id,
            kind: f.kind.map(str::to_owned),
            records,
        });
    }
    if objects.is_empty() {
        return Err(DatasetError::Io {
            path: voxsim_path(dir, prefix, "*"),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "no VoxSim files found"),
        });
    }
    let provenance = Provenance {
        source: "voxsim-import".into(),
        notes: Some(format!("imported from {} prefix {prefix}", dir.display())),
        ..Default::default()
    };
    Dataset::new(provenance, objects)
}

/// Imports and writes the dataset to `out` (nothing is written if any file is malformed).
pub fn import_voxsim_to(dir: &Path, prefix: &str, out: &Path) -> Result<Dataset, DatasetError> {
    let ds = import_voxsim(dir, prefix)?;
    ds.write(out)?;
    Ok(ds)
}

/// File name suffix for an object: the VoxSim one for its type id, else its name.
pub fn suffix_for(object: &DatasetObject) -> String {
    VOXSIM_FILES
        .iter()
        .find(|f| f.type_id == object.type_id)
        .map_or_else(|| object.name.clone(), |f| f.suffix.to_owned())
}

/// Writes each object as `<out>/<prefix>-<suffix>.csv` in `layout`: the original
/// header-less one, or the later one with its header (each file written atomically; all
/// text is rendered before the first write). The prefix must be a plain name
/// ([`check_prefix`]).
pub fn export_voxsim(
    ds: &Dataset,
    prefix: &str,
    out: &Path,
    layout: ExportLayout,
) -> Result<Vec<PathBuf>, DatasetError> {
    check_prefix(out, prefix)?;
    let files: Vec<(PathBuf, String)> = ds
        .objects
        .iter()
        .map(|o| {
            (
                voxsim_path(out, prefix, &super::io::sanitize(&suffix_for(o))),
                match layout {
                    ExportLayout::Original => records_to_csv(&o.records, false),
                    ExportLayout::Later => voxsim_later::to_csv(&o.records),
                },
            )
        })
        .collect();
    for (i, (p, _)) in files.iter().enumerate() {
        if files[..i].iter().any(|(q, _)| q == p) {
            return Err(DatasetError::Invalid(format!(
                "two objects would be exported to {}",
                p.display()
            )));
        }
    }
    // the folder is written whole, marked as stackplay's, so a rerun may replace it
    write_dir_atomic(out, |tmp: &Path| {
        files.iter().try_for_each(|(path, text)| {
            let name = path.file_name().map_or_else(|| path.clone(), PathBuf::from);
            std::fs::write(tmp.join(name), text).map_err(|source| DatasetError::Io {
                path: path.clone(),
                source,
            })
        })
    })
    .map_err(|e| match e {
        DatasetError::Io { path, source } if path.as_os_str().is_empty() => DatasetError::Io {
            path: out.to_path_buf(),
            source,
        },
        other => other,
    })?;
    Ok(files.into_iter().map(|(p, _)| p).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(ep: u32, theme: u32) -> String {
        let mut v = vec![ep.to_string(), theme.to_string(), "0".into()];
        v.extend((3..28).map(|i| format!("{}.5", i)));
        v.join(",")
    }

    /// Writes a full five-file VoxSim directory where `bad` replaces one file's text.
    fn fixture(tag: &str, bad: Option<(&str, String)>) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("stackplay-vox-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("mkdir");
        for f in &VOXSIM_FILES {
            let text = match &bad {
                Some((suffix, t)) if *suffix == f.suffix => t.clone(),
                _ => [
                    row(0, f.type_id),
                    row(0, f.type_id),
                    row(1, 0),
                    row(1, f.type_id),
                ]
                .join("\n"),
            };
            std::fs::write(voxsim_path(&dir, "P", f.suffix), text).expect("write");
        }
        dir
    }

    fn import_error(tag: &str, text: String) -> String {
        let dir = fixture(tag, Some(("cube_capsule", text)));
        let out = dir.join("out");
        let err = import_voxsim_to(&dir, "P", &out).expect_err("malformed input must fail");
        assert!(!out.exists(), "nothing may be written on error");
        let leftovers: Vec<_> = std::fs::read_dir(&dir)
            .expect("read dir")
            .filter_map(Result::ok)
            .filter(|e| e.file_name().to_string_lossy().starts_with('.'))
            .collect();
        assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
        let _ = std::fs::remove_dir_all(&dir);
        err.to_string()
    }

    #[test]
    fn good_files_import_keeping_theme_rows_and_round_trip_through_export() {
        let dir = fixture("good", None);
        let ds = import_voxsim_to(&dir, "P", &dir.join("ds")).expect("import");
        assert_eq!(ds.objects.len(), VOXSIM_FILES.len());
        assert!(
            ds.objects
                .iter()
                .all(|o| o.records.len() == 3 || o.type_id == 0)
        );
        assert_eq!(
            ds.object("small_cube").map(DatasetObject::kind),
            Some("cube")
        );
        let exp = dir.join("exp");
        export_voxsim(&ds, "Q", &exp, ExportLayout::Original).expect("export");
        let back = import_voxsim(&exp, "Q").expect("reimport");
        assert_eq!(back.objects, ds.objects);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn wrong_column_count_names_file_and_line() {
        let msg = import_error("cols", format!("{}\n{}\n1,3,0,2", row(0, 3), row(0, 3)));
        assert!(
            msg.contains("P-cube_capsule.csv:3") && msg.contains("found 4"),
            "{msg}"
        );
    }

    #[test]
    fn non_number_names_file_and_line() {
        let bad = row(1, 3).replace("7.5", "seven");
        let msg = import_error("nan", format!("{}\n{}", row(0, 3), bad));
        assert!(
            msg.contains("P-cube_capsule.csv:2") && msg.contains("seven"),
            "{msg}"
        );
    }

    #[test]
    fn empty_class_names_file() {
        let msg = import_error("empty", format!("{}\n{}", row(0, 0), row(1, 0)));
        assert!(
            msg.contains("P-cube_capsule.csv") && msg.contains("empty class"),
            "{msg}"
        );
    }

    #[test]
    fn scattered_episode_names_file_and_line() {
        let text = [row(0, 3), row(1, 3), row(2, 3), row(1, 3)].join("\n");
        let msg = import_error("scatter", text);
        assert!(
            msg.contains("P-cube_capsule.csv:4") && msg.contains("episode 1"),
            "{msg}"
        );
    }
}
