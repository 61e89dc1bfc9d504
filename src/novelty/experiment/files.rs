//! An experiment's files: `<name>.json` (the result) and `<name>-embeddings.csv`, each
//! written whole or not at all.

use super::*;

/// Writes every result's outputs into `dir` (see [`write_outputs`]) once all are made,
/// so a run stopped half-way leaves none. `dir` must be absent, empty or stackplay's
/// ([`crate::fsutil::claim_dir`]): files are never mixed into a folder of the user's.
pub fn write_all_outputs(results: &[ExperimentResult], dir: &Path) -> Result<(), NoveltyError> {
    crate::fsutil::claim_dir(dir)?;
    results.iter().try_for_each(|r| write_outputs(r, dir))
}

/// The embeddings as CSV text: `repetition,object,episode,e0..e63`.
pub fn embeddings_csv(result: &ExperimentResult) -> String {
    use std::fmt::Write as _;
    let mut s = String::from("repetition,object,episode");
    for i in 0..HIDDEN {
        let _ = write!(s, ",e{i}");
    }
    s.push('\n');
    for r in &result.embeddings {
        let name = result.objects.get(r.object).map_or("", String::as_str);
        let _ = write!(s, "{},{},{}", r.repetition, name, r.episode);
        for v in &r.values {
            let _ = write!(s, ",{v}");
        }
        s.push('\n');
    }
    s
}

/// Writes `<dir>/<name>-embeddings.csv` and `<dir>/<name>.json` atomically.
pub fn write_outputs(result: &ExperimentResult, dir: &Path) -> Result<(), NoveltyError> {
    let stem = crate::dataset::io::sanitize(&result.name);
    let csv_path = dir.join(format!("{stem}-embeddings.csv"));
    let json_path = dir.join(format!("{stem}.json"));
    // both are made before either is written, so a failure leaves neither
    let json = serde_json::to_string_pretty(result).map_err(|e| NoveltyError::Json {
        path: json_path.clone(),
        msg: e.to_string(),
    })?;
    let csv = embeddings_csv(result);
    for (path, text) in [(csv_path, csv), (json_path, json)] {
        crate::fsutil::write_file_atomic(&path, text.as_bytes())
            .map_err(|source| NoveltyError::Io { path, source })?;
    }
    Ok(())
}
