//! Standard out-of-distribution scores from the classifier's embeddings and logits, as a
//! step beyond the paper: maximum softmax probability, energy, Mahalanobis distance with a
//! shared covariance and k-nearest-neighbour distance on normalized embeddings. Every
//! score is oriented so that higher means "more likely novel".

use nalgebra::{DMatrix, DVector};

/// Names of the scores, in report order.
pub const SCORE_NAMES: [&str; 4] = ["msp", "energy", "mahalanobis", "knn"];

/// Neighbour rank used by the kNN score.
pub const KNN_K: usize = 5;

/// Relative shrinkage added to the covariance diagonal before the pseudo-inverse
/// (`lambda = SHRINKAGE * trace / dim`), so that saturated or collinear embeddings work.
pub const SHRINKAGE: f64 = 1e-3;

/// What the distance scores are fitted on: the training episodes' embeddings and labels.
#[derive(Debug, Clone)]
pub struct OodModel {
    dim: usize,
    means: Vec<DVector<f64>>,
    precision: DMatrix<f64>,
    train_unit: Vec<Vec<f64>>,
    /// The covariance could not be inverted and the Mahalanobis score fell back to the
    /// identity (a Euclidean distance); reported with the results.
    pub identity_fallback: bool,
}

fn unit(v: &[f32]) -> Vec<f64> {
    let n = v
        .iter()
        .map(|x| f64::from(*x) * f64::from(*x))
        .sum::<f64>()
        .sqrt();
    v.iter()
        .map(|x| if n > 0.0 { f64::from(*x) / n } else { 0.0 })
        .collect()
}

impl OodModel {
    /// Fits class means, the shared (pooled) covariance and the kNN reference set.
    pub fn fit(embeddings: &[f32], labels: &[u32], dim: usize, classes: usize) -> Self {
        let mut sums = vec![DVector::<f64>::zeros(dim); classes];
        let mut counts = vec![0usize; classes];
        for (row, &l) in embeddings.chunks(dim).zip(labels) {
            let l = l as usize;
            if l < classes {
                sums[l] += DVector::from_iterator(dim, row.iter().map(|x| f64::from(*x)));
                counts[l] += 1;
            }
        }
        let means: Vec<DVector<f64>> = sums
            .into_iter()
            .zip(&counts)
            .map(|(s, &c)| s / c.max(1) as f64)
            .collect();
        let mut cov = DMatrix::<f64>::zeros(dim, dim);
        let mut n = 0usize;
        for (row, &l) in embeddings.chunks(dim).zip(labels) {
            if let Some(m) = means.get(l as usize) {
                let d = DVector::from_iterator(dim, row.iter().map(|x| f64::from(*x))) - m;
                cov += &d * d.transpose();
                n += 1;
            }
        }
        cov /= n.max(1) as f64;
        let lambda = SHRINKAGE * cov.trace() / dim.max(1) as f64 + 1e-12;
        for i in 0..dim {
            cov[(i, i)] += lambda;
        }
        let (precision, identity_fallback) = match cov.clone().pseudo_inverse(1e-12) {
            Ok(p) if p.iter().all(|v| v.is_finite()) => (p, false),
            _ => (DMatrix::identity(dim, dim), true),
        };
        Self {
            dim,
            means,
            precision,
            train_unit: embeddings.chunks(dim).map(unit).collect(),
            identity_fallback,
        }
    }

    /// The four scores (order of [`SCORE_NAMES`]) for each episode.
    pub fn scores(&self, embeddings: &[f32], logits: &[f32], classes: usize) -> [Vec<f64>; 4] {
        let mut msp = Vec::new();
        let mut energy = Vec::new();
        for row in logits.chunks(classes.max(1)) {
            let m = row
                .iter()
                .fold(f64::NEG_INFINITY, |a, &b| a.max(f64::from(b)));
            let se: f64 = row.iter().map(|&v| (f64::from(v) - m).exp()).sum();
            msp.push(-1.0 / se);
            energy.push(-(m + se.ln()));
        }
        let mut maha = Vec::new();
        let mut knn = Vec::new();
        for row in embeddings.chunks(self.dim) {
            let x = DVector::from_iterator(self.dim, row.iter().map(|v| f64::from(*v)));
            let d = self
                .means
                .iter()
                .map(|m| {
                    let d = &x - m;
                    (d.transpose() * &self.precision * &d)[(0, 0)]
                })
                .fold(f64::INFINITY, f64::min);
            maha.push(d);
            let u = unit(row);
            let mut dists: Vec<f64> = self
                .train_unit
                .iter()
                .map(|t| {
                    t.iter()
                        .zip(&u)
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum::<f64>()
                        .sqrt()
                })
                .collect();
            dists.sort_by(f64::total_cmp);
            knn.push(
                dists
                    .get(KNN_K.min(dists.len()).saturating_sub(1))
                    .copied()
                    .unwrap_or(0.0),
            );
        }
        [msp, energy, maha, knn]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::stats::auroc;

    #[test]
    fn distance_scores_separate_a_far_cluster() {
        let mut emb = Vec::new();
        let mut labels = Vec::new();
        for i in 0..40 {
            let t = i as f32 * 0.01;
            emb.extend_from_slice(&[1.0 + t, 0.1 * t, 0.0]);
            labels.push(0);
            emb.extend_from_slice(&[0.0, 1.0 + t, 0.1 * t]);
            labels.push(1);
        }
        let m = OodModel::fit(&emb, &labels, 3, 2);
        let near = [1.0f32, 0.0, 0.0, 0.0, 1.0, 0.05];
        let far = [0.0f32, 0.0, 1.0, 0.1, 0.0, 1.0];
        let logits_near = [5.0f32, -5.0, -5.0, 5.0];
        let logits_far = [0.1f32, 0.0, 0.0, 0.1];
        let sn = m.scores(&near, &logits_near, 2);
        let sf = m.scores(&far, &logits_far, 2);
        for k in 0..4 {
            assert_eq!(auroc(&sf[k], &sn[k]), Some(1.0), "score {}", SCORE_NAMES[k]);
        }
    }
}
