//! Decision rules and calibrated thresholds, beyond the paper (its "different statistical
//! and geometric techniques for assessing similarity" and "calibrating the best
//! dissimilarity threshold for the data at hand").
//!
//! A verdict compares one statistic of a candidate batch with a threshold T: the paper's
//! dissimilarity D, or the batch's mean of one OOD score. T is fixed (the paper's 25), or
//! calibrated per repetition from the known classes alone: pseudo-batches drawn from each
//! known class are judged as if they were candidates, and T is the smallest value that at
//! most ALPHA of them exceed. No candidate's episodes enter a calibration.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::detect::{NoveltyParams, judge_with_floor};
use super::ood::SCORE_NAMES;

/// The paper's threshold T on D.
pub const DEFAULT_THRESHOLD: f64 = 25.0;

/// The share of known batches a calibrated threshold may call novel, unless told.
pub const DEFAULT_ALPHA: f64 = 0.05;

/// Pseudo-batches drawn from each known class for a calibration.
pub const CALIBRATION_DRAWS: usize = 50;

/// Which statistic decides a verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", try_from = "String")]
pub enum DecisionRule {
    /// The paper's D against the most similar known class (an infinite outlier ratio
    /// decides on its own, as in the paper).
    Paper,
    /// The batch's mean Mahalanobis distance to the nearest known class mean.
    Mahalanobis,
    /// The batch's mean distance to the k-th nearest training embedding.
    Knn,
    /// The batch's mean energy of the logits.
    Energy,
    /// The batch's mean of minus the maximum softmax probability.
    Msp,
}

impl DecisionRule {
    /// Every rule, in report order.
    pub const ALL: [Self; 5] = [
        Self::Paper,
        Self::Mahalanobis,
        Self::Knn,
        Self::Energy,
        Self::Msp,
    ];

    /// The name used on the command line, in files and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Mahalanobis => "mahalanobis",
            Self::Knn => "knn",
            Self::Energy => "energy",
            Self::Msp => "msp",
        }
    }

    /// The index of its OOD score in [`SCORE_NAMES`] (`None` for the paper's D).
    pub fn score_index(self) -> Option<usize> {
        SCORE_NAMES.iter().position(|n| *n == self.name())
    }

    /// How a calibration of this rule draws its known batches, in words (for results).
    pub fn calibration_method(self) -> &'static str {
        match self {
            Self::Paper => {
                "D of a random half of each known class's batch against the other half, 50 draws per class"
            }
            _ => {
                "mean score of a known class's dev-test episodes drawn with replacement (as many as it has), 50 draws per class"
            }
        }
    }
}

impl std::fmt::Display for DecisionRule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for DecisionRule {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| format!("unknown rule {s:?} (paper | mahalanobis | knn | energy | msp)"))
    }
}

impl TryFrom<String> for DecisionRule {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

/// How T is set: a number, or `auto` / `auto:ALPHA` (calibrated on the known classes).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(try_from = "ThresholdText")]
pub enum ThresholdChoice {
    /// This T in every repetition.
    Fixed(f64),
    /// T calibrated in each repetition so that at most `alpha` of the known classes'
    /// pseudo-batches are judged novel.
    Auto { alpha: f64 },
}

impl ThresholdChoice {
    /// What a rule gets when no threshold is named: the paper's 25 for its D, a
    /// calibration for the OOD scores (whose scales no fixed number fits).
    pub fn default_for(rule: DecisionRule) -> Self {
        match rule {
            DecisionRule::Paper => Self::Fixed(DEFAULT_THRESHOLD),
            _ => Self::Auto {
                alpha: DEFAULT_ALPHA,
            },
        }
    }
}

impl std::fmt::Display for ThresholdChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Fixed(t) => write!(f, "{t}"),
            Self::Auto { alpha } => write!(f, "auto:{alpha}"),
        }
    }
}

impl std::str::FromStr for ThresholdChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("threshold {s:?}: expected a number >= 0, auto or auto:ALPHA");
        if s == "auto" {
            return Ok(Self::Auto {
                alpha: DEFAULT_ALPHA,
            });
        }
        // Numbers out of range are refused by the experiment's check, with the others.
        if let Some(a) = s.strip_prefix("auto:") {
            let alpha: f64 = a.parse().map_err(|_| bad())?;
            return Ok(Self::Auto { alpha });
        }
        s.parse::<f64>().map(Self::Fixed).map_err(|_| bad())
    }
}

/// A threshold as a window script writes it: `25.0` or `"auto:0.05"`.
#[derive(Deserialize)]
#[serde(untagged)]
enum ThresholdText {
    Number(f64),
    Text(String),
}

impl TryFrom<ThresholdText> for ThresholdChoice {
    type Error = String;
    fn try_from(t: ThresholdText) -> Result<Self, String> {
        match t {
            ThresholdText::Number(v) => v.to_string().parse(),
            ThresholdText::Text(s) => s.parse(),
        }
    }
}

/// The smallest of `values` that at most `alpha` of them exceed (NaN counts as infinite:
/// novel whatever T). Where more than that share is infinite no T reaches the target, and
/// T is the largest finite value, the smallest T that calls no other value novel
/// (infinite if none is finite, or `values` is empty).
pub fn quantile_threshold(values: &[f64], alpha: f64) -> f64 {
    let mut v: Vec<f64> = values
        .iter()
        .map(|x| if x.is_nan() { f64::INFINITY } else { *x })
        .collect();
    v.sort_by(f64::total_cmp);
    let allowed = ((alpha * v.len() as f64).floor() as usize).min(v.len().saturating_sub(1));
    match v.get(v.len().saturating_sub(1 + allowed)) {
        Some(t) if t.is_finite() => *t,
        _ => v
            .iter()
            .rev()
            .find(|x| x.is_finite())
            .copied()
            .unwrap_or(f64::INFINITY),
    }
}

/// The calibration stream of repetition seed `rep_seed` for `rule`: its own, so that one
/// rule's draws never depend on which others run.
pub fn calibration_rng(rep_seed: u64, rule: DecisionRule) -> ChaCha8Rng {
    let k = DecisionRule::ALL
        .iter()
        .position(|r| *r == rule)
        .unwrap_or(0) as u64;
    ChaCha8Rng::seed_from_u64(crate::seeds::episode_seed(rep_seed ^ 0xCA11_B4A7, k))
}

/// The rows of `rows` (`dim` wide) at `idx`, concatenated.
fn gather(rows: &[f32], dim: usize, idx: &[usize]) -> Vec<f32> {
    idx.iter()
        .flat_map(|&i| &rows[i * dim..(i + 1) * dim])
        .copied()
        .collect()
}

/// D of [`CALIBRATION_DRAWS`] random halves of each known class's batch (`classes`, each
/// row-major and `dim` wide) judged against the other half. Where the outlier ratio is
/// infinite the verdict does not depend on T: infinite where it is novel, minus infinity
/// where it is not. Classes of fewer than 4 episodes give none.
pub fn d_calibration_values(
    classes: &[&[f32]],
    dim: usize,
    params: &NoveltyParams,
    floor: &[f64],
    rng: &mut ChaCha8Rng,
) -> Vec<f64> {
    let mut values = Vec::new();
    for rows in classes {
        let n = rows.len() / dim.max(1);
        if n < 4 {
            continue;
        }
        let mut idx: Vec<usize> = (0..n).collect();
        for _ in 0..CALIBRATION_DRAWS {
            idx.shuffle(rng);
            let (half, rest) = idx.split_at(n / 2);
            let j = judge_with_floor(
                &gather(rows, dim, rest),
                &gather(rows, dim, half),
                dim,
                params,
                Some(floor),
            );
            values.push(match (j.outlier_ratio.is_infinite(), j.novel) {
                (true, true) => f64::INFINITY,
                (true, false) => f64::NEG_INFINITY,
                _ => j.dissimilarity,
            });
        }
    }
    values
}

/// Means of [`CALIBRATION_DRAWS`] pseudo-batches per known class, each as many episodes
/// as the class has, drawn with replacement from its held-out episodes' scores.
pub fn score_calibration_values(per_class: &[Vec<f64>], rng: &mut ChaCha8Rng) -> Vec<f64> {
    let mut values = Vec::new();
    for scores in per_class.iter().filter(|s| !s.is_empty()) {
        for _ in 0..CALIBRATION_DRAWS {
            let sum: f64 = (0..scores.len())
                .map(|_| scores[rng.random_range(0..scores.len())])
                .sum();
            values.push(sum / scores.len() as f64);
        }
    }
    values
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_quantile_lets_at_most_alpha_of_the_values_exceed_it() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        // 5 of 100 may exceed: T = 95 (96..100 exceed it)
        assert_eq!(quantile_threshold(&v, 0.05), 95.0);
        assert_eq!(quantile_threshold(&v, 0.5), 50.0);
        // fewer values than 1/alpha: none may exceed, T is the largest
        assert_eq!(quantile_threshold(&[3.0, 1.0, 2.0], 0.05), 3.0);
        // an infinite (or NaN) value always exceeds; too many of them make T infinite
        let mut w = v.clone();
        w[0] = f64::NAN;
        assert_eq!(quantile_threshold(&w, 0.05), 96.0);
        // more infinite values than alpha allows: T is the largest finite one
        let many_inf = [f64::INFINITY, f64::INFINITY, 1.0, 2.0];
        assert_eq!(quantile_threshold(&many_inf, 0.25), 2.0);
        assert!(quantile_threshold(&[f64::INFINITY], 0.05).is_infinite());
        // minus infinity (never novel) is below every T
        assert_eq!(quantile_threshold(&[f64::NEG_INFINITY, 4.0], 0.05), 4.0);
    }

    #[test]
    fn thresholds_parse_as_numbers_or_calibrations() {
        assert_eq!("25".parse(), Ok(ThresholdChoice::Fixed(25.0)));
        assert_eq!(
            "auto".parse(),
            Ok(ThresholdChoice::Auto {
                alpha: DEFAULT_ALPHA
            })
        );
        assert_eq!("auto:0.1".parse(), Ok(ThresholdChoice::Auto { alpha: 0.1 }));
        for bad in ["auto:x", "twenty", "auto0.1"] {
            assert!(bad.parse::<ThresholdChoice>().is_err(), "{bad}");
        }
        let from_ron: ThresholdChoice = ron::from_str("\"auto:0.2\"").expect("text");
        assert_eq!(from_ron, ThresholdChoice::Auto { alpha: 0.2 });
        let number: ThresholdChoice = ron::from_str("20.0").expect("number");
        assert_eq!(number, ThresholdChoice::Fixed(20.0));
        assert_eq!(
            ThresholdChoice::default_for(DecisionRule::Knn),
            ThresholdChoice::Auto {
                alpha: DEFAULT_ALPHA
            }
        );
    }

    #[test]
    fn every_score_rule_names_an_ood_score() {
        for r in DecisionRule::ALL {
            assert_eq!(r.score_index().is_none(), r == DecisionRule::Paper, "{r}");
            assert_eq!(r.name().parse::<DecisionRule>(), Ok(r));
        }
    }

    #[test]
    fn score_pseudo_batches_are_means_of_draws_from_one_class() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let v = score_calibration_values(&[vec![1.0, 3.0], vec![10.0; 4]], &mut rng);
        assert_eq!(v.len(), 2 * CALIBRATION_DRAWS);
        // two draws from {1, 3}: means 1, 2 or 3; the second class is always 10
        assert!(
            v[..CALIBRATION_DRAWS]
                .iter()
                .all(|m| [1.0, 2.0, 3.0].contains(m))
        );
        assert!(v[CALIBRATION_DRAWS..].iter().all(|&m| m == 10.0));
    }
}
