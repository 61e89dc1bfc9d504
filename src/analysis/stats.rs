//! Small statistics: mean and standard deviation, Wilson intervals, AUROC, FPR at 95% TPR.

/// Mean of `xs` (0 for an empty slice).
pub fn mean(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        0.0
    } else {
        xs.iter().sum::<f64>() / xs.len() as f64
    }
}

/// Population standard deviation (divides by n), as numpy's `std` computes it.
pub fn std_population(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return 0.0;
    }
    let m = mean(xs);
    (xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / xs.len() as f64).sqrt()
}

/// Sample standard deviation (divides by n - 1), as torch's `std` computes it; 0 for n < 2.
pub fn std_sample(xs: &[f64]) -> f64 {
    if xs.len() < 2 {
        return 0.0;
    }
    let m = mean(xs);
    (xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (xs.len() - 1) as f64).sqrt()
}

/// Episodes over which the running mean of a reward curve is taken (the paper's figures).
pub const RUNNING_MEAN: usize = 20;

/// The running mean over the last [`RUNNING_MEAN`] values at each point.
pub fn running_mean(v: &[f64]) -> Vec<f64> {
    (0..v.len())
        .map(|i| {
            let w = &v[(i + 1).saturating_sub(RUNNING_MEAN)..=i];
            w.iter().sum::<f64>() / w.len() as f64
        })
        .collect()
}

/// Wilson score interval for `successes` out of `n` at 95% (z = 1.96); (0, 1) when n = 0.
pub fn wilson_ci95(successes: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_963_984_540_054_f64;
    let nf = n as f64;
    let p = successes as f64 / nf;
    let denom = 1.0 + z * z / nf;
    let centre = (p + z * z / (2.0 * nf)) / denom;
    let half = z * (p * (1.0 - p) / nf + z * z / (4.0 * nf * nf)).sqrt() / denom;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Area under the ROC curve for scores where higher means "positive" (ties count half);
/// `None` without positives or negatives.
pub fn auroc(pos: &[f64], neg: &[f64]) -> Option<f64> {
    if pos.is_empty() || neg.is_empty() {
        return None;
    }
    // rank-sum (Mann-Whitney U) with average ranks for ties
    let mut all: Vec<(f64, bool)> = pos
        .iter()
        .map(|&s| (s, true))
        .chain(neg.iter().map(|&s| (s, false)))
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut rank_sum_pos = 0.0;
    let mut i = 0;
    while i < all.len() {
        let mut j = i;
        while j + 1 < all.len() && all[j + 1].0 == all[i].0 {
            j += 1;
        }
        let avg_rank = (i + j) as f64 / 2.0 + 1.0;
        rank_sum_pos += all[i..=j].iter().filter(|x| x.1).count() as f64 * avg_rank;
        i = j + 1;
    }
    let (np, nn) = (pos.len() as f64, neg.len() as f64);
    Some((rank_sum_pos - np * (np + 1.0) / 2.0) / (np * nn))
}

/// False-positive rate at the largest threshold that still flags >= 95% of the positives
/// (higher score = positive); `None` without positives or negatives.
pub fn fpr_at_95_tpr(pos: &[f64], neg: &[f64]) -> Option<f64> {
    if pos.is_empty() || neg.is_empty() {
        return None;
    }
    let mut p = pos.to_vec();
    p.sort_by(|a, b| b.total_cmp(a));
    let k = ((0.95 * p.len() as f64).ceil() as usize).clamp(1, p.len());
    let threshold = p[k - 1];
    Some(neg.iter().filter(|&&s| s >= threshold).count() as f64 / neg.len() as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn auroc_of_perfect_and_random_scores() {
        let pos: Vec<f64> = (0..50).map(|i| 100.0 + f64::from(i)).collect();
        let neg: Vec<f64> = (0..50).map(f64::from).collect();
        assert_eq!(auroc(&pos, &neg), Some(1.0));
        assert_eq!(auroc(&neg, &pos), Some(0.0));
        assert_eq!(fpr_at_95_tpr(&pos, &neg), Some(0.0));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let a: Vec<f64> = (0..4000).map(|_| rng.random()).collect();
        let b: Vec<f64> = (0..4000).map(|_| rng.random()).collect();
        let r = auroc(&a, &b).unwrap_or(f64::NAN);
        assert!((r - 0.5).abs() < 0.03, "random scores gave {r}");
        assert_eq!(auroc(&[1.0, 1.0], &[1.0]), Some(0.5));
        assert_eq!(auroc(&[], &[1.0]), None);
    }

    #[test]
    fn wilson_interval_contains_the_proportion() {
        let (lo, hi) = wilson_ci95(7, 10);
        assert!(lo < 0.7 && 0.7 < hi && (lo - 0.3968).abs() < 1e-3 && (hi - 0.8922).abs() < 1e-3);
        let (lo, hi) = wilson_ci95(10, 10);
        assert!(
            (hi - 1.0).abs() < 1e-9 && (lo - 0.7225).abs() < 1e-3,
            "{lo} {hi}"
        );
    }

    #[test]
    fn std_flavours() {
        let xs = [1.0, 2.0, 3.0, 4.0];
        assert!((std_population(&xs) - 1.118_034).abs() < 1e-6);
        assert!((std_sample(&xs) - 1.290_994).abs() < 1e-6);
    }
}
