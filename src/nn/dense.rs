//! Dense layers `y = act(x W + b)`, with `W` stored `[in, out]` row-major (the transpose of
//! torch's `Linear.weight`), forward and backward.

use super::{Activation, Parallelism, View, bias_act, join, matmul};

/// Sums of the columns of the `dst.len()`-wide rows of each of `blocks` into `dst`.
pub(crate) fn col_sums<'a>(dst: &mut [f32], blocks: impl Iterator<Item = &'a [f32]>) {
    dst.fill(0.0);
    let w = dst.len().max(1);
    for block in blocks {
        for row in block.chunks_exact(w) {
            for (d, x) in dst.iter_mut().zip(row) {
                *d += x;
            }
        }
    }
}

/// A dense layer's parameters: the weight `[n_in, n_out]` at `w_off` of `params`, and the
/// bias.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Dense<'a> {
    pub(crate) params: &'a [f32],
    pub(crate) w_off: usize,
    pub(crate) bias: &'a [f32],
    pub(crate) n_in: usize,
    pub(crate) n_out: usize,
}

/// Forward of `rows` rows of `x` through `layer` into `y` (`[rows, n_out]`).
pub(crate) fn dense_forward(
    layer: Dense<'_>,
    rows: usize,
    x: &[f32],
    y: &mut [f32],
    act: Option<Activation>,
    par: Parallelism,
) {
    let Dense {
        params,
        w_off,
        bias,
        n_in,
        n_out,
    } = layer;
    matmul(
        y,
        View::rm(0, rows, n_out),
        false,
        x,
        View::rm(0, rows, n_in),
        params,
        View::rm(w_off, n_in, n_out),
        par,
    );
    bias_act(&mut y[..rows * n_out], bias, act);
}

/// Backward of `layer` over `rows` rows from `dy`, the gradient at its pre-activation: the
/// weight and bias gradients into `grads` (weight at `w_off` of the first slice, as in the
/// parameters) when given, `dx = dy W^T` when given. The two sides run side by side when
/// `par` has threads.
pub(crate) fn dense_backward(
    layer: Dense<'_>,
    rows: usize,
    x: &[f32],
    dy: &[f32],
    grads: Option<(&mut [f32], &mut [f32])>,
    dx: Option<&mut [f32]>,
    par: Parallelism,
) {
    let Dense {
        params,
        w_off,
        n_in,
        n_out,
        ..
    } = layer;
    join(
        par,
        || {
            if let Some((gw, gb)) = grads {
                matmul(
                    gw,
                    View::rm(w_off, n_in, n_out),
                    false,
                    x,
                    View::rm(0, rows, n_in).t(),
                    dy,
                    View::rm(0, rows, n_out),
                    par,
                );
                col_sums(gb, std::iter::once(&dy[..rows * n_out]));
            }
        },
        || {
            if let Some(dx) = dx {
                matmul(
                    dx,
                    View::rm(0, rows, n_in),
                    false,
                    dy,
                    View::rm(0, rows, n_out),
                    params,
                    View::rm(w_off, n_in, n_out).t(),
                    par,
                );
            }
        },
    );
}
