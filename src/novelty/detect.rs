//! The embedding-based novelty test of the paper (and of its reference notebooks).
//!
//! For a candidate batch N judged against the most similar known class S: with the
//! embeddings' means mu_S, mu_N and the population std sigma_S,
//! `base = cosdist(mu_S, mu_S + sigma_S)`, `rho(v) = cosdist(mu_S, v) / base`; outliers are
//! samples with rho > 1, minus those whose z-score among the outliers is >= 3;
//! `OR = sum rho(N's outliers) / sum rho(S's outliers)` (infinite when S has none). The batch
//! is novel when OR is infinite and mu_N differs from mu_S, else when the dissimilarity D
//! exceeds the threshold T. `cosdist` is 1 - cosine similarity.

use serde::Serialize;

/// How the dissimilarity D is computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ScoreFormula {
    /// The notebooks: `D = OR x cosdist(mu_S, mu_N) / base x sum rho_S` (= sum rho_N x cos / base).
    Reference,
    /// The paper's text: `D = OR x cosdist(mu_S, mu_N) / (base x sum rho_S)`.
    Paper,
}

/// Parameters of the test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct NoveltyParams {
    /// Threshold T on D (the paper: 25; the notebook used 20 on dataset 122521).
    pub threshold: f64,
    /// Outlier threshold on rho (1 in the paper).
    pub outlier_rho: f64,
    /// z-score at or above which an outlier is pruned (3).
    pub z_prune: f64,
    /// Where all outliers share one value their z-scores are undefined: `true` drops them
    /// all (the notebooks' NaN comparison; a single outlier then counts as none), `false`
    /// keeps them (the paper's text).
    pub drop_undefined_z: bool,
    /// Formula of D.
    pub score: ScoreFormula,
    /// The robust protocol's remedy for a known class with no spread or no outliers (see
    /// [`judge_with_floor`]); off in the reference and paper protocols.
    pub robust: bool,
}

/// Why a known class was degenerate for a test (where the robust protocol applies its remedy).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Degenerate {
    /// Its embeddings have (almost) no spread: every episode alike.
    NoSpread,
    /// None of its own episodes is an outlier.
    NoOutliers,
}

impl NoveltyParams {
    /// The notebooks' test with threshold `t`.
    pub fn reference(t: f64) -> Self {
        Self {
            threshold: t,
            outlier_rho: 1.0,
            z_prune: 3.0,
            drop_undefined_z: true,
            score: ScoreFormula::Reference,
            robust: false,
        }
    }

    /// The robust protocol's test with threshold `t`: the notebooks' formula, with the
    /// remedy for degenerate known classes.
    pub fn robust(t: f64) -> Self {
        Self {
            robust: true,
            ..Self::reference(t)
        }
    }

    /// The paper text's test with threshold `t`.
    pub fn paper(t: f64) -> Self {
        Self {
            drop_undefined_z: false,
            score: ScoreFormula::Paper,
            ..Self::reference(t)
        }
    }
}

/// The outcome of one test.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Judgement {
    /// `cosdist(mu_S, mu_S + sigma_S)` (floored at 1e-12 so rho stays finite).
    pub base: f64,
    /// `cosdist(mu_S, mu_N) / base`.
    pub mean_rho: f64,
    /// Pruned outliers of S and their rho sum.
    pub known_outliers: usize,
    /// Sum of rho over S's pruned outliers.
    pub known_rho_sum: f64,
    /// Pruned outliers of N.
    pub candidate_outliers: usize,
    /// Sum of rho over N's pruned outliers.
    pub candidate_rho_sum: f64,
    /// OR (infinite when S has no outliers).
    pub outlier_ratio: f64,
    /// D (NaN where the notebooks' arithmetic gives NaN, i.e. OR infinite).
    pub dissimilarity: f64,
    /// The verdict.
    pub novel: bool,
    /// Set when the known class was degenerate (in every protocol; only the robust one
    /// applies its remedy).
    pub degenerate: Option<Degenerate>,
}

impl Judgement {
    /// The verdict at threshold `t` instead of the one judged with: D against `t`, or,
    /// where the outlier ratio is infinite, the verdict it decided whatever the threshold.
    pub fn novel_at(&self, t: f64) -> bool {
        if self.outlier_ratio.is_infinite() {
            self.novel
        } else {
            self.dissimilarity > t
        }
    }
}

/// A spread this small relative to the mean embedding counts as none.
const NO_SPREAD: f64 = 1e-6;

/// Cosine distances at or below this count as zero: the two means point the same way. It
/// sits far above the rounding of a 64-d cosine in f64 (about 1e-16) and far below any
/// difference the embeddings of two different batches show (1e-6 and up).
pub const SAME_DIRECTION: f64 = 1e-12;

/// Outlier rho values whose standard deviation is at or below this share of their mean
/// are all equal, and their z-scores undefined.
pub const EQUAL_OUTLIERS: f64 = 1e-12;

/// 1 - cosine similarity; 0 for two zero vectors, 1 when exactly one is zero.
pub fn cosine_distance(a: &[f64], b: &[f64]) -> f64 {
    let (mut dot, mut na, mut nb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        dot += x * y;
        na += x * x;
        nb += y * y;
    }
    match (na > 0.0, nb > 0.0) {
        (false, false) => 0.0,
        (true, true) => 1.0 - dot / (na.sqrt() * nb.sqrt()),
        _ => 1.0,
    }
}

fn column_mean_std(x: &[f32], dim: usize) -> (Vec<f64>, Vec<f64>) {
    let n = (x.len() / dim.max(1)).max(1) as f64;
    let mut mean = vec![0.0; dim];
    for row in x.chunks(dim) {
        for (m, v) in mean.iter_mut().zip(row) {
            *m += f64::from(*v);
        }
    }
    mean.iter_mut().for_each(|m| *m /= n);
    let mut var = vec![0.0; dim];
    for row in x.chunks(dim) {
        for ((s, v), m) in var.iter_mut().zip(row).zip(&mean) {
            let d = f64::from(*v) - m;
            *s += d * d;
        }
    }
    (mean, var.iter().map(|s| (s / n).sqrt()).collect())
}

/// rho values > `outlier_rho`, pruned by z-score.
pub fn pruned_outliers(rhos: &[f64], p: &NoveltyParams) -> Vec<f64> {
    let out: Vec<f64> = rhos
        .iter()
        .copied()
        .filter(|&r| r > p.outlier_rho)
        .collect();
    if out.is_empty() {
        return out;
    }
    let m = crate::analysis::stats::mean(&out);
    let sd = crate::analysis::stats::std_population(&out);
    if sd <= EQUAL_OUTLIERS * m.abs() || !sd.is_finite() {
        return if p.drop_undefined_z { Vec::new() } else { out };
    }
    out.into_iter()
        .filter(|r| (r - m) / sd < p.z_prune)
        .collect()
}

/// Judges candidate embeddings against known-class embeddings (both row-major, `dim` wide).
pub fn judge(known: &[f32], candidate: &[f32], dim: usize, p: &NoveltyParams) -> Judgement {
    judge_with_floor(known, candidate, dim, p, None)
}

/// Per-dimension population standard deviation of `rows`, for the robust floor.
pub fn spread(rows: &[f32], dim: usize) -> Vec<f64> {
    column_mean_std(rows, dim).1
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// As [`judge`]; with `p.robust`, a known class without spread (its sigma below 1e-6 of its
/// mean's size) takes `spread_floor` (the known classes' mean within-class spread) as its
/// sigma, and one without outliers is taken to have the smallest outlier mass it could
/// have shown (one episode at the outlier threshold) instead of none. Both are reported in
/// [`Judgement::degenerate`]. Without these, a uniform known class makes every other batch
/// novel: base collapses to its 1e-12 floor, or OR becomes infinite.
pub fn judge_with_floor(
    known: &[f32],
    candidate: &[f32],
    dim: usize,
    p: &NoveltyParams,
    spread_floor: Option<&[f64]>,
) -> Judgement {
    let (mu_s, mut sigma_s) = column_mean_std(known, dim);
    let mut degenerate = None;
    if norm(&sigma_s) <= NO_SPREAD * norm(&mu_s).max(1e-12) {
        degenerate = Some(Degenerate::NoSpread);
        if p.robust
            && let Some(floor) = spread_floor
            && norm(floor) > norm(&sigma_s)
        {
            sigma_s = floor.to_vec();
        }
    }
    let (mu_n, _) = column_mean_std(candidate, dim);
    let shifted: Vec<f64> = mu_s.iter().zip(&sigma_s).map(|(m, s)| m + s).collect();
    let base = cosine_distance(&mu_s, &shifted).max(1e-12);
    let rho = |rows: &[f32]| -> Vec<f64> {
        rows.chunks(dim)
            .map(|r| {
                let v: Vec<f64> = r.iter().map(|x| f64::from(*x)).collect();
                cosine_distance(&mu_s, &v) / base
            })
            .collect()
    };
    let s_out = pruned_outliers(&rho(known), p);
    let n_out = pruned_outliers(&rho(candidate), p);
    let mut sum_s: f64 = s_out.iter().sum();
    let sum_n: f64 = n_out.iter().sum();
    if sum_s <= 0.0 {
        degenerate = degenerate.or(Some(Degenerate::NoOutliers));
        if p.robust {
            sum_s = p.outlier_rho;
        }
    }
    let outlier_ratio = if sum_s > 0.0 {
        sum_n / sum_s
    } else {
        f64::INFINITY
    };
    let cos = cosine_distance(&mu_s, &mu_n);
    let mean_rho = cos / base;
    let dissimilarity = match p.score {
        ScoreFormula::Reference => outlier_ratio * mean_rho * sum_s,
        ScoreFormula::Paper => outlier_ratio * mean_rho / sum_s,
    };
    let novel = if outlier_ratio.is_infinite() && cos > SAME_DIRECTION {
        true
    } else {
        dissimilarity > p.threshold
    };
    Judgement {
        base,
        mean_rho,
        known_outliers: s_out.len(),
        known_rho_sum: sum_s,
        candidate_outliers: n_out.len(),
        candidate_rho_sum: sum_n,
        outlier_ratio,
        dissimilarity,
        novel,
        degenerate,
    }
}

/// Majority class of `votes` (ties go to the lowest class index, as scipy's `mode`).
pub fn majority(votes: &[u32], classes: usize) -> u32 {
    let mut counts = vec![0usize; classes.max(1)];
    for &v in votes {
        if let Some(c) = counts.get_mut(v as usize) {
            *c += 1;
        }
    }
    let mut best = 0;
    for (i, &c) in counts.iter().enumerate() {
        if c > counts[best] {
            best = i;
        }
    }
    best as u32
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Known class around (1, 0): two samples at (1, +-0.1) share one rho > 1.
    fn known() -> Vec<f32> {
        vec![1.0, 0.1, 1.0, -0.1, 1.0, 0.0, 1.0, 0.0]
    }

    #[test]
    fn rho_or_and_d_on_hand_built_embeddings() {
        let k = known();
        let sigma = (0.01f64 * 2.0 / 4.0).sqrt();
        let base = cosine_distance(&[1.0, 0.0], &[1.0, sigma]);
        let p = NoveltyParams::reference(20.0);
        let same = judge(&k, &k, 2, &p);
        assert!((same.base - base).abs() < 1e-9);
        // the two equal outliers have an undefined z: the reference drops both -> OR infinite
        assert_eq!(same.known_outliers, 0);
        assert!(same.outlier_ratio.is_infinite());
        assert_eq!(same.mean_rho, 0.0);
        assert!(
            !same.novel,
            "identical means are not novel even with OR infinite"
        );
        // the paper keeps them: OR = 1, D = 0
        let pp = judge(&k, &k, 2, &NoveltyParams::paper(20.0));
        assert_eq!(
            (pp.known_outliers, pp.outlier_ratio, pp.dissimilarity),
            (2, 1.0, 0.0)
        );
        assert!(!pp.novel);
        // a candidate away from the known mean: OR infinite and means differ -> novel
        let far = vec![0.0f32, 1.0, 0.1, 1.0];
        let j = judge(&k, &far, 2, &p);
        assert!(
            j.outlier_ratio.is_infinite() && j.mean_rho > 0.0 && j.novel,
            "{j:?}"
        );
        assert!(j.dissimilarity.is_infinite() || j.dissimilarity.is_nan());
    }

    #[test]
    fn finite_or_and_d_follow_the_formulas() {
        // known with outliers at two distinct rho values
        let mut k = known();
        k.extend_from_slice(&[1.0, 0.3, 1.0, -0.4]);
        let cand = vec![1.0f32, 0.5, 1.0, 0.6, 1.0, 0.0];
        let p = NoveltyParams::reference(20.0);
        let j = judge(&k, &cand, 2, &p);
        let (mu_s, sd) = column_mean_std(&k, 2);
        let shifted = [mu_s[0] + sd[0], mu_s[1] + sd[1]];
        let base = cosine_distance(&mu_s, &shifted);
        let rho = |v: [f64; 2]| cosine_distance(&mu_s, &v) / base;
        let s_rhos: Vec<f64> = k
            .chunks(2)
            .map(|r| rho([f64::from(r[0]), f64::from(r[1])]))
            .collect();
        let sum_s: f64 = s_rhos.iter().filter(|&&r| r > 1.0).sum();
        let n_rhos: Vec<f64> = cand
            .chunks(2)
            .map(|r| rho([f64::from(r[0]), f64::from(r[1])]))
            .collect();
        let sum_n: f64 = n_rhos.iter().filter(|&&r| r > 1.0).sum();
        assert!(j.known_outliers == 2 && j.candidate_outliers == 2, "{j:?}");
        assert!((j.outlier_ratio - sum_n / sum_s).abs() < 1e-9);
        let (mu_n, _) = column_mean_std(&cand, 2);
        let mean_rho = cosine_distance(&mu_s, &mu_n) / base;
        assert!((j.dissimilarity - sum_n / sum_s * mean_rho * sum_s).abs() < 1e-9);
        assert_eq!(j.novel, j.dissimilarity > 20.0);
        let jp = judge(&k, &cand, 2, &NoveltyParams::paper(20.0));
        assert!((jp.dissimilarity - sum_n / sum_s * mean_rho / sum_s).abs() < 1e-9);
    }

    #[test]
    fn single_outlier_is_dropped_by_reference_and_kept_by_paper() {
        let rhos = [0.5, 2.0, 0.3];
        assert!(pruned_outliers(&rhos, &NoveltyParams::reference(1.0)).is_empty());
        assert_eq!(
            pruned_outliers(&rhos, &NoveltyParams::paper(1.0)),
            vec![2.0]
        );
        // z >= 3 pruning: one extreme among many equal-ish values
        let mut many = vec![1.5; 20];
        many.push(100.0);
        let kept = pruned_outliers(&many, &NoveltyParams::reference(1.0));
        assert_eq!(kept.len(), 20);
        assert_eq!(majority(&[1, 0, 1, 0], 2), 0);
        assert_eq!(majority(&[1, 1, 0], 2), 1);
    }

    #[test]
    fn means_count_as_different_only_beyond_the_stated_tolerance() {
        // a uniform known class (no outliers: OR infinite) decides on the means' direction
        let k = vec![1.0f32, 0.0, 1.0, 0.0];
        let p = NoveltyParams::reference(20.0);
        // 1e-7 rad apart: cosine distance 5e-15, below SAME_DIRECTION: the same direction
        let near = vec![1.0f32, 1e-7, 1.0, 1e-7];
        let cos = cosine_distance(&[1.0, 0.0], &[1.0, 1e-7]);
        assert!(cos > 0.0 && cos <= SAME_DIRECTION, "{cos}");
        assert!(!judge(&k, &near, 2, &p).novel);
        // 1e-5 rad apart: cosine distance 5e-11, above it: novel
        let apart = vec![1.0f32, 1e-5, 1.0, 1e-5];
        assert!(cosine_distance(&[1.0, 0.0], &[1.0, 1e-5]) > SAME_DIRECTION);
        assert!(judge(&k, &apart, 2, &p).novel);
    }

    #[test]
    fn outliers_equal_up_to_rounding_have_undefined_z_scores() {
        // three outliers equal but for the last bits of an f64: the reference drops them
        let x = 2.0f64;
        let rhos = [x, x * (1.0 + 1e-15), x * (1.0 - 1e-15)];
        assert!(pruned_outliers(&rhos, &NoveltyParams::reference(1.0)).is_empty());
        // clearly different outliers keep their z-scores
        assert_eq!(
            pruned_outliers(&[2.0, 2.1, 2.2], &NoveltyParams::reference(1.0)).len(),
            3
        );
    }
}
