//! The preallocated activation and gradient buffers of a batch, and the copies into and
//! out of their position-major layout that both passes share.

use super::shape::{CONV1_FILTERS, CONV2_FILTERS, CONV2_STRIDE, Dims, HIDDEN};

/// Activations and gradients of a batch of up to `cap` episodes, allocated once.
///
/// The convolution buffers are position-major: for a batch of `b` episodes, first-layer
/// row `(p * b + e) * 2 + q` holds position `2 p + q` of episode e (pair p, position q of
/// the pair), so pair p of all episodes is one contiguous `[b, 512]` block and the second
/// layer is two products on shifted blocks; its output rows are `j * b + e`.
pub(super) struct Work {
    pub(super) cap: usize,
    /// First-layer windows of one episode after another (inference gathers here first).
    pub(super) win: Vec<f32>,
    /// First-layer windows, position-major `[used * cap, c + 1]`.
    pub(super) x: Vec<f32>,
    /// First-layer output `[used * cap, 256]` = pairs `[pairs * cap, 512]`.
    pub(super) h1: Vec<f32>,
    /// Second-layer output `[len2 * cap, 128]`.
    pub(super) h2: Vec<f32>,
    /// The same per episode `[cap, len2 * 128]` (the flatten).
    pub(super) flat: Vec<f32>,
    pub(super) h3: Vec<f32>,
    /// The embeddings.
    pub(super) h4: Vec<f32>,
    pub(super) logits: Vec<f32>,
    /// Gradients of the loss with respect to the buffers above (empty for inference).
    pub(super) dl: Vec<f32>,
    pub(super) d4: Vec<f32>,
    pub(super) d3: Vec<f32>,
    pub(super) dflat: Vec<f32>,
    pub(super) d2: Vec<f32>,
    pub(super) d1: Vec<f32>,
}

impl Work {
    pub(super) fn new(d: &Dims, cap: usize, train: bool) -> Self {
        let z = |n: usize| vec![0.0f32; n];
        let g = |n: usize| if train { z(n) } else { Vec::new() };
        Self {
            cap,
            win: if train {
                Vec::new()
            } else {
                z(cap * d.used * d.c1)
            },
            x: z(cap * d.used * d.c1),
            h1: z(cap * d.used * CONV1_FILTERS),
            h2: z(cap * d.flat),
            flat: z(cap * d.flat),
            h3: z(cap * HIDDEN),
            h4: z(cap * HIDDEN),
            logits: z(cap * d.classes),
            dl: g(cap * d.classes),
            d4: g(cap * HIDDEN),
            d3: g(cap * HIDDEN),
            dflat: g(cap * d.flat),
            d2: g(cap * d.flat),
            d1: g(cap * d.used * CONV1_FILTERS),
        }
    }
}

/// Copies the windows of episodes `idx` (slots of `per`-value blocks of `src`, one episode
/// after another) into `dst` in the position-major order of [`Work`].
pub(super) fn arrange(src: &[f32], idx: &[u32], d: &Dims, dst: &mut [f32]) {
    let per = d.used * d.c1;
    let pair = CONV2_STRIDE * d.c1;
    let b = idx.len();
    for p in 0..d.pairs {
        for (e, &i) in idx.iter().enumerate() {
            let from = i as usize * per + p * pair;
            let to = (p * b + e) * pair;
            dst[to..to + pair].copy_from_slice(&src[from..from + pair]);
        }
    }
}

/// `flat[e][j * 128 + f] = h2[(j * b + e) * 128 + f]` (`back`: the other way).
pub(super) fn flatten(h2: &mut [f32], flat: &mut [f32], b: usize, len2: usize, back: bool) {
    let f = CONV2_FILTERS;
    for j in 0..len2 {
        for e in 0..b {
            let (a, c) = ((j * b + e) * f, e * len2 * f + j * f);
            if back {
                h2[a..a + f].copy_from_slice(&flat[c..c + f]);
            } else {
                flat[c..c + f].copy_from_slice(&h2[a..a + f]);
            }
        }
    }
}
