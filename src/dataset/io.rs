//! Reading and writing dataset directories and parsing record rows.

use std::path::{Path, PathBuf};

use super::record::format_number;
use super::{
    COLUMN_NAMES, Dataset, DatasetError, DatasetObject, EpisodeRecord, MANIFEST_FILE, Manifest,
    RECORD_COLUMNS,
};
use crate::fsutil::write_dir_atomic;
use crate::limits;

/// `name` with characters outside `[A-Za-z0-9._-]` replaced by `_` (safe as a file name).
pub fn sanitize(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// CSV file name of an object inside a dataset directory.
pub fn file_name_for(name: &str) -> String {
    format!("{}.csv", sanitize(name))
}

/// Parses one row of 28 fields (`line` is 1-based, for messages).
pub fn parse_row(
    path: &Path,
    line: u64,
    fields: &csv::StringRecord,
) -> Result<EpisodeRecord, DatasetError> {
    if fields.len() != RECORD_COLUMNS {
        return Err(DatasetError::ColumnCount {
            path: path.to_owned(),
            line,
            expected: RECORD_COLUMNS,
            found: fields.len(),
        });
    }
    record_from(path, line, fields, &std::array::from_fn(|i| i))
}

/// The record whose column `i` is the finite number in field `columns[i]` of `fields`
/// (a row of any layout, checked for width by the caller); `line` names it in messages.
pub fn record_from(
    path: &Path,
    line: u64,
    fields: &csv::StringRecord,
    columns: &[usize; RECORD_COLUMNS],
) -> Result<EpisodeRecord, DatasetError> {
    let mut row = [0.0; RECORD_COLUMNS];
    for (slot, &column) in row.iter_mut().zip(columns) {
        let text = fields.get(column).unwrap_or_default();
        *slot = text
            .trim()
            .parse()
            .ok()
            .filter(|v: &f64| v.is_finite())
            .ok_or_else(|| DatasetError::NotANumber {
                path: path.to_owned(),
                line,
                column,
                text: text.to_owned(),
            })?;
    }
    EpisodeRecord::from_row(&row).ok_or_else(|| DatasetError::BadId {
        path: path.to_owned(),
        line,
    })
}

/// Checks an object's rows: at least one, all of `type_id`, each episode contiguous.
/// `line_of(i)` gives the file line of row `i` for messages.
pub fn validate_records(
    path: &Path,
    records: &[EpisodeRecord],
    type_id: u32,
    line_of: impl Fn(usize) -> u64,
) -> Result<(), DatasetError> {
    if records.is_empty() {
        return Err(DatasetError::EmptyClass {
            path: path.to_owned(),
            line: line_of(0),
            type_id,
        });
    }
    // episode -> line of its last row, for episodes that have ended
    let mut ended: std::collections::HashMap<u32, u64> = std::collections::HashMap::new();
    let mut current: Option<(u32, u64)> = None;
    for (i, r) in records.iter().enumerate() {
        let line = line_of(i);
        if r.theme_type != type_id {
            return Err(DatasetError::WrongThemeType {
                path: path.to_owned(),
                line,
                expected: type_id,
                found: r.theme_type,
            });
        }
        match current {
            Some((ep, _)) if ep == r.episode => current = Some((ep, line)),
            _ => {
                if let Some(&previous_line) = ended.get(&r.episode) {
                    return Err(DatasetError::ScatteredEpisode {
                        path: path.to_owned(),
                        line,
                        episode: r.episode,
                        previous_line,
                    });
                }
                if let Some((ep, last)) = current {
                    ended.insert(ep, last);
                }
                current = Some((r.episode, line));
            }
        }
    }
    Ok(())
}

/// Formats records as CSV text, one row per record, optionally with the header.
pub fn records_to_csv(records: &[EpisodeRecord], header: bool) -> String {
    let mut s = String::new();
    if header {
        s.push_str(&COLUMN_NAMES.join(","));
        s.push('\n');
    }
    for r in records {
        for (i, v) in r.to_row().iter().enumerate() {
            if i > 0 {
                s.push(',');
            }
            s.push_str(&format_number(*v));
        }
        s.push('\n');
    }
    s
}

/// Rows of a CSV file with their 1-based line numbers.
pub type LinedRows = Vec<(u64, csv::StringRecord)>;

/// Reads `path` as CSV into (line, fields) pairs: the header (when `has_header`) and the
/// rows. The file and its lines are bounded ([`crate::limits`]); a leading byte-order mark
/// is skipped.
pub fn read_csv_rows(
    path: &Path,
    has_header: bool,
) -> Result<(Option<(u64, csv::StringRecord)>, LinedRows), DatasetError> {
    let bytes = limits::read_bounded(path, limits::MAX_CSV_BYTES, "CSV file")?;
    limits::check_lines(path, &bytes, limits::MAX_LINE_BYTES)?;
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .from_reader(limits::strip_bom(&bytes));
    let mut header = None;
    let mut rows = Vec::new();
    for (i, rec) in reader.records().enumerate() {
        let rec = rec.map_err(|e| DatasetError::NotANumber {
            path: path.to_owned(),
            line: e.position().map_or(i as u64 + 1, |p| p.line()),
            column: 0,
            text: e.to_string(),
        })?;
        let line = rec.position().map_or(i as u64 + 1, |p| p.line());
        if rec.iter().all(|f| f.trim().is_empty()) {
            continue;
        }
        if has_header && header.is_none() && i == 0 {
            header = Some((line, rec));
        } else {
            rows.push((line, rec));
        }
    }
    Ok((header, rows))
}

fn manifest_error(path: &Path, detail: impl Into<String>) -> DatasetError {
    DatasetError::Manifest {
        path: path.to_owned(),
        detail: detail.into(),
    }
}

/// Writes `ds` to the directory `path` atomically.
pub fn write_dataset(ds: &Dataset, path: &Path) -> Result<(), DatasetError> {
    let manifest = ds.manifest();
    let json = serde_json::to_string_pretty(&manifest)
        .map_err(|e| manifest_error(&path.join(MANIFEST_FILE), e.to_string()))?;
    let files: Vec<(String, String)> = ds
        .objects
        .iter()
        .zip(&manifest.objects)
        .map(|(o, e)| (e.file.clone(), records_to_csv(&o.records, true)))
        .collect();
    write_dir_atomic(path, |tmp: &Path| -> Result<(), DatasetError> {
        let put = |name: &str, text: &[u8]| {
            let p = tmp.join(name);
            std::fs::write(&p, text).map_err(|source| DatasetError::Io {
                path: path.join(name),
                source,
            })
        };
        for (name, text) in &files {
            put(name, text.as_bytes())?;
        }
        put(MANIFEST_FILE, format!("{json}\n").as_bytes())
    })
    .map_err(|e| match e {
        DatasetError::Io { path: p, source } if p.as_os_str().is_empty() => DatasetError::Io {
            path: path.to_owned(),
            source,
        },
        other => other,
    })
}

/// Refuses an object's `file` that is not a plain name in the dataset's folder (a path
/// out of it, an absolute path) or that is hidden (`.` first, as temporary files are).
fn check_file_name(mpath: &Path, object: &str, file: &str) -> Result<(), DatasetError> {
    let refuse = |why: &str| {
        manifest_error(
            mpath,
            format!("object {object:?}: file {file:?} is not a plain name: {why}"),
        )
    };
    crate::fsutil::plain_name("file", file).map_err(|e| refuse(e.why))?;
    if file.starts_with('.') {
        return Err(refuse("it is hidden (starts with `.`)"));
    }
    Ok(())
}

/// Loads the directory `path`: manifest, then each object's CSV, validating every row.
pub fn load_dataset(path: &Path) -> Result<Dataset, DatasetError> {
    let mpath = path.join(MANIFEST_FILE);
    let text = limits::read_to_string_bounded(&mpath, limits::MAX_MANIFEST_BYTES, "manifest")?;
    let manifest: Manifest =
        serde_json::from_str(&text).map_err(|e| manifest_error(&mpath, e.to_string()))?;
    if manifest.format != super::FORMAT_VERSION {
        return Err(manifest_error(
            &mpath,
            format!("unsupported format {}", manifest.format),
        ));
    }
    if manifest.columns.iter().map(String::as_str).ne(COLUMN_NAMES) {
        return Err(manifest_error(
            &mpath,
            "columns differ from the record layout",
        ));
    }
    let mut objects = Vec::with_capacity(manifest.objects.len());
    for entry in &manifest.objects {
        check_file_name(&mpath, &entry.name, &entry.file)?;
        let csv_path: PathBuf = path.join(&entry.file);
        let (header, rows) = read_csv_rows(&csv_path, true)?;
        match &header {
            Some((line, h)) if h.iter().map(str::trim).ne(COLUMN_NAMES) => {
                return Err(DatasetError::BadHeader {
                    path: csv_path,
                    line: *line,
                    detail: format!("found {} fields starting {:?}", h.len(), h.get(0)),
                });
            }
            None => {
                return Err(DatasetError::EmptyClass {
                    path: csv_path,
                    line: 1,
                    type_id: entry.type_id,
                });
            }
            _ => {}
        }
        let mut lines = Vec::with_capacity(rows.len());
        let mut records = Vec::with_capacity(rows.len());
        for (line, fields) in &rows {
            records.push(parse_row(&csv_path, *line, fields)?);
            lines.push(*line);
        }
        let end_line = lines.last().map_or(2, |l| l + 1);
        validate_records(&csv_path, &records, entry.type_id, |i| {
            lines.get(i).copied().unwrap_or(end_line)
        })?;
        if records.len() != entry.rows {
            return Err(manifest_error(
                &mpath,
                format!(
                    "object {:?}: manifest says {} rows, {} has {}",
                    entry.name,
                    entry.rows,
                    entry.file,
                    records.len()
                ),
            ));
        }
        objects.push(DatasetObject {
            name: entry.name.clone(),
            type_id: entry.type_id,
            kind: entry.kind.clone(),
            records,
        });
    }
    Dataset::new(manifest.provenance, objects)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::Provenance;

    fn rec(episode: u32, theme: u32, x: f64) -> EpisodeRecord {
        EpisodeRecord {
            episode,
            theme_type: theme,
            reward: x,
            action: [x, 2.0 * x],
            ..Default::default()
        }
    }

    #[test]
    fn write_then_load_round_trips_and_manifest_names_provenance() {
        let dir = std::env::temp_dir().join(format!("stackplay-ds-{}", std::process::id()));
        let objs = vec![
            DatasetObject::new(
                "a thing",
                7,
                vec![rec(0, 7, 1.5), rec(0, 7, -2.25), rec(1, 7, 3.0)],
            ),
            DatasetObject {
                kind: Some("a thing".into()),
                ..DatasetObject::new("b", 8, vec![rec(5, 8, 1e-7)])
            },
        ];
        let prov = Provenance {
            source: "test".into(),
            seed: Some(9),
            ..Default::default()
        };
        let ds = Dataset::create(&dir.join("ds"), prov, objs).expect("write");
        let back = Dataset::load(&dir.join("ds")).expect("load");
        assert_eq!(back, ds);
        let m = back.manifest();
        assert_eq!(m.objects[0].file, "a_thing.csv");
        assert_eq!(m.objects[0].episodes, 2);
        assert_eq!(back.objects[1].kind(), "a thing");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn scattered_episode_is_rejected_with_its_line() {
        let recs = vec![rec(0, 1, 0.0), rec(1, 1, 0.0), rec(0, 1, 0.0)];
        let e = validate_records(Path::new("f.csv"), &recs, 1, |i| i as u64 + 1).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("f.csv:3") && msg.contains("episode 0"),
            "{msg}"
        );
    }
}
