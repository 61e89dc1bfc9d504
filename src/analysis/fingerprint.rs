//! A behavioural fingerprint of a dataset: per object, how episodes go (length, first-attempt
//! outcomes, success, reward) and the distribution of each classifier feature; and, against a
//! reference dataset (VoxSim's logs), a distance per object from two-sample
//! Kolmogorov-Smirnov statistics.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::dataset::encode::FeatureSet;
use crate::dataset::record::{COLUMN_NAMES, EpisodeRecord};
use crate::dataset::{Dataset, DatasetObject};

/// Shares of first attempts by outcome.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Shares {
    pub stacked: f64,
    pub fell: f64,
    pub missed: f64,
}

/// Mean and population standard deviation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanSd {
    pub mean: f64,
    pub sd: f64,
}

/// How one object behaves.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ObjectFingerprint {
    pub episodes_per_1000: f64,
    pub first_attempt: Shares,
    pub episode_success: f64,
    pub mean_attempts: f64,
    pub mean_episode_reward: f64,
    /// The 19 classifier features, by column name.
    pub features: BTreeMap<String, MeanSd>,
}

/// Distance of one object's features to the reference's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Distance {
    /// The largest KS statistic over the features.
    pub ks_max: f64,
    /// Their mean.
    pub ks_mean: f64,
}

/// A dataset's fingerprint, with the reference's beside it when given.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fingerprint {
    pub objects: BTreeMap<String, ObjectFingerprint>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reference: Option<BTreeMap<String, ObjectFingerprint>>,
    /// Per object of the dataset: its reference object and the distance.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub distance: Option<BTreeMap<String, Distance>>,
    /// Which reference object each object was matched with (by name, else by kind).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub matched: Option<BTreeMap<String, String>>,
}

/// Errors of fingerprinting.
#[derive(Debug, thiserror::Error)]
pub enum FingerprintError {
    #[error("{dataset}: no object {name:?} (objects: {available})")]
    UnknownObject {
        dataset: String,
        name: String,
        available: String,
    },
    #[error("{object}: no attempts to fingerprint")]
    Empty { object: String },
    #[error(
        "the reference {reference} shares no object with {dataset}, by name or by kind (dataset: {ours}; reference: {theirs})"
    )]
    NothingShared {
        dataset: String,
        reference: String,
        ours: String,
        theirs: String,
    },
}

fn outcome_of(r: &EpisodeRecord) -> usize {
    // Rewards: -1 missed, 9 fell, 100..1000 stacked.
    if r.reward < 0.0 {
        2
    } else if r.reward < 50.0 {
        1
    } else {
        0
    }
}

/// Episodes as runs of rows with one episode number.
fn episodes(records: &[EpisodeRecord]) -> Vec<&[EpisodeRecord]> {
    records
        .chunk_by(|a, b| a.episode == b.episode)
        .collect::<Vec<_>>()
}

fn mean_sd(xs: &[f64]) -> MeanSd {
    MeanSd {
        mean: crate::analysis::stats::mean(xs),
        sd: crate::analysis::stats::std_population(xs),
    }
}

fn feature_columns(records: &[EpisodeRecord]) -> Vec<(String, Vec<f64>)> {
    FeatureSet::All
        .indices()
        .iter()
        .map(|&c| {
            let values = records.iter().map(|r| r.to_row()[c]).collect();
            (COLUMN_NAMES[c].to_owned(), values)
        })
        .collect()
}

/// The fingerprint of one object's records.
pub fn object_fingerprint(o: &DatasetObject) -> Result<ObjectFingerprint, FingerprintError> {
    let rows = &o.records;
    if rows.is_empty() {
        return Err(FingerprintError::Empty {
            object: o.name.clone(),
        });
    }
    let eps = episodes(rows);
    let n = eps.len() as f64;
    let mut first = [0.0; 3];
    for e in &eps {
        first[outcome_of(&e[0])] += 1.0 / n;
    }
    let last = |e: &&[EpisodeRecord]| e[e.len() - 1];
    let success = eps.iter().filter(|e| outcome_of(&last(e)) == 0).count() as f64 / n;
    let rewards: Vec<f64> = eps.iter().map(|e| last(e).cum_reward).collect();
    Ok(ObjectFingerprint {
        episodes_per_1000: 1000.0 * n / rows.len() as f64,
        first_attempt: Shares {
            stacked: first[0],
            fell: first[1],
            missed: first[2],
        },
        episode_success: success,
        mean_attempts: rows.len() as f64 / n,
        mean_episode_reward: crate::analysis::stats::mean(&rewards),
        features: feature_columns(rows)
            .into_iter()
            .map(|(name, v)| (name, mean_sd(&v)))
            .collect(),
    })
}

/// The two-sample Kolmogorov-Smirnov statistic: the largest gap between the empirical
/// distribution functions of `a` and `b` (0 when either is empty).
pub fn ks_statistic(a: &[f64], b: &[f64]) -> f64 {
    if a.is_empty() || b.is_empty() {
        return 0.0;
    }
    let sorted = |x: &[f64]| {
        let mut v = x.to_vec();
        v.sort_by(f64::total_cmp);
        v
    };
    let (a, b) = (sorted(a), sorted(b));
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (mut i, mut j, mut d) = (0usize, 0usize, 0.0f64);
    while i < a.len() && j < b.len() {
        let x = a[i].min(b[j]);
        while i < a.len() && a[i] <= x {
            i += 1;
        }
        while j < b.len() && b[j] <= x {
            j += 1;
        }
        d = d.max((i as f64 / na - j as f64 / nb).abs());
    }
    d
}

/// The distance of `ours` to `theirs` over the 19 features.
pub fn distance(ours: &DatasetObject, theirs: &DatasetObject) -> Distance {
    let a = feature_columns(&ours.records);
    let b = feature_columns(&theirs.records);
    let ks: Vec<f64> = a
        .iter()
        .zip(&b)
        .map(|((_, x), (_, y))| ks_statistic(x, y))
        .collect();
    Distance {
        ks_max: ks.iter().copied().fold(0.0, f64::max),
        ks_mean: crate::analysis::stats::mean(&ks),
    }
}

fn kind(o: &DatasetObject) -> &str {
    o.kind.as_deref().unwrap_or(&o.name)
}

/// The reference object for `ours`: the one of the same name, else the one whose name is its
/// kind, else the only one of its kind (the importer names VoxSim's objects by class).
fn counterpart<'a>(ours: &DatasetObject, reference: &'a Dataset) -> Option<&'a DatasetObject> {
    let by = |f: &dyn Fn(&DatasetObject) -> bool| reference.objects.iter().find(|o| f(o));
    by(&|o| o.name == ours.name)
        .or_else(|| by(&|o| o.name == kind(ours) && kind(o) == kind(ours)))
        .or_else(|| {
            let same: Vec<_> = reference
                .objects
                .iter()
                .filter(|o| kind(o) == kind(ours))
                .collect();
            (same.len() == 1).then(|| same[0])
        })
}

fn names(ds: &Dataset) -> String {
    ds.objects
        .iter()
        .map(|o| o.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The fingerprint of `objects` of `ds` (all when empty), compared with `reference` when
/// given; the labels (their paths) name them in errors.
pub fn fingerprint(
    (ds, label): (&Dataset, &str),
    objects: &[String],
    reference: Option<(&Dataset, &str)>,
) -> Result<Fingerprint, FingerprintError> {
    let chosen: Vec<&DatasetObject> = if objects.is_empty() {
        ds.objects.iter().collect()
    } else {
        objects
            .iter()
            .map(|n| {
                ds.objects.iter().find(|o| &o.name == n).ok_or_else(|| {
                    FingerprintError::UnknownObject {
                        dataset: label.to_owned(),
                        name: n.clone(),
                        available: names(ds),
                    }
                })
            })
            .collect::<Result<_, _>>()?
    };
    let mut fp = Fingerprint {
        objects: BTreeMap::new(),
        reference: None,
        distance: None,
        matched: None,
    };
    for o in &chosen {
        fp.objects.insert(o.name.clone(), object_fingerprint(o)?);
    }
    let Some((reference, reference_label)) = reference else {
        return Ok(fp);
    };
    let pairs: Vec<(&DatasetObject, &DatasetObject)> = chosen
        .iter()
        .filter_map(|o| counterpart(o, reference).map(|r| (*o, r)))
        .collect();
    if pairs.is_empty() {
        return Err(FingerprintError::NothingShared {
            dataset: label.to_owned(),
            reference: reference_label.to_owned(),
            ours: names(ds),
            theirs: names(reference),
        });
    }
    let (mut refs, mut dist, mut matched) = (BTreeMap::new(), BTreeMap::new(), BTreeMap::new());
    for (o, r) in pairs {
        refs.insert(r.name.clone(), object_fingerprint(r)?);
        dist.insert(o.name.clone(), distance(o, r));
        matched.insert(o.name.clone(), r.name.clone());
    }
    fp.reference = Some(refs);
    fp.distance = Some(dist);
    fp.matched = Some(matched);
    Ok(fp)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ks_is_the_largest_gap_between_the_empirical_distributions() {
        // a: 1 2 3 4, b: 3 4 5 6 7 8. At x = 2, F_a = 0.5 and F_b = 0; at x = 4, F_a = 1 and
        // F_b = 1/3: the gap 2/3 is the largest (the statistic scipy.stats.ks_2samp gives).
        let d = ks_statistic(&[4.0, 1.0, 3.0, 2.0], &[3.0, 4.0, 5.0, 6.0, 7.0, 8.0]);
        assert!((d - 2.0 / 3.0).abs() < 1e-12, "{d}");
        assert_eq!(ks_statistic(&[1.0, 2.0], &[1.0, 2.0]), 0.0);
        assert_eq!(ks_statistic(&[0.0, 0.0], &[1.0, 1.0]), 1.0);
        // Ties across the samples: a = (1, 1, 2), b = (1, 2, 2): F_a(1) = 2/3, F_b(1) = 1/3.
        let t = ks_statistic(&[1.0, 1.0, 2.0], &[1.0, 2.0, 2.0]);
        assert!((t - 1.0 / 3.0).abs() < 1e-12, "{t}");
    }
}
