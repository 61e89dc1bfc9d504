//! Strided matrix products on the gemm crate (candle's own CPU matmul kernels, called the way
//! candle calls them, so the same operands give the same bits as `Tensor::matmul`).

use super::Parallelism;

/// A strided matrix inside a slice: element (i, j) at `off + i * rs + j * cs`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct View {
    off: usize,
    rows: usize,
    cols: usize,
    rs: usize,
    cs: usize,
}

impl View {
    /// A row-major `rows x cols` matrix at `off`.
    pub(crate) fn rm(off: usize, rows: usize, cols: usize) -> Self {
        Self {
            off,
            rows,
            cols,
            rs: cols,
            cs: 1,
        }
    }

    /// The transpose (no copy).
    pub(crate) fn t(self) -> Self {
        Self {
            off: self.off,
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
        }
    }

    /// One past the last element it touches.
    fn end(&self) -> usize {
        if self.rows == 0 || self.cols == 0 {
            self.off
        } else {
            self.off + (self.rows - 1) * self.rs + (self.cols - 1) * self.cs + 1
        }
    }
}

/// `dst = a b` (or `dst += a b` when `accumulate`) with the gemm crate.
///
/// Panics when the shapes disagree or a view leaves its slice: that is a bug of this
/// module, and the check is what makes the raw-pointer call sound.
#[allow(clippy::too_many_arguments)]
pub(crate) fn matmul(
    dst: &mut [f32],
    d: View,
    accumulate: bool,
    a_buf: &[f32],
    a: View,
    b_buf: &[f32],
    b: View,
    par: Parallelism,
) {
    assert!(
        a.rows == d.rows && b.cols == d.cols && a.cols == b.rows,
        "matmul shapes"
    );
    assert!(
        d.end() <= dst.len() && a.end() <= a_buf.len() && b.end() <= b_buf.len(),
        "matmul view out of bounds"
    );
    if d.rows == 0 || d.cols == 0 {
        return;
    }
    if a.cols == 0 {
        if !accumulate {
            for i in 0..d.rows {
                for j in 0..d.cols {
                    dst[d.off + i * d.rs + j * d.cs] = 0.0;
                }
            }
        }
        return;
    }
    // SAFETY: every element the call reads or writes lies inside its slice (checked above;
    // strides are non-negative), `dst` is borrowed mutably so it aliases neither operand,
    // and f32 is a type gemm supports.
    unsafe {
        gemm::gemm(
            d.rows,
            d.cols,
            a.cols,
            dst.as_mut_ptr().add(d.off),
            d.cs as isize,
            d.rs as isize,
            accumulate,
            a_buf.as_ptr().add(a.off),
            a.cs as isize,
            a.rs as isize,
            b_buf.as_ptr().add(b.off),
            b.cs as isize,
            b.rs as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            par,
        );
    }
}
