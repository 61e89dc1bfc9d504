//! BabyVW's later log layout (`StackingAgent.WriteOutSample`): a header row, then one row
//! per attempt with the episode, theme and destination ids; the theme's start, mid (put
//! down) and end location, rotation and tilt; the action; the jitter; its bounds' centre and
//! size; the observation, as wide as the agent's options make it; then the reward, the
//! episode's total and mean, three columns its header does not name.
//!
//! A row maps onto a [`EpisodeRecord`] column for column, except the three locations, which
//! the record does not hold (BabyVW also scaled them by the degrees-to-radians factor).

use std::path::Path;

use super::DatasetError;
use super::io::LinedRows;
use super::record::{EpisodeRecord, RECORD_COLUMNS, format_number};

/// The header's fixed names, in order, as `WriteOutSample` writes them; `Observation[i]`
/// names follow, one per observation component.
pub const HEADER: [&str; 35] = [
    "Episode #",
    "Theme",
    "Dest",
    "Theme Start Loc X",
    "Theme Start Loc Y",
    "Theme Start Loc Z",
    "Theme Start Rot X",
    "Theme Start Rot Y",
    "Theme Start Rot Z",
    "Theme Start Theta",
    "Action[0]",
    "Action[1]",
    "Theme Mid Loc X",
    "Theme Mid Loc Y",
    "Theme Mid Loc Z",
    "Theme Mid Rot X",
    "Theme Mid Rot Y",
    "Theme Mid Rot Z",
    "Theme Mid Theta",
    "Theme End Loc X",
    "Theme End Loc Y",
    "Theme End Loc Z",
    "Theme End Rot X",
    "Theme End Rot Y",
    "Theme End Rot Z",
    "Theme End Theta",
    "Jitter X",
    "Jitter Y",
    "Jitter Z",
    "Theme Center X",
    "Theme Center Loc Y",
    "Theme Center Loc Z",
    "Theme Size X",
    "Theme Size Y",
    "Theme Size Z",
];

/// Observation components a record holds (stack height, centre of gravity x and z).
const RECORD_OBSERVATION: usize = 3;

/// Which of the two VoxSim layouts a file is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// The 2021 files of the paper: no header, 28 numbers a row.
    Original,
    /// `WriteOutSample`'s: a header, then 38 numbers plus one per observation component.
    Later {
        /// Observation components a row carries.
        observation: usize,
    },
}

/// The layout of a file whose first non-empty row is `first` (at `line`): a header that
/// starts `Episode #` and names the fixed columns and `Observation[i]`s is the later
/// layout; a row that starts with a number is the original; anything else is an error.
pub fn detect(path: &Path, line: u64, first: &csv::StringRecord) -> Result<Layout, DatasetError> {
    // A byte-order mark may lead the file (Windows tools write one).
    let field = |f: &str| f.trim().trim_start_matches('\u{feff}').to_owned();
    let starts_with_number = first
        .get(0)
        .is_some_and(|f| field(f).parse::<f64>().is_ok());
    if starts_with_number {
        return Ok(Layout::Original);
    }
    let owned: Vec<String> = first.iter().map(field).collect();
    let names: Vec<&str> = owned.iter().map(String::as_str).collect();
    let fixed = names.len() >= HEADER.len() && names[..HEADER.len()] == HEADER;
    let rest = names.get(HEADER.len()..).unwrap_or_default();
    let observations = rest
        .iter()
        .enumerate()
        .all(|(i, n)| *n == format!("Observation[{i}]"));
    if fixed && observations {
        return Ok(Layout::Later {
            observation: rest.len(),
        });
    }
    Err(DatasetError::Invalid(format!(
        "{}:{line}: neither VoxSim layout: the 2021 files have no header and 28 numbers a row; \
         BabyVW's later files start with the header `Episode #,Theme,Dest,...,Observation[0],...`",
        path.display()
    )))
}

/// The records of the rows of a later-layout file with `observation` components.
pub fn records(
    path: &Path,
    rows: &LinedRows,
    observation: usize,
) -> Result<Vec<(u64, EpisodeRecord)>, DatasetError> {
    if observation != RECORD_OBSERVATION {
        return Err(DatasetError::Invalid(format!(
            "{}: rows observe {observation} components; a record holds exactly \
             {RECORD_OBSERVATION} (stack height, centre of gravity x and z), so only files of \
             agents that observed those three import",
            path.display()
        )));
    }
    rows.iter()
        .map(|(line, fields)| Ok((*line, record(path, *line, fields)?)))
        .collect()
}

/// One later-layout row as a record.
fn record(
    path: &Path,
    line: u64,
    fields: &csv::StringRecord,
) -> Result<EpisodeRecord, DatasetError> {
    let width = HEADER.len() + RECORD_OBSERVATION + 3;
    if fields.len() != width {
        return Err(DatasetError::ColumnCount {
            path: path.to_owned(),
            line,
            expected: width,
            found: fields.len(),
        });
    }
    super::io::record_from(path, line, fields, &RECORD_FROM_LATER)
}

/// For each record column, the later-layout column it comes from.
const RECORD_FROM_LATER: [usize; RECORD_COLUMNS] = [
    0, 1, 2, // episode, theme, destination
    6, 7, 8, 9, // start rotation and tilt
    10, 11, // action
    22, 23, 24, 25, // end rotation and tilt
    26, 27, 28, // jitter
    29, 30, 31, // bounds' centre
    32, 33, 34, // bounds' size
    35, 36, 37, // observation
    38, 39, 40, // reward, episode total, mean
];

/// Records as a later-layout file: the header, then a row each. The theme is put down as
/// it was picked up, so the mid rotation and tilt are the start's; the end location is the
/// centre (scaled as BabyVW scaled it); the start and mid locations, which records do not
/// hold, are `NaN`.
pub fn to_csv(records: &[EpisodeRecord]) -> String {
    let mut header: Vec<String> = HEADER.iter().map(|h| (*h).to_owned()).collect();
    header.extend((0..RECORD_OBSERVATION).map(|i| format!("Observation[{i}]")));
    let mut out = header.join(",");
    out.push('\n');
    let nan = [f64::NAN; 3];
    for r in records {
        let end = r.centre_after.map(f64::to_radians);
        let ids = [r.episode, r.theme_type, r.dest_type].map(f64::from);
        let values: Vec<f64> = [
            &ids[..],
            &nan,
            &r.rot_before,
            &[r.tilt_before],
            &r.action,
            &nan,
            &r.rot_before,
            &[r.tilt_before],
            &end,
            &r.rot_after,
            &[r.tilt_after],
            &r.jitter,
            &r.centre_after,
            &r.bbox_size,
            &r.observation,
            &[r.reward, r.cum_reward, r.cum_mean_reward],
        ]
        .concat();
        let texts: Vec<String> = values.into_iter().map(format_number).collect();
        out.push_str(&texts.join(","));
        out.push('\n');
    }
    out
}
