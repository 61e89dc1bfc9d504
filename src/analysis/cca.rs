//! Classical canonical correlation analysis (CCA) between objects' logs.
//!
//! The canonical correlations of X and Y are the singular values of `Qx^T Qy`, where `Qx`,
//! `Qy` are orthonormal bases of the standardized (centred, unit-variance) columns; this
//! equals the SVD of the whitened cross-covariance `Cxx^-1/2 Cxy Cyy^-1/2`. Constant
//! columns are dropped and bases are truncated at numerical rank, so rank-deficient or
//! constant inputs give finite values (0 where nothing is left), never NaN.
//!
//! scikit-learn's `CCA` (used by the reference notebooks) instead runs NIPALS: a power
//! iteration per component with `max_iter=500`, `tol=1e-6` on the weight change, followed
//! by deflation. When the top two canonical correlations are close, the iteration converges
//! slowly and stops before reaching the true first direction, and the deflated second
//! component inherits the error; on dataset 122521 its first-component values differ from
//! the exact ones by up to 0.03 (cube/cylinder: 0.937 one way, 0.967 the other), which is why
//! its matrix is not symmetric. This module computes the exact values.

use nalgebra::DMatrix;
use serde::Serialize;

use crate::dataset::encode::{EncodeError, FeatureSet, pad_episodes};
use crate::dataset::{Dataset, EpisodeRecord};

/// CCA errors.
#[derive(Debug, thiserror::Error)]
pub enum CcaError {
    /// The two matrices have different numbers of rows or fewer than two rows.
    #[error("CCA needs two matrices with the same number (>= 2) of rows, got {0} and {1}")]
    Rows(usize, usize),
    /// Padding an object's episodes failed.
    #[error("object {object}: {source}")]
    Encode {
        object: String,
        #[source]
        source: EncodeError,
    },
}

/// Standardizes columns and returns an orthonormal basis of their span (numerical rank).
fn orthonormal_basis(x: &DMatrix<f64>) -> DMatrix<f64> {
    let n = x.nrows();
    let mut cols = Vec::new();
    for c in x.column_iter() {
        let m = c.sum() / n as f64;
        let var = c.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n as f64 - 1.0);
        let sd = var.sqrt();
        if sd.is_finite() && sd > 1e-12 * (1.0 + m.abs()) {
            cols.push(c.map(|v| (v - m) / sd));
        }
    }
    if cols.is_empty() {
        return DMatrix::zeros(n, 0);
    }
    let z = DMatrix::from_columns(&cols);
    let svd = z.svd(true, false);
    let Some(u) = svd.u else {
        return DMatrix::zeros(n, 0);
    };
    let smax = svd.singular_values.max();
    let tol = smax * (n.max(cols.len()) as f64) * f64::EPSILON * 10.0;
    let keep: Vec<usize> = (0..svd.singular_values.len())
        .filter(|&i| svd.singular_values[i] > tol)
        .collect();
    u.select_columns(&keep)
}

/// All canonical correlations of `x` and `y` (rows paired), in decreasing order, each in [0, 1].
pub fn canonical_correlations(x: &DMatrix<f64>, y: &DMatrix<f64>) -> Result<Vec<f64>, CcaError> {
    if x.nrows() != y.nrows() || x.nrows() < 2 {
        return Err(CcaError::Rows(x.nrows(), y.nrows()));
    }
    let qx = orthonormal_basis(x);
    let qy = orthonormal_basis(y);
    if qx.ncols() == 0 || qy.ncols() == 0 {
        return Ok(Vec::new());
    }
    let m = qx.transpose() * qy;
    let mut s: Vec<f64> = m
        .singular_values()
        .iter()
        .map(|v| v.clamp(0.0, 1.0))
        .collect();
    s.sort_by(|a, b| b.total_cmp(a));
    Ok(s)
}

/// Pairwise table of canonical correlations between the objects of a dataset.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct CcaTable {
    /// Object names, the rows and columns of the tables.
    pub objects: Vec<String>,
    /// First canonical correlation for each pair.
    pub first: Vec<Vec<f64>>,
    /// Second canonical correlation (only when asked for two components).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub second: Option<Vec<Vec<f64>>>,
}

/// The matrix of an object's first `rows` padded rows and the 19 classifier features.
pub fn object_matrix(records: &[EpisodeRecord], rows: usize) -> Result<DMatrix<f64>, EncodeError> {
    let padded = pad_episodes(records)?;
    let idx = FeatureSet::All.indices();
    let n = rows.min(padded.len());
    Ok(DMatrix::from_fn(n, idx.len(), |r, c| {
        padded[r].to_row()[idx[c]]
    }))
}

/// CCA table over all objects: each object's padded rows, first `rows` rows (fewer where a
/// pair has fewer), 19 features, row i of one paired with row i of the other.
/// `components` is 1 or 2 (2 adds the second correlation).
pub fn cca_table(ds: &Dataset, rows: usize, components: usize) -> Result<CcaTable, CcaError> {
    let mats = ds
        .objects
        .iter()
        .map(|o| {
            object_matrix(&o.records, rows).map_err(|source| CcaError::Encode {
                object: o.name.clone(),
                source,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let k = mats.len();
    let mut first = vec![vec![0.0; k]; k];
    let mut second = vec![vec![0.0; k]; k];
    for i in 0..k {
        for j in i..k {
            let n = mats[i].nrows().min(mats[j].nrows());
            let a = mats[i].rows(0, n).into_owned();
            let b = mats[j].rows(0, n).into_owned();
            let s = canonical_correlations(&a, &b)?;
            let (f, g) = (
                s.first().copied().unwrap_or(0.0),
                s.get(1).copied().unwrap_or(0.0),
            );
            first[i][j] = f;
            first[j][i] = f;
            second[i][j] = g;
            second[j][i] = g;
        }
    }
    Ok(CcaTable {
        objects: ds.objects.iter().map(|o| o.name.clone()).collect(),
        first,
        second: (components >= 2).then_some(second),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    fn noise(n: usize, p: usize, seed: u64) -> DMatrix<f64> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        DMatrix::from_fn(n, p, |_, _| StandardNormal.sample(&mut rng))
    }

    #[test]
    fn exactly_correlated_matrices_give_one() {
        let x = noise(200, 4, 1);
        let a = DMatrix::from_row_slice(
            4,
            3,
            &[1.0, 2.0, 0.0, 0.5, -1.0, 3.0, 0.0, 1.0, 1.0, 2.0, 0.0, -1.0],
        );
        let y = &x * a;
        let s = canonical_correlations(&x, &y).expect("cca");
        assert!(
            (s[0] - 1.0).abs() < 1e-9 && (s[1] - 1.0).abs() < 1e-9,
            "{s:?}"
        );
    }

    #[test]
    fn independent_noise_gives_small_correlation() {
        let s = canonical_correlations(&noise(3000, 3, 2), &noise(3000, 3, 3)).expect("cca");
        assert!(s[0] < 0.1, "{s:?}");
    }

    #[test]
    fn constant_and_duplicate_columns_give_no_nan() {
        let mut x = noise(100, 3, 4);
        x.column_mut(1).fill(5.0);
        let c0 = x.column(0).into_owned();
        x.column_mut(2).copy_from(&c0);
        let y = DMatrix::from_fn(100, 2, |r, c| if c == 0 { 1.0 } else { r as f64 });
        let s = canonical_correlations(&x, &y).expect("cca");
        assert!(s.iter().all(|v| v.is_finite()) && s.len() == 1, "{s:?}");
        let zero = canonical_correlations(&x, &DMatrix::from_element(100, 2, 3.0)).expect("cca");
        assert!(zero.is_empty());
    }
}
