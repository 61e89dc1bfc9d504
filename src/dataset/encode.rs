//! Episode encoding: pad to 10 rows, select features, flatten, standardize.

use crate::dataset::EpisodeRecord;

/// Rows of an episode after padding (the reference allows at most 10 attempts).
pub const EPISODE_ROWS: usize = 10;

/// Encoding errors.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncodeError {
    /// An episode longer than [`EPISODE_ROWS`] cannot be padded to that length.
    #[error("episode {episode} has {rows} rows, more than {EPISODE_ROWS}")]
    EpisodeTooLong { episode: u32, rows: usize },
}

/// Which record columns the classifier sees; written and read as `"all"`, `"no-voxml"` or
/// `"all+size"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "String", into = "&'static str")]
pub enum FeatureSet {
    /// The 19 features: rotation before .. jitter, observation .. cumulative mean reward.
    #[serde(rename = "all")]
    All,
    /// The same without the 3 VoxML jitter columns (16).
    #[serde(rename = "no-voxml")]
    NoVoxml,
    /// The 19 and the theme's bounding box after the attempt (22): inputs that correlate
    /// with size (the paper's future work), so a small cube can differ from a cube.
    #[serde(rename = "all+size")]
    AllSize,
}

const ALL: [usize; 19] = [
    3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 22, 23, 24, 25, 26, 27,
];
const NO_VOXML: [usize; 16] = [3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 22, 23, 24, 25, 26, 27];
const ALL_SIZE: [usize; 22] = [
    3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 19, 20, 21, 22, 23, 24, 25, 26, 27,
];

impl FeatureSet {
    /// Column indices (record order) of the selected features.
    pub fn indices(self) -> &'static [usize] {
        match self {
            FeatureSet::All => &ALL,
            FeatureSet::NoVoxml => &NO_VOXML,
            FeatureSet::AllSize => &ALL_SIZE,
        }
    }

    /// Number of features `c`.
    pub fn len(self) -> usize {
        self.indices().len()
    }

    /// Always false; a feature set is never empty.
    pub fn is_empty(self) -> bool {
        false
    }

    /// The name used on the command line and in JSON.
    pub fn name(self) -> &'static str {
        match self {
            FeatureSet::All => "all",
            FeatureSet::NoVoxml => "no-voxml",
            FeatureSet::AllSize => "all+size",
        }
    }
}

impl From<FeatureSet> for &'static str {
    fn from(f: FeatureSet) -> Self {
        f.name()
    }
}

impl TryFrom<String> for FeatureSet {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

impl std::str::FromStr for FeatureSet {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "all" => Ok(FeatureSet::All),
            "no-voxml" => Ok(FeatureSet::NoVoxml),
            "all+size" => Ok(FeatureSet::AllSize),
            _ => Err(format!(
                "unknown feature set {s:?} (all | no-voxml | all+size)"
            )),
        }
    }
}

/// Pads each episode (a run of equal episode numbers) to [`EPISODE_ROWS`] rows by repeating
/// its last row in place.
pub fn pad_episodes(records: &[EpisodeRecord]) -> Result<Vec<EpisodeRecord>, EncodeError> {
    let mut out = Vec::with_capacity(records.len() + EPISODE_ROWS);
    let mut start = 0;
    while start < records.len() {
        let ep = records[start].episode;
        let end = start
            + records[start..]
                .iter()
                .take_while(|r| r.episode == ep)
                .count();
        let rows = end - start;
        if rows > EPISODE_ROWS {
            return Err(EncodeError::EpisodeTooLong { episode: ep, rows });
        }
        out.extend_from_slice(&records[start..end]);
        let last = records[end - 1];
        out.extend(std::iter::repeat_n(last, EPISODE_ROWS - rows));
        start = end;
    }
    Ok(out)
}

/// Episodes flattened to one channel of `10 * c` values each (row-major: row, then feature).
#[derive(Debug, Clone, PartialEq)]
pub struct Encoded {
    /// Values per episode (`10 * c`).
    pub width: usize,
    /// `n * width` values.
    pub data: Vec<f32>,
    /// Episode number of each encoded episode.
    pub episodes: Vec<u32>,
}

impl Encoded {
    /// Number of episodes.
    pub fn len(&self) -> usize {
        self.episodes.len()
    }

    /// Whether there is no episode.
    pub fn is_empty(&self) -> bool {
        self.episodes.is_empty()
    }

    /// The values of episode `i`.
    pub fn row(&self, i: usize) -> &[f32] {
        &self.data[i * self.width..(i + 1) * self.width]
    }

    /// Episodes `range` as a new encoding.
    pub fn slice(&self, range: std::ops::Range<usize>) -> Encoded {
        Encoded {
            width: self.width,
            data: self.data[range.start * self.width..range.end * self.width].to_vec(),
            episodes: self.episodes[range].to_vec(),
        }
    }

    /// Concatenation of encodings of the same width.
    pub fn concat(parts: &[&Encoded]) -> Encoded {
        let width = parts.first().map_or(0, |p| p.width);
        Encoded {
            width,
            data: parts.iter().flat_map(|p| p.data.iter().copied()).collect(),
            episodes: parts
                .iter()
                .flat_map(|p| p.episodes.iter().copied())
                .collect(),
        }
    }
}

/// Pads, selects `features` and flattens each episode.
pub fn encode_episodes(
    records: &[EpisodeRecord],
    features: FeatureSet,
) -> Result<Encoded, EncodeError> {
    let padded = pad_episodes(records)?;
    let idx = features.indices();
    let width = EPISODE_ROWS * idx.len();
    let mut data = Vec::with_capacity(padded.len() * idx.len());
    let mut episodes = Vec::with_capacity(padded.len() / EPISODE_ROWS);
    for (i, r) in padded.iter().enumerate() {
        let row = r.to_row();
        data.extend(idx.iter().map(|&c| row[c] as f32));
        if i % EPISODE_ROWS == 0 {
            episodes.push(r.episode);
        }
    }
    Ok(Encoded {
        width,
        data,
        episodes,
    })
}

/// Per-position z-scoring with the training set's mean and sample std (n - 1, as torch's
/// `std`); a std of 0 becomes 1 so constant positions pass through centred.
#[derive(Debug, Clone, PartialEq)]
pub struct Standardizer {
    /// Mean per input position.
    pub mean: Vec<f32>,
    /// Standard deviation per input position (never 0).
    pub std: Vec<f32>,
}

impl Standardizer {
    /// Fits means and stds to the episodes of `x`.
    pub fn fit(x: &Encoded) -> Self {
        let (n, w) = (x.len(), x.width);
        let mut mean = vec![0.0f64; w];
        for i in 0..n {
            for (m, v) in mean.iter_mut().zip(x.row(i)) {
                *m += f64::from(*v);
            }
        }
        mean.iter_mut().for_each(|m| *m /= n.max(1) as f64);
        let mut var = vec![0.0f64; w];
        for i in 0..n {
            for ((s, v), m) in var.iter_mut().zip(x.row(i)).zip(&mean) {
                let d = f64::from(*v) - m;
                *s += d * d;
            }
        }
        let std = var
            .iter()
            .map(|s| {
                let sd = if n > 1 {
                    (s / (n - 1) as f64).sqrt()
                } else {
                    0.0
                };
                if sd == 0.0 || !sd.is_finite() {
                    1.0
                } else {
                    sd as f32
                }
            })
            .collect();
        Self {
            mean: mean.iter().map(|m| *m as f32).collect(),
            std,
        }
    }

    /// The standardized copy of `x`.
    pub fn apply(&self, x: &Encoded) -> Encoded {
        let data = x
            .data
            .chunks(x.width)
            .flat_map(|row| {
                row.iter()
                    .zip(&self.mean)
                    .zip(&self.std)
                    .map(|((v, m), s)| (v - m) / s)
            })
            .collect();
        Encoded {
            width: x.width,
            data,
            episodes: x.episodes.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(ep: u32, reward: f64) -> EpisodeRecord {
        EpisodeRecord {
            episode: ep,
            reward,
            ..Default::default()
        }
    }

    #[test]
    fn padding_repeats_last_row_in_place() {
        let recs = vec![rec(3, 1.0), rec(3, 2.0), rec(4, 7.0)];
        let p = pad_episodes(&recs).expect("pad");
        assert_eq!(p.len(), 20);
        assert_eq!(p[0].reward, 1.0);
        assert!(p[1..10].iter().all(|r| r.reward == 2.0 && r.episode == 3));
        assert!(p[10..].iter().all(|r| r.reward == 7.0 && r.episode == 4));
        let long: Vec<_> = (0..11).map(|_| rec(1, 0.0)).collect();
        assert_eq!(
            pad_episodes(&long),
            Err(EncodeError::EpisodeTooLong {
                episode: 1,
                rows: 11
            })
        );
        let e = encode_episodes(&recs, FeatureSet::NoVoxml).expect("encode");
        assert_eq!((e.len(), e.width), (2, 160));
        // reward is the 14th of the 16 features
        assert_eq!(e.row(1)[13], 7.0);
        assert_eq!(e.row(0)[16 + 13], 2.0);
    }

    #[test]
    fn standardization_uses_sample_std_and_maps_zero_std_to_one() {
        let x = Encoded {
            width: 2,
            data: vec![1.0, 5.0, 2.0, 5.0, 3.0, 5.0],
            episodes: vec![0, 1, 2],
        };
        let s = Standardizer::fit(&x);
        assert_eq!(s.mean, vec![2.0, 5.0]);
        assert_eq!(s.std, vec![1.0, 1.0]);
        let z = s.apply(&x);
        assert_eq!(z.data, vec![-1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let y = Encoded {
            width: 1,
            data: vec![0.0, 2.0],
            episodes: vec![0, 1],
        };
        let s = Standardizer::fit(&y);
        assert!((s.std[0] - std::f32::consts::SQRT_2).abs() < 1e-6);
    }
}
