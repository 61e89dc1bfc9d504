//! The hand-written forward pass on the batch buffers: gathering the first layer's input
//! windows, both convolutions as matrix products, and the dense layers.

use super::Cnn;
use super::shape::{CONV1_FILTERS, CONV1_STRIDE, CONV2_FILTERS, Dims, HIDDEN, PAIR};
use super::work::{Work, flatten};
use crate::dataset::encode::Encoded;
use crate::nn::{Dense, Parallelism, View, dense_forward, matmul, par_bias_act};

impl Cnn {
    /// Writes the first `positions` windows of each of `episodes` (each followed by a
    /// constant 1) into `dst`; the width must have been checked.
    pub(super) fn gather(
        &self,
        x: &Encoded,
        episodes: impl Iterator<Item = usize>,
        positions: usize,
        dst: &mut [f32],
    ) {
        let c = self.shape.channels;
        let mut out = dst.chunks_exact_mut(c + 1);
        for i in episodes {
            let row = x.row(i);
            for j in 0..positions {
                let Some(w) = out.next() else { return };
                let start = j * CONV1_STRIDE;
                w[..c].copy_from_slice(&row[start..start + c]);
                w[c] = 1.0;
            }
        }
    }

    /// Forward pass of the first `b` episodes of `w.x` (`b <= w.cap`).
    pub(super) fn forward_work(&self, w: &mut Work, b: usize, par: Parallelism) {
        if b == 0 || b > w.cap {
            return;
        }
        let d = Dims::new(&self.shape);
        let (o, act, p) = (self.offsets, self.activation, &self.params[..]);
        let rows = b * d.used;
        let r2 = b * d.len2;
        matmul(
            &mut w.h1,
            View::rm(0, rows, CONV1_FILTERS),
            false,
            &w.x,
            View::rm(0, rows, d.c1),
            p,
            View::rm(o.w1, d.c1, CONV1_FILTERS),
            par,
        );
        par_bias_act(&mut w.h1[..rows * CONV1_FILTERS], &[], Some(act), par);
        // output j of episode e: pair j times the first kernel half + pair j + 1 times the
        // second, i.e. pair blocks 0..len2 and 1..len2 + 1
        matmul(
            &mut w.h2,
            View::rm(0, r2, CONV2_FILTERS),
            false,
            &w.h1,
            View::rm(0, r2, PAIR),
            p,
            View::rm(o.w2, PAIR, CONV2_FILTERS),
            par,
        );
        matmul(
            &mut w.h2,
            View::rm(0, r2, CONV2_FILTERS),
            true,
            &w.h1,
            View::rm(b * PAIR, r2, PAIR),
            p,
            View::rm(o.w2 + PAIR * CONV2_FILTERS, PAIR, CONV2_FILTERS),
            par,
        );
        par_bias_act(
            &mut w.h2[..r2 * CONV2_FILTERS],
            &p[o.b2..o.b2 + CONV2_FILTERS],
            Some(act),
            par,
        );
        flatten(&mut w.h2, &mut w.flat, b, d.len2, false);
        let (l3, l4, l5) = self.dense_layers();
        dense_forward(l3, b, &w.flat, &mut w.h3, Some(act), par);
        dense_forward(l4, b, &w.h3, &mut w.h4, Some(act), par);
        dense_forward(l5, b, &w.h4, &mut w.logits, None, par);
    }

    /// The three linear layers.
    pub(super) fn dense_layers(&self) -> (Dense<'_>, Dense<'_>, Dense<'_>) {
        let (o, p) = (self.offsets, &self.params[..]);
        let flat = self.shape.conv2_len * CONV2_FILTERS;
        let layer = |w_off: usize, b_off: usize, n_in: usize, n_out: usize| Dense {
            params: p,
            w_off,
            bias: &p[b_off..b_off + n_out],
            n_in,
            n_out,
        };
        (
            layer(o.w3, o.b3, flat, HIDDEN),
            layer(o.w4, o.b4, HIDDEN, HIDDEN),
            layer(o.w5, o.b5, HIDDEN, self.shape.classes),
        )
    }
}
