//! Principal component projection, for looking at embeddings in 2 or 3 dimensions.

use nalgebra::{DMatrix, SymmetricEigen};

/// The projection of `rows` (each `dim` values, row-major) onto their first `k` principal
/// components, centred on the mean: `rows x k` values, row-major.
///
/// Components are ordered by explained variance; each one's sign is fixed so that its
/// largest-magnitude loading is positive, so the same data gives the same picture. With
/// fewer than two rows, or `k` larger than `dim`, missing components are zero.
pub fn project(data: &[f32], dim: usize, k: usize) -> Vec<f32> {
    let n = data.len().checked_div(dim).unwrap_or(0);
    let mut out = vec![0.0f32; n * k];
    if n < 2 || k == 0 {
        return out;
    }
    let x = DMatrix::from_fn(n, dim, |r, c| f64::from(data[r * dim + c]));
    let mean = x.row_mean();
    let centred = DMatrix::from_fn(n, dim, |r, c| x[(r, c)] - mean[c]);
    let cov = centred.transpose() * &centred / (n as f64 - 1.0);
    let eig = SymmetricEigen::new(cov);
    let mut order: Vec<usize> = (0..dim).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    for (j, &c) in order.iter().take(k).enumerate() {
        let v = eig.eigenvectors.column(c);
        let lead = v
            .iter()
            .copied()
            .fold(0.0f64, |m, e| if e.abs() > m.abs() { e } else { m });
        let sign = if lead < 0.0 { -1.0 } else { 1.0 };
        let scores = &centred * v * sign;
        for r in 0..n {
            out[r * k + j] = scores[r] as f32;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_component_follows_the_widest_spread() {
        // Points on the line y = 2x plus a small z wobble uncorrelated with the position
        // along it (+ - - + in every four): the line is the first component, z the second.
        let pts: Vec<f32> = (0..20)
            .flat_map(|i| {
                let t = i as f32 - 9.5;
                [t, 2.0 * t, if matches!(i % 4, 0 | 3) { 0.1 } else { -0.1 }]
            })
            .collect();
        let p = project(&pts, 3, 2);
        for i in 0..20 {
            let t = i as f32 - 9.5;
            // Distance along the unit direction (1, 2, 0) / sqrt(5).
            assert!(
                (p[i * 2] - t * 5f32.sqrt()).abs() < 1e-3,
                "row {i}: {}",
                p[i * 2]
            );
            assert!((p[i * 2 + 1].abs() - 0.1).abs() < 1e-3);
        }
    }

    #[test]
    fn too_few_rows_give_zeros() {
        assert_eq!(project(&[1.0, 2.0], 2, 3), vec![0.0; 3]);
    }
}
