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

/// Student's t quantile t(0.975, df) for df degrees of freedom (tabulated to 30, then the
/// values at 40, 60 and 120, then the normal 1.96).
fn t975(df: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::NAN,
        1..=30 => TABLE[df - 1],
        31..=40 => 2.021,
        41..=60 => 2.000,
        61..=120 => 1.980,
        _ => 1.960,
    }
}

/// The 95% interval of the mean of `xs` by Student's t, `mean ± t(0.975, n-1) sd / √n`,
/// clipped to `[lo, hi]` (accuracies: 0 and 1); one value gives the point itself.
pub fn t_interval95(xs: &[f64], (lo, hi): (f64, f64)) -> [f64; 2] {
    let m = mean(xs);
    if xs.len() < 2 {
        return [m, m];
    }
    let half = t975(xs.len() - 1) * std_sample(xs) / (xs.len() as f64).sqrt();
    [(m - half).max(lo), (m + half).min(hi)]
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_t_interval_of_five_values_is_the_textbook_one() {
        // 1..5: mean 3, sd 1.5811, t(0.975, 4) = 2.776 (tables), half width 1.9630
        let [lo, hi] = super::t_interval95(&[1.0, 2.0, 3.0, 4.0, 5.0], (0.0, 10.0));
        assert!(
            (lo - 1.0370).abs() < 1e-3 && (hi - 4.9630).abs() < 1e-3,
            "{lo} {hi}"
        );
        assert_eq!(super::t_interval95(&[0.9, 1.0], (0.0, 1.0))[1], 1.0);
        assert_eq!(super::t_interval95(&[0.4], (0.0, 1.0)), [0.4, 0.4]);
    }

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
