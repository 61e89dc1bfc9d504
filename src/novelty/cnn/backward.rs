//! The hand-written backward pass: the loss and its gradient at the logits, then the
//! parameter gradients of every layer from the buffers the forward pass filled.

use super::Cnn;
use super::shape::{CONV1_FILTERS, CONV2_FILTERS, Dims, PAIR};
use super::work::{Work, flatten};
use crate::nn::{
    Parallelism, View, act_grad, col_sums, dense_backward, join, matmul, par_act_grad,
};

/// Mean cross-entropy of `logits` (`[labels.len(), classes]`) and its gradient into `dl`.
pub(crate) fn softmax_cross_entropy(
    logits: &[f32],
    labels: &[u32],
    classes: usize,
    dl: &mut [f32],
) -> f32 {
    let inv = 1.0 / labels.len().max(1) as f32;
    let mut loss = 0.0f32;
    for ((row, d), &t) in logits
        .chunks_exact(classes)
        .zip(dl.chunks_exact_mut(classes))
        .zip(labels)
    {
        let max = row.iter().fold(f32::NEG_INFINITY, |a, &b| a.max(b));
        let mut sum = 0.0f32;
        for (d, &l) in d.iter_mut().zip(row) {
            *d = (l - max).exp();
            sum += *d;
        }
        loss += max + sum.ln() - row[t as usize];
        for (j, d) in d.iter_mut().enumerate() {
            let target = if j == t as usize { 1.0 } else { 0.0 };
            *d = (*d / sum - target) * inv;
        }
    }
    loss * inv
}

impl Cnn {
    /// Backward pass of a full batch (`w.cap` episodes) after [`Self::forward_work`], from
    /// the loss gradient in `w.dl`: parameter gradients into `g` (overwritten). Products
    /// that do not depend on each other run side by side when the pool has threads.
    pub(super) fn backward_work(&self, w: &mut Work, g: &mut [f32], par: Parallelism) {
        let b = w.cap;
        if b == 0 || w.d1.is_empty() {
            return;
        }
        let o = self.offsets;
        self.dense_backward_work(w, g, par);
        let (g1, g2) = g[..o.w3].split_at_mut(o.w2);
        self.conv2_backward_work(w, g2, par);
        par_act_grad(&mut w.d1, &w.h1, self.activation, par);
        // first convolution (no input gradient needed)
        let d = Dims::new(&self.shape);
        let rows = b * d.used;
        matmul(
            g1,
            View::rm(o.w1, d.c1, CONV1_FILTERS),
            false,
            &w.x,
            View::rm(0, rows, d.c1).t(),
            &w.d1,
            View::rm(0, rows, CONV1_FILTERS),
            par,
        );
    }

    /// The dense layers' part of [`Self::backward_work`]: their gradients into `g`, and the
    /// gradient at the second convolution's output (after its activation) into `w.d2`.
    fn dense_backward_work(&self, w: &mut Work, g: &mut [f32], par: Parallelism) {
        let b = w.cap;
        let len2 = Dims::new(&self.shape).len2;
        let r2 = b * len2;
        let (o, act) = (self.offsets, self.activation);
        let (l3, l4, l5) = self.dense_layers();
        // output layer
        let (gw, gb) = g.split_at_mut(o.b5);
        dense_backward(l5, b, &w.h4, &w.dl, Some((gw, gb)), Some(&mut w.d4), par);
        act_grad(&mut w.d4, &w.h4, act);
        // second linear layer
        let (gw, gb) = g[..o.w5].split_at_mut(o.b4);
        dense_backward(l4, b, &w.h3, &w.d4, Some((gw, gb)), Some(&mut w.d3), par);
        act_grad(&mut w.d3, &w.h3, act);
        // first linear layer
        let (gw, gb) = g[..o.w4].split_at_mut(o.b3);
        let (flat, d3, dflat) = (&w.flat, &w.d3, &mut w.dflat);
        dense_backward(l3, b, flat, d3, Some((gw, gb)), Some(dflat), par);
        flatten(&mut w.d2, &mut w.dflat, b, len2, true);
        par_act_grad(
            &mut w.d2[..r2 * CONV2_FILTERS],
            &w.h2[..r2 * CONV2_FILTERS],
            act,
            par,
        );
    }

    /// The second convolution's part of [`Self::backward_work`]: its kernel and bias
    /// gradients into `g2` (the parameters from `w2` to `w3`), and the gradient at its
    /// input pairs into `w.d1` (before the first convolution's activation).
    fn conv2_backward_work(&self, w: &mut Work, g2: &mut [f32], par: Parallelism) {
        let b = w.cap;
        let r2 = b * Dims::new(&self.shape).len2;
        let (o, p) = (self.offsets, &self.params[..]);
        // kernel halves and bias | gradient of the pairs
        let (g2w, g2b) = g2.split_at_mut(o.b2 - o.w2);
        let half = PAIR * CONV2_FILTERS;
        // the two sides are about equal work: one thread each when joined
        let inner = match par {
            Parallelism::None => par,
            Parallelism::Rayon(_) => Parallelism::None,
        };
        let (d1, h1, d2) = (&mut w.d1, &w.h1, &w.d2);
        join(
            par,
            || {
                let (ga, gbk) = g2w.split_at_mut(half);
                matmul(
                    ga,
                    View::rm(0, PAIR, CONV2_FILTERS),
                    false,
                    h1,
                    View::rm(0, r2, PAIR).t(),
                    d2,
                    View::rm(0, r2, CONV2_FILTERS),
                    inner,
                );
                matmul(
                    gbk,
                    View::rm(0, PAIR, CONV2_FILTERS),
                    false,
                    h1,
                    View::rm(b * PAIR, r2, PAIR).t(),
                    d2,
                    View::rm(0, r2, CONV2_FILTERS),
                    inner,
                );
                col_sums(g2b, std::iter::once(&d2[..r2 * CONV2_FILTERS]));
            },
            || {
                // pair block p gets the second half's share of output p - 1 and the first
                // half's of output p
                matmul(
                    d1,
                    View::rm(b * PAIR, r2, PAIR),
                    false,
                    d2,
                    View::rm(0, r2, CONV2_FILTERS),
                    p,
                    View::rm(o.w2 + half, PAIR, CONV2_FILTERS).t(),
                    inner,
                );
                d1[..b * PAIR].fill(0.0);
                matmul(
                    d1,
                    View::rm(0, r2, PAIR),
                    true,
                    d2,
                    View::rm(0, r2, CONV2_FILTERS),
                    p,
                    View::rm(o.w2, PAIR, CONV2_FILTERS).t(),
                    inner,
                );
            },
        );
    }
}
