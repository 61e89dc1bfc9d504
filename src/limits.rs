//! Bounds on what a user's file may hold, in one place: how large a file or a line may be,
//! and the range of every number of an object, a scene and a mesh decomposition. A value
//! outside its range is refused on load with one line naming the file and the field, so
//! that no input makes the program abort, panic, hang or wrap an integer.

use std::io::Read as _;
use std::path::{Path, PathBuf};

use crate::dataset::DatasetError;
use crate::error::ConfigError;

const MIB: u64 = 1024 * 1024;

/// Largest scene or object RON file: the shipped ones are 1 to 3 KiB.
pub const MAX_RON_BYTES: u64 = 16 * MIB;
/// Largest OBJ mesh file: the banana's is 5 KiB; 64 MiB holds a few million vertices.
pub const MAX_OBJ_BYTES: u64 = 64 * MIB;
/// Largest CSV file: the VoxSim logs of 122521 are about 200 KiB each.
pub const MAX_CSV_BYTES: u64 = 256 * MIB;
/// Largest `dataset.json` manifest: a few KiB for the datasets stackplay writes.
pub const MAX_MANIFEST_BYTES: u64 = 16 * MIB;
/// Longest line of a CSV or OBJ file: a VoxSim row is about 260 bytes.
pub const MAX_LINE_BYTES: usize = 1024 * 1024;

/// Most vertices of an OBJ mesh: the banana has 106; a tabletop object needs no more.
pub const MAX_MESH_VERTICES: usize = 200_000;
/// Most triangles of an OBJ mesh (after triangulation): the banana has 208.
pub const MAX_MESH_TRIANGLES: usize = 400_000;
/// Most points of a convex hull shape: the pyramid has 5.
pub const MAX_HULL_POINTS: f64 = 10_000.0;

/// Bytes VHACD may spend on its voxel grid: the dense grid (5 bytes a cell), its voxel
/// set (32 bytes a voxel) and the copies its splits make, taken as 72 bytes a cell.
pub const MAX_VOXEL_BYTES: u64 = 512 * MIB;
/// Bytes a cell of the voxel grid is estimated to cost (see [`MAX_VOXEL_BYTES`]).
pub const VOXEL_CELL_BYTES: u64 = 72;

/// Most physics updates one attempt may take (`settle.limit_s / physics.dt`): an hour of
/// the paper's 0.02 s steps is 180 000.
pub const MAX_SETTLE_UPDATES: f64 = 1_000_000.0;

/// The most worker threads or processes a command starts (`--threads`, `--jobs`): far more
/// than any machine's cores, few enough that starting them cannot exhaust the system.
pub const MAX_THREADS: u64 = 1024;
/// The most episodes a command runs (`--episodes`): hours of simulation on one core.
pub const MAX_EPISODES: u64 = 10_000_000;
/// The most attempts per object (`eval --steps`): their records must fit in memory.
pub const MAX_ATTEMPTS: u64 = 10_000_000;
/// The most training timesteps (`train --steps`): the replay buffer and curve grow with it.
pub const MAX_TRAIN_STEPS: u64 = 100_000_000;
/// The most classifier repetitions and epochs (`--reps`, `--epochs`; 0 is refused by the
/// experiment's own check, which names both).
pub const MAX_REPS_EPOCHS: u64 = 1_000_000;

/// A closed range a number must lie in, and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bound {
    /// The smallest value allowed.
    pub lo: f64,
    /// The largest value allowed.
    pub hi: f64,
    /// Why the range is what it is, for the message.
    pub why: &'static str,
}

const fn bound(lo: f64, hi: f64, why: &'static str) -> Bound {
    Bound { lo, hi, why }
}

/// An object's size along any axis (a side, diameter, height, length, extent), metres.
pub const SIZE_M: Bound = bound(
    0.001,
    10.0,
    "metres: a tabletop object, from a 1 mm bead to a 10 m beam; the shipped ones are 0.05 to 0.16 m",
);
/// A coordinate of a convex hull's point, metres from the object's origin.
pub const COORD_M: Bound = bound(-10.0, 10.0, "metres from the object's origin");
/// A mesh's scale factor (the scaled mesh must then have a size in [`SIZE_M`]).
pub const MESH_SCALE: Bound = bound(1e-6, 1e6, "a factor on the OBJ file's units");
/// Density, kg/m^3.
pub const DENSITY: Bound = bound(
    0.01,
    100_000.0,
    "kg/m^3: the shipped objects use 1 to 10 (VoxSim's 0.001 kg objects), osmium is 22 600",
);
/// An object's mass (density times volume), kg.
pub const MASS_KG: Bound = bound(
    1e-6,
    10_000.0,
    "kg: lighter than a milligram the release jitter flings it, heavier than 10 t the solver cannot stack it",
);
/// Friction coefficient (of an object or the ground).
pub const FRICTION: Bound = bound(
    0.0,
    10.0,
    "a coefficient: rubber on rubber is about 2, and past 10 nothing slides anyway",
);
/// Restitution (bounciness).
pub const RESTITUTION: Bound = bound(0.0, 1.0, "0 absorbs a bounce, 1 keeps all its energy");
/// A colour component (linear RGB).
pub const COLOUR: Bound = bound(0.0, 1.0, "linear RGB");
/// VHACD's voxels along the mesh's longest side.
pub const VHACD_RESOLUTION: Bound = bound(
    8.0,
    256.0,
    "voxels: parry's default is 64, 256 its \"very high quality\"; memory grows as the cube",
);
/// VHACD's concavity a part may keep, a fraction of the mesh's size.
pub const VHACD_CONCAVITY: Bound = bound(
    0.0001,
    1.0,
    "a fraction of the mesh's size: parry's valid range is [0, 1], its default 0.01",
);
/// The parts VHACD splits toward.
pub const VHACD_MAX_PARTS: Bound = bound(
    1.0,
    64.0,
    "parts: parry calls 32 to 64 \"complex objects\"; each part is a collider the solver checks",
);

/// Gravity along world Y, m/s^2 (down is negative).
pub const GRAVITY: Bound = bound(
    -100.0,
    -0.1,
    "m/s^2, down: from far less than the Moon's -1.6 to 10 g",
);
/// The physics step, seconds.
pub const DT_S: Bound = bound(0.0001, 0.1, "seconds: the paper's step is 0.02");
/// Rapier's solver iterations per step.
pub const SOLVER_ITERATIONS: Bound = bound(1.0, 100.0, "iterations: rapier's default is 4");
/// Rapier's length unit, metres.
pub const LENGTH_UNIT_M: Bound = bound(0.001, 10.0, "metres: the typical object size, 0.1 here");
/// Linear and angular damping.
pub const DAMPING: Bound = bound(0.0, 100.0, "per second: the paper's angular damping is 1.7");
/// The gap left below a placed theme, metres.
pub const PLACE_GAP_M: Bound = bound(0.0, 1.0, "metres: the paper's is 0.0005");
/// A settle duration (limit, quiet, ground), simulated seconds.
pub const SETTLE_S: Bound = bound(
    0.001,
    3600.0,
    "simulated seconds: the paper's attempt settles within 3",
);
/// A speed threshold (m/s or rad/s) below which the theme is still.
pub const SPEED_THRESHOLD: Bound = bound(1e-6, 100.0, "m/s or rad/s: the paper's are 0.02 and 0.3");
/// The action space's upper bound n.
pub const ACTION_N: Bound = bound(1.0, 1e6, "action units: the paper's is 1000");
/// Destination widths per action unit.
pub const WIDTH_PER_UNIT: Bound = bound(1e-6, 1.0, "widths per action unit: the paper's is 0.01");
/// Attempts per episode.
pub const ATTEMPTS: Bound = bound(1.0, 1000.0, "attempts: the paper's episode has 10");
/// The release jitter's impulse, N s.
pub const JITTER_NS: Bound = bound(0.0, 1.0, "N s: the paper's is 0.00025");
/// The jitter's reference footprint, m^2.
pub const FOOTPRINT_M2: Bound = bound(1e-6, 100.0, "m^2: the paper's cube's is 0.01");
/// A component of the jitter's fixed direction.
pub const DIRECTION: Bound = bound(-1000.0, 1000.0, "a direction's component");
/// Observation noise (sd), in observation units (stack heights, destination widths).
pub const OBSERVATION_SD: Bound = bound(0.0, 10.0, "observation units: VoxSim's is 0.1");
/// VoxSim's drag after a misfire, destination widths.
pub const DRAG_WIDTHS: Bound = bound(
    0.0,
    10.0,
    "destination widths: the reference's is 0.2 to 0.55",
);
/// A probability.
pub const PROBABILITY: Bound = bound(0.0, 1.0, "a probability");
/// A preset's training timesteps (attempts).
pub const TRAIN_STEPS: Bound = bound(
    1.0,
    100_000_000.0,
    "attempts: the presets train 2000; 1e8 is weeks of simulation",
);
/// A reward multiplier or bonus.
pub const REWARD: Bound = bound(-1e6, 1e6, "reward units: the paper's largest is 1000");

/// A file too large to read, a line too long, or a number out of its range.
#[derive(Debug, thiserror::Error)]
pub enum LimitError {
    /// A number outside its range (or not finite).
    #[error("{}: {field} = {value} is out of range {range} ({why})", file.display())]
    OutOfRange {
        file: PathBuf,
        field: String,
        value: String,
        /// `[lo, hi]`, as the message shows it.
        range: String,
        why: &'static str,
    },
    /// A file larger than its bound.
    #[error("{}: the file is larger than {} MiB, the most a {what} may be", file.display(), max / MIB)]
    TooLarge {
        file: PathBuf,
        max: u64,
        what: &'static str,
    },
    /// A line longer than [`MAX_LINE_BYTES`].
    #[error("{}: line {line} is longer than {max} bytes, the most a line may be", file.display())]
    LineTooLong {
        file: PathBuf,
        line: u64,
        max: usize,
    },
    /// Something that is not a regular file (a folder, a pipe, a device).
    #[error("{}: not a regular file", file.display())]
    NotAFile { file: PathBuf },
    /// A file that is not UTF-8 text.
    #[error("{}: the file is not UTF-8 text", file.display())]
    NotUtf8 { file: PathBuf },
    /// The system could not read the file.
    #[error("{}: cannot read: {source}", file.display())]
    Io {
        file: PathBuf,
        source: std::io::Error,
    },
}

impl LimitError {
    /// The file the error is about.
    pub fn file(&self) -> &Path {
        match self {
            Self::OutOfRange { file, .. }
            | Self::TooLarge { file, .. }
            | Self::LineTooLong { file, .. }
            | Self::NotAFile { file }
            | Self::NotUtf8 { file }
            | Self::Io { file, .. } => file,
        }
    }
}

/// A number for a message: plain where that is short, else in exponent form.
pub fn fmt_num(v: f64) -> String {
    let a = v.abs();
    if v.is_finite() && a != 0.0 && !(1e-4..1e7).contains(&a) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// A number a file holds: its value for the comparison, its text for the message.
pub trait Number: Copy {
    /// The value, for comparing with a range.
    fn to_f64(self) -> f64;
    /// The value as written in messages (an `f32` as the file gave it).
    fn text(self) -> String;
}

impl Number for f32 {
    fn to_f64(self) -> f64 {
        f64::from(self)
    }
    fn text(self) -> String {
        let a = self.abs();
        if self.is_finite() && a != 0.0 && !(1e-4..1e7).contains(&a) {
            format!("{self:e}")
        } else {
            format!("{self}")
        }
    }
}

impl Number for f64 {
    fn to_f64(self) -> f64 {
        self
    }
    fn text(self) -> String {
        fmt_num(self)
    }
}

macro_rules! whole_number {
    ($($t:ty),*) => {$(
        impl Number for $t {
            fn to_f64(self) -> f64 {
                self as f64
            }
            fn text(self) -> String {
                self.to_string()
            }
        }
    )*};
}
whole_number!(u32, u64, usize);

/// Checks that `value` is finite and in `[lo, hi]`; the error names `file` and `field`.
pub fn check_range<N: Number>(
    file: &Path,
    field: &str,
    value: N,
    lo: f64,
    hi: f64,
    why: &'static str,
) -> Result<(), LimitError> {
    let v = value.to_f64();
    if v.is_finite() && lo <= v && v <= hi {
        return Ok(());
    }
    Err(LimitError::OutOfRange {
        file: file.to_path_buf(),
        field: field.to_owned(),
        value: value.text(),
        range: format!("[{}, {}]", fmt_num(lo), fmt_num(hi)),
        why,
    })
}

impl Bound {
    /// Checks that `value` is finite and in this range (see [`check_range`]).
    pub fn check<N: Number>(&self, file: &Path, field: &str, value: N) -> Result<(), LimitError> {
        check_range(file, field, value, self.lo, self.hi, self.why)
    }
}

/// Reads and parses the RON file at `path` (at most [`MAX_RON_BYTES`]), naming the file
/// (and the place) on failure.
pub(crate) fn read_ron<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ConfigError> {
    let text = read_to_string_bounded(path, MAX_RON_BYTES, "RON file")?;
    ron::from_str(&text).map_err(|e| ConfigError::parse(path, &e))
}

/// The bytes of the regular file `path`, refused when larger than `max_bytes` (`what`
/// names the kind of file in the message). Never reads more than `max_bytes + 1` bytes.
pub fn read_bounded(
    path: &Path,
    max_bytes: u64,
    what: &'static str,
) -> Result<Vec<u8>, LimitError> {
    let io = |source| LimitError::Io {
        file: path.to_path_buf(),
        source,
    };
    // stat first: opening a pipe would wait for a writer.
    let meta = std::fs::metadata(path).map_err(io)?;
    if !meta.is_file() {
        return Err(LimitError::NotAFile {
            file: path.to_path_buf(),
        });
    }
    let too_large = || LimitError::TooLarge {
        file: path.to_path_buf(),
        max: max_bytes,
        what,
    };
    if meta.len() > max_bytes {
        return Err(too_large());
    }
    let mut bytes = Vec::new();
    let file = std::fs::File::open(path).map_err(io)?;
    file.take(max_bytes.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(io)?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_large());
    }
    Ok(bytes)
}

/// As [`read_bounded`], as UTF-8 text.
pub fn read_to_string_bounded(
    path: &Path,
    max_bytes: u64,
    what: &'static str,
) -> Result<String, LimitError> {
    let bytes = read_bounded(path, max_bytes, what)?;
    String::from_utf8(bytes).map_err(|_| LimitError::NotUtf8 {
        file: path.to_path_buf(),
    })
}

/// Checks that no line of `bytes` (the contents of `path`) is longer than `max` bytes.
pub fn check_lines(path: &Path, bytes: &[u8], max: usize) -> Result<(), LimitError> {
    for (i, line) in bytes.split(|&b| b == b'\n').enumerate() {
        if line.len() > max {
            return Err(LimitError::LineTooLong {
                file: path.to_path_buf(),
                line: i as u64 + 1,
                max,
            });
        }
    }
    Ok(())
}

/// `bytes` without a leading UTF-8 byte-order mark (Windows tools write one).
pub fn strip_bom(bytes: &[u8]) -> &[u8] {
    bytes.strip_prefix(b"\xef\xbb\xbf").unwrap_or(bytes)
}

/// Physics updates an attempt may take: `limit_s / dt` rounded up, plus 10, saturating
/// instead of wrapping (a scene's values are bounded on load; this never overflows anyway).
pub fn update_budget(limit_s: f32, dt: f32) -> u32 {
    // In f32, as the budget always was (the same count for the shipped scenes).
    let n = (limit_s / dt).ceil();
    // A float-to-int `as` saturates (NaN gives 0); the sum must not wrap.
    (n as u32).saturating_add(10)
}

/// Cells of the voxel grid VHACD builds for a mesh of extents `size` at `resolution`
/// voxels along its longest side, as parry's `VoxelizedVolume::voxelize` sizes it: the
/// longest side (the first of equal ones) gets `resolution`, each other side
/// `2 + resolution * side / longest`. Counted in `u64`, saturating.
pub fn voxel_cells(size: [f32; 3], resolution: u32) -> u64 {
    let [x, y, z] = size;
    let longest = if x >= y && x >= z {
        0
    } else if y >= x && y >= z {
        1
    } else {
        2
    };
    let d = size[longest];
    if !(d.is_finite() && d > 0.0) {
        return 0;
    }
    (0..3)
        .map(|i| {
            if i == longest {
                u64::from(resolution)
            } else {
                2 + (resolution as f32 * size[i] / d) as u64
            }
        })
        .fold(1_u64, u64::saturating_mul)
}

impl From<LimitError> for ConfigError {
    fn from(e: LimitError) -> Self {
        match e {
            LimitError::OutOfRange {
                file,
                field,
                value,
                range,
                why,
            } => ConfigError::Invalid {
                path: file,
                field,
                problem: format!("{value} is out of range {range} ({why})"),
            },
            LimitError::Io { file, source } => ConfigError::Io { path: file, source },
            other => ConfigError::Invalid {
                path: other.file().to_path_buf(),
                field: "file".to_owned(),
                problem: detail_of(&other),
            },
        }
    }
}

impl From<LimitError> for DatasetError {
    fn from(e: LimitError) -> Self {
        match e {
            LimitError::Io { file, source } => DatasetError::Io { path: file, source },
            other => DatasetError::Manifest {
                path: other.file().to_path_buf(),
                detail: detail_of(&other),
            },
        }
    }
}

/// The message of `e` less its leading `FILE: ` (a caller's error names the file itself).
fn detail_of(e: &LimitError) -> String {
    let text = e.to_string();
    let file = format!("{}: ", e.file().display());
    text.strip_prefix(&file).map_or(text.clone(), str::to_owned)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_value_out_of_range_is_one_line_naming_file_and_field() {
        let e = SIZE_M
            .check(Path::new("cube.ron"), "shape.size.x", 1e13_f32)
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "cube.ron: shape.size.x = 1e13 is out of range [0.001, 10] ({})",
                SIZE_M.why
            )
        );
        assert!(SIZE_M.check(Path::new("c"), "f", f64::NAN).is_err());
        assert!(SIZE_M.check(Path::new("c"), "f", 0.1_f32).is_ok());
        let e = SIZE_M.check(Path::new("c"), "f", -0.1_f32).unwrap_err();
        assert!(e.to_string().contains("f = -0.1 is"), "{e}");
        assert!(ATTEMPTS.check(Path::new("c"), "n", 0_u32).is_err());
    }

    #[test]
    fn the_update_budget_saturates_instead_of_wrapping() {
        assert_eq!(update_budget(3.0, 0.02), 160);
        assert_eq!(update_budget(1e9, 0.02), u32::MAX);
        assert_eq!(update_budget(f32::INFINITY, 0.0), u32::MAX);
    }

    #[test]
    fn voxel_cells_follow_parrys_grid() {
        assert_eq!(voxel_cells([1.0, 1.0, 1.0], 64), 64 * 66 * 66);
        assert_eq!(voxel_cells([1.0, 0.5, 0.25], 64), 64 * 34 * 18);
        assert!(voxel_cells([1.0; 3], u32::MAX) > u64::from(u32::MAX));
    }

    #[test]
    fn reading_stops_at_the_bound_and_long_lines_are_named() {
        let dir = tempfile::tempdir().expect("dir");
        let p = dir.path().join("big.csv");
        std::fs::write(&p, vec![b'1'; 100]).expect("write");
        let e = read_bounded(&p, 99, "CSV file").unwrap_err();
        assert!(matches!(e, LimitError::TooLarge { .. }), "{e}");
        assert_eq!(read_bounded(&p, 100, "CSV file").expect("fits").len(), 100);
        let e = check_lines(&p, b"1,2\n12345\n", 4).unwrap_err();
        assert!(e.to_string().contains("big.csv: line 2 "), "{e}");
        let e = read_bounded(dir.path(), 100, "CSV file").unwrap_err();
        assert!(matches!(e, LimitError::NotAFile { .. }), "{e}");
        assert_eq!(strip_bom(b"\xef\xbb\xbf1,2"), b"1,2");
    }
}
