//! The 1D-CNN classifier: Conv1d(1 -> 256, kernel c, stride 8) -> act ->
//! Conv1d(256 -> 128, kernel 4, stride 2) -> act -> flatten -> Linear 64 -> act ->
//! Linear 64 -> act (the embedding) -> Linear classes.
//!
//! Forward and backward passes are written by hand on preallocated `f32` buffers with the
//! network core [`crate::nn`] (gemm products, dense layers, activations, Adam, torch's
//! init), which TD3 shares. Both convolutions are matrix products over their input windows:
//! the first layer's windows are gathered once per training (each followed by a constant 1,
//! so its bias is the last row of its matrix). The batch is stored position-major, so
//! positions 2p, 2p + 1 of all episodes form one contiguous block "pair p"; as the second
//! layer's kernel is twice its stride, its output j is pair j times the first half of its
//! kernel plus pair j + 1 times the second half: two products on shifted blocks, with no
//! window copies. The same function as torch's `Conv1d`, with weights stored as
//! `[window position, input channel] x output channel` (a permutation of torch's layout).
//!
//! Weights are drawn from a ChaCha RNG with torch's default bounds (uniform in
//! +-1/sqrt(fan_in) for weights and biases): the same seed gives the same numbers. Every
//! product splits its output (never its inner dimension) over threads, so results are
//! bit-identical on any number of threads.

use candle_core::{Device, Tensor};
use rand::{SeedableRng, seq::SliceRandom};
use rand_chacha::ChaCha8Rng;

use super::encode::Encoded;
pub use crate::nn::{Activation, AdamConfig, with_threads};
use crate::nn::{
    Adam, Dense, Parallelism, View, act_grad, col_sums, dense_backward, dense_forward, join,
    matmul, par_act_grad, par_bias_act, pool_parallelism, torch_uniform,
};

/// Filters of the first convolution.
pub const CONV1_FILTERS: usize = 256;
/// Stride of the first convolution.
pub const CONV1_STRIDE: usize = 8;
/// Filters of the second convolution.
pub const CONV2_FILTERS: usize = 128;
/// Kernel size of the second convolution.
pub const CONV2_KERNEL: usize = 4;
/// Stride of the second convolution.
pub const CONV2_STRIDE: usize = 2;
// The pair blocks of the second convolution need kernel = 2 x stride.
const _: () = assert!(CONV2_KERNEL == 2 * CONV2_STRIDE);

/// Width of both hidden linear layers; the second one's output is the embedding.
pub const HIDDEN: usize = 64;

/// Values of one pair of first-layer positions (the second convolution's stride).
const PAIR: usize = CONV2_STRIDE * CONV1_FILTERS;
/// Values of one second-layer window.
const WINDOW2: usize = CONV2_KERNEL * CONV1_FILTERS;

/// Classifier errors.
#[derive(Debug, thiserror::Error)]
pub enum CnnError {
    /// An error of the tensor library.
    #[error("tensor error: {0}")]
    Candle(#[from] candle_core::Error),
    /// The input is too short for the layers (a convolution's output would be empty).
    #[error("input of {width} values with {channels} features is too short for the convolutions")]
    InputTooShort { width: usize, channels: usize },
    /// Fewer training episodes than one batch, or labels that do not match the inputs.
    #[error("training data: {0}")]
    Data(String),
}

/// Output length of a 1D convolution without padding: `(input - kernel) / stride + 1`
/// (0 when the kernel does not fit).
pub fn conv_out_len(input: usize, kernel: usize, stride: usize) -> usize {
    if input < kernel || stride == 0 {
        0
    } else {
        (input - kernel) / stride + 1
    }
}

/// Shape of the network for episodes of `channels` features.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CnnShape {
    /// Features per row `c` (kernel size of the first convolution).
    pub channels: usize,
    /// Input length `10 * c`.
    pub input_len: usize,
    /// Output length of the first convolution (22 for c = 19).
    pub conv1_len: usize,
    /// Output length of the second convolution (10 for c = 19).
    pub conv2_len: usize,
    /// Number of classes.
    pub classes: usize,
}

impl CnnShape {
    /// Shape for inputs of `input_len` values with `channels` features per row.
    pub fn new(input_len: usize, channels: usize, classes: usize) -> Result<Self, CnnError> {
        let conv1_len = conv_out_len(input_len, channels, CONV1_STRIDE);
        let conv2_len = conv_out_len(conv1_len, CONV2_KERNEL, CONV2_STRIDE);
        if channels == 0 || conv2_len == 0 {
            return Err(CnnError::InputTooShort {
                width: input_len,
                channels,
            });
        }
        Ok(Self {
            channels,
            input_len,
            conv1_len,
            conv2_len,
            classes,
        })
    }
}

/// Where each layer's parameters lie in the flat parameter vector. The order is the
/// initialisation order: first convolution (bias as last row), second convolution's two
/// kernel halves (stacked: one `[1024, 128]` matrix) and bias, then weight and bias of each
/// linear layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Offsets {
    w1: usize,
    w2: usize,
    b2: usize,
    w3: usize,
    b3: usize,
    w4: usize,
    b4: usize,
    w5: usize,
    b5: usize,
    total: usize,
}

impl Offsets {
    fn new(s: &CnnShape) -> Self {
        let w1 = 0;
        let w2 = w1 + (s.channels + 1) * CONV1_FILTERS;
        let b2 = w2 + WINDOW2 * CONV2_FILTERS;
        let w3 = b2 + CONV2_FILTERS;
        let b3 = w3 + s.conv2_len * CONV2_FILTERS * HIDDEN;
        let w4 = b3 + HIDDEN;
        let b4 = w4 + HIDDEN * HIDDEN;
        let w5 = b4 + HIDDEN;
        let b5 = w5 + HIDDEN * s.classes;
        Self {
            w1,
            w2,
            b2,
            w3,
            b3,
            w4,
            b4,
            w5,
            b5,
            total: b5 + s.classes,
        }
    }
}

/// Sizes derived from a [`CnnShape`] that the passes use.
#[derive(Debug, Clone, Copy)]
struct Dims {
    /// Values of a first-layer window plus the bias input (`c + 1`).
    c1: usize,
    /// First-layer positions the second layer reads: `2 * pairs`.
    used: usize,
    /// Position pairs the second layer reads: `conv2_len + 1`.
    pairs: usize,
    /// Second-layer output length.
    len2: usize,
    /// Flattened second-layer output per episode.
    flat: usize,
    classes: usize,
}

impl Dims {
    fn new(s: &CnnShape) -> Self {
        let pairs = s.conv2_len + 1;
        Self {
            c1: s.channels + 1,
            used: CONV2_STRIDE * pairs,
            pairs,
            len2: s.conv2_len,
            flat: s.conv2_len * CONV2_FILTERS,
            classes: s.classes,
        }
    }
}

/// Activations and gradients of a batch of up to `cap` episodes, allocated once.
///
/// The convolution buffers are position-major: for a batch of `b` episodes, first-layer
/// row `(p * b + e) * 2 + q` holds position `2 p + q` of episode e (pair p, position q of
/// the pair), so pair p of all episodes is one contiguous `[b, 512]` block and the second
/// layer is two products on shifted blocks; its output rows are `j * b + e`.
struct Work {
    cap: usize,
    /// First-layer windows of one episode after another (inference gathers here first).
    win: Vec<f32>,
    /// First-layer windows, position-major `[used * cap, c + 1]`.
    x: Vec<f32>,
    /// First-layer output `[used * cap, 256]` = pairs `[pairs * cap, 512]`.
    h1: Vec<f32>,
    /// Second-layer output `[len2 * cap, 128]`.
    h2: Vec<f32>,
    /// The same per episode `[cap, len2 * 128]` (the flatten).
    flat: Vec<f32>,
    h3: Vec<f32>,
    /// The embeddings.
    h4: Vec<f32>,
    logits: Vec<f32>,
    /// Gradients of the loss with respect to the buffers above (empty for inference).
    dl: Vec<f32>,
    d4: Vec<f32>,
    d3: Vec<f32>,
    dflat: Vec<f32>,
    d2: Vec<f32>,
    d1: Vec<f32>,
}

impl Work {
    fn new(d: &Dims, cap: usize, train: bool) -> Self {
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
fn arrange(src: &[f32], idx: &[u32], d: &Dims, dst: &mut [f32]) {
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
fn flatten(h2: &mut [f32], flat: &mut [f32], b: usize, len2: usize, back: bool) {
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

/// Mean cross-entropy of `logits` (`[labels.len(), classes]`) and its gradient into `dl`.
fn softmax_cross_entropy(logits: &[f32], labels: &[u32], classes: usize, dl: &mut [f32]) -> f32 {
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

/// The classifier with its trainable parameters.
pub struct Cnn {
    /// Layer sizes.
    pub shape: CnnShape,
    /// Hidden activation.
    pub activation: Activation,
    /// All parameters, laid out as [`Offsets`] says.
    params: Vec<f32>,
    offsets: Offsets,
}

/// Per-episode outputs of the network.
#[derive(Debug, Clone, PartialEq)]
pub struct Outputs {
    /// `n * 64` embedding values (output of the last hidden layer).
    pub embeddings: Vec<f32>,
    /// `n * classes` logits.
    pub logits: Vec<f32>,
}

/// How to train.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainConfig {
    /// Passes over the training set.
    pub epochs: usize,
    /// Episodes per batch; the last partial batch is dropped.
    pub batch_size: usize,
    /// Shuffle the episodes every epoch (seeded) instead of keeping their order.
    pub shuffle: bool,
    /// Adam's learning rate, betas and epsilon.
    pub adam: AdamConfig,
    /// Ends training after the first epoch whose mean loss is at or below this (the
    /// classifier fits its training set), before `epochs`; `None` trains every epoch.
    pub until_loss: Option<f32>,
}

impl TrainConfig {
    /// Whether an epoch of mean loss `loss` ends the training (`until_loss` reached).
    pub fn stops_at(&self, loss: f32) -> bool {
        self.until_loss.is_some_and(|stop| loss <= stop)
    }
}

/// Whether `loss` can be a target for [`TrainConfig::until_loss`]: finite and above 0.
pub fn valid_loss_target(loss: f32) -> bool {
    loss.is_finite() && loss > 0.0
}

impl Default for TrainConfig {
    /// The reference: 500 epochs, batches of 100 in order, lr 1e-3.
    fn default() -> Self {
        Self {
            epochs: 500,
            batch_size: 100,
            shuffle: false,
            adam: AdamConfig::default(),
            until_loss: None,
        }
    }
}

impl Cnn {
    /// A freshly initialised network; weights depend only on `seed`.
    pub fn new(shape: CnnShape, activation: Activation, seed: u64) -> Result<Self, CnnError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let o = Offsets::new(&shape);
        let c = shape.channels;
        let flat = shape.conv2_len * CONV2_FILTERS;
        // (end of the segment, fan-in), in the order the values are drawn
        let segments = [
            (o.w2, c),
            (o.b2, WINDOW2),
            (o.w3, WINDOW2),
            (o.b3, flat),
            (o.w4, flat),
            (o.b4, HIDDEN),
            (o.w5, HIDDEN),
            (o.b5, HIDDEN),
            (o.total, HIDDEN),
        ];
        let mut params = Vec::with_capacity(o.total);
        for (end, fan_in) in segments {
            torch_uniform(&mut rng, end - params.len(), fan_in, &mut params);
        }
        Ok(Self {
            shape,
            activation,
            params,
            offsets: o,
        })
    }

    fn check_width(&self, x: &Encoded) -> Result<(), CnnError> {
        if x.width != self.shape.input_len {
            return Err(CnnError::Data(format!(
                "episodes have {} values, the network expects {}",
                x.width, self.shape.input_len
            )));
        }
        Ok(())
    }

    /// Writes the first `positions` windows of each of `episodes` (each followed by a
    /// constant 1) into `dst`; the width must have been checked.
    fn gather(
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

    /// The first layer's input windows of all episodes, each followed by a constant 1 (the
    /// bias input): a tensor (n, conv1_len, c + 1).
    pub fn windows(&self, x: &Encoded) -> Result<Tensor, CnnError> {
        self.check_width(x)?;
        let s = self.shape;
        let mut data = vec![0.0; x.len() * s.conv1_len * (s.channels + 1)];
        self.gather(x, 0..x.len(), s.conv1_len, &mut data);
        Ok(Tensor::from_vec(
            data,
            (x.len(), s.conv1_len, s.channels + 1),
            &Device::Cpu,
        )?)
    }

    /// Forward pass of the first `b` episodes of `w.x` (`b <= w.cap`).
    fn forward_work(&self, w: &mut Work, b: usize, par: Parallelism) {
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
    fn dense_layers(&self) -> (Dense<'_>, Dense<'_>, Dense<'_>) {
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

    /// Backward pass of a full batch (`w.cap` episodes) after [`Self::forward_work`], from
    /// the loss gradient in `w.dl`: parameter gradients into `g` (overwritten). Products
    /// that do not depend on each other run side by side when the pool has threads.
    fn backward_work(&self, w: &mut Work, g: &mut [f32], par: Parallelism) {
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

    /// Forward pass on windows (b, conv1_len, c + 1): (embedding (b, 64), logits (b, classes)).
    pub fn forward(&self, windows: &Tensor) -> Result<(Tensor, Tensor), CnnError> {
        let s = self.shape;
        let d = Dims::new(&s);
        let (b, len, c1) = windows.dims3()?;
        if len != s.conv1_len || c1 != d.c1 {
            return Err(CnnError::Data(format!(
                "windows of shape ({b}, {len}, {c1}), the network expects (n, {}, {})",
                s.conv1_len, d.c1
            )));
        }
        let data = windows.flatten_all()?.to_vec1::<f32>()?;
        let mut w = Work::new(&d, b, false);
        let per = d.used * c1;
        for (dst, src) in w.win.chunks_exact_mut(per).zip(data.chunks_exact(len * c1)) {
            dst.copy_from_slice(&src[..per]);
        }
        let idx: Vec<u32> = (0..b as u32).collect();
        arrange(&w.win, &idx, &d, &mut w.x);
        self.forward_work(&mut w, b, pool_parallelism());
        Ok((
            Tensor::from_vec(w.h4, (b, HIDDEN), &Device::Cpu)?,
            Tensor::from_vec(w.logits, (b, s.classes), &Device::Cpu)?,
        ))
    }

    /// Trains with Adam (no weight decay) and mean cross-entropy on `labels` (class indices),
    /// calling `on_epoch(epoch, mean loss)` after each epoch; `seed` drives shuffling only.
    /// Returns each epoch's mean loss (fewer than `cfg.epochs` when `cfg.until_loss` ended it).
    pub fn train(
        &mut self,
        x: &Encoded,
        labels: &[u32],
        cfg: &TrainConfig,
        seed: u64,
        mut on_epoch: impl FnMut(usize, f32),
    ) -> Result<Vec<f32>, CnnError> {
        let n = x.len();
        if labels.len() != n {
            return Err(CnnError::Data(format!(
                "{n} episodes but {} labels",
                labels.len()
            )));
        }
        if labels.iter().any(|&l| l as usize >= self.shape.classes) {
            return Err(CnnError::Data("a label is out of range".into()));
        }
        let bs = cfg.batch_size.max(1);
        let batches = n / bs;
        if batches == 0 {
            return Err(CnnError::Data(format!(
                "{n} training episodes, fewer than one batch of {bs}"
            )));
        }
        self.check_width(x)?;
        let d = Dims::new(&self.shape);
        let per = d.used * d.c1;
        let mut windows = vec![0.0; n * per];
        self.gather(x, 0..n, d.used, &mut windows);
        let mut work = Work::new(&d, bs, true);
        let mut batch_labels = vec![0u32; bs];
        let total = self.offsets.total;
        let mut grads = vec![0.0; total];
        let mut adam = Adam::new(cfg.adam, [total]);
        let par = pool_parallelism();
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5348_5546_464c_4521);
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut trace = Vec::with_capacity(cfg.epochs);
        for epoch in 0..cfg.epochs {
            if cfg.shuffle {
                order.shuffle(&mut rng);
            }
            let mut loss_sum = 0.0f32;
            for k in 0..batches {
                let idx = &order[k * bs..(k + 1) * bs];
                arrange(&windows, idx, &d, &mut work.x);
                for (t, &i) in batch_labels.iter_mut().zip(idx) {
                    *t = labels[i as usize];
                }
                self.forward_work(&mut work, bs, par);
                let loss =
                    softmax_cross_entropy(&work.logits, &batch_labels, d.classes, &mut work.dl);
                self.backward_work(&mut work, &mut grads, par);
                adam.step(std::slice::from_mut(&mut self.params), &[&grads[..]], par);
                loss_sum += loss;
            }
            let mean = loss_sum / batches as f32;
            trace.push(mean);
            on_epoch(epoch, mean);
            if cfg.stops_at(mean) {
                break;
            }
        }
        Ok(trace)
    }

    /// Embeddings and logits of every episode of `x` (in chunks, without gradients).
    pub fn outputs(&self, x: &Encoded) -> Result<Outputs, CnnError> {
        const CHUNK: usize = 512;
        self.check_width(x)?;
        let d = Dims::new(&self.shape);
        let n = x.len();
        let mut embeddings = Vec::with_capacity(n * HIDDEN);
        let mut logits = Vec::with_capacity(n * d.classes);
        let mut work = Work::new(&d, n.min(CHUNK), false);
        let par = pool_parallelism();
        let idx: Vec<u32> = (0..n.min(CHUNK) as u32).collect();
        let mut start = 0;
        while start < n {
            let end = (start + CHUNK).min(n);
            let b = end - start;
            self.gather(x, start..end, d.used, &mut work.win);
            arrange(&work.win, &idx[..b], &d, &mut work.x);
            self.forward_work(&mut work, b, par);
            embeddings.extend_from_slice(&work.h4[..b * HIDDEN]);
            logits.extend_from_slice(&work.logits[..b * d.classes]);
            start = end;
        }
        Ok(Outputs { embeddings, logits })
    }

    /// Predicted class index of each episode (argmax of the logits; ties to the lowest).
    pub fn predict(&self, x: &Encoded) -> Result<Vec<u32>, CnnError> {
        let out = self.outputs(x)?;
        Ok(argmax_rows(&out.logits, self.shape.classes))
    }

    /// The values of all parameters, flattened in layer order (to compare two networks).
    pub fn flat_weights(&self) -> Result<Vec<f32>, CnnError> {
        Ok(self.params.clone())
    }
}

/// Index of the largest value in each row of `k` values (first one on ties).
pub fn argmax_rows(values: &[f32], k: usize) -> Vec<u32> {
    values
        .chunks(k.max(1))
        .map(|row| {
            let mut best = 0;
            for (i, v) in row.iter().enumerate() {
                if *v > row[best] {
                    best = i;
                }
            }
            best as u32
        })
        .collect()
}

#[cfg(test)]
mod oracle;

#[cfg(test)]
mod tests {
    use super::*;

    pub(super) fn encoded(n: usize, width: usize, salt: usize) -> Encoded {
        Encoded {
            width,
            data: (0..n * width)
                .map(|i| (((i * 7919 + salt) % 1000) as f32 / 500.0 - 1.0) * 1.5)
                .collect(),
            episodes: (0..n as u32).collect(),
        }
    }

    #[test]
    fn layer_output_lengths_for_19_features() {
        let s = CnnShape::new(190, 19, 2).expect("shape");
        assert_eq!((s.conv1_len, s.conv2_len), (22, 10));
        let s16 = CnnShape::new(160, 16, 3).expect("shape");
        assert_eq!((s16.conv1_len, s16.conv2_len), (19, 8));
        assert!(CnnShape::new(20, 19, 2).is_err());
        let net = Cnn::new(s, Activation::Tanh, 1).expect("net");
        let x = Encoded {
            width: 190,
            data: (0..380).map(|i| (i as f32 * 0.01).sin()).collect(),
            episodes: vec![0, 1],
        };
        let w = net.windows(&x).expect("windows");
        assert_eq!(w.dims(), &[2, 22, 20]);
        let (e, l) = net.forward(&w).expect("forward");
        assert_eq!((e.dims(), l.dims()), (&[2, 64][..], &[2, 2][..]));
        let out = net.outputs(&x).expect("outputs");
        assert_eq!(
            e.flatten_all().and_then(|t| t.to_vec1::<f32>()).ok(),
            Some(out.embeddings)
        );
        assert_eq!(
            l.flatten_all().and_then(|t| t.to_vec1::<f32>()).ok(),
            Some(out.logits)
        );
    }

    /// Direct (torch-layout) evaluation of the network: loops over filters and taps.
    fn naive_forward(net: &Cnn, episode: &[f32]) -> (Vec<f32>, Vec<f32>) {
        let (s, o, p, act) = (net.shape, net.offsets, &net.params, net.activation);
        let c = s.channels;
        let h1: Vec<Vec<f32>> = (0..s.conv1_len)
            .map(|j| {
                (0..CONV1_FILTERS)
                    .map(|f| {
                        let mut z = p[o.w1 + c * CONV1_FILTERS + f];
                        for t in 0..c {
                            z += p[o.w1 + t * CONV1_FILTERS + f] * episode[j * CONV1_STRIDE + t];
                        }
                        act.value(z)
                    })
                    .collect()
            })
            .collect();
        let mut flat = Vec::new();
        for j in 0..s.conv2_len {
            for f in 0..CONV2_FILTERS {
                let mut z = p[o.b2 + f];
                for t in 0..CONV2_KERNEL {
                    for ch in 0..CONV1_FILTERS {
                        z += p[o.w2 + (t * CONV1_FILTERS + ch) * CONV2_FILTERS + f]
                            * h1[j * CONV2_STRIDE + t][ch];
                    }
                }
                flat.push(act.value(z));
            }
        }
        let linear = |x: &[f32], w: usize, b: usize, out: usize, a: bool| -> Vec<f32> {
            (0..out)
                .map(|k| {
                    let mut z = p[b + k];
                    for (i, xi) in x.iter().enumerate() {
                        z += xi * p[w + i * out + k];
                    }
                    if a { act.value(z) } else { z }
                })
                .collect()
        };
        let h3 = linear(&flat, o.w3, o.b3, HIDDEN, true);
        let h4 = linear(&h3, o.w4, o.b4, HIDDEN, true);
        let logits = linear(&h4, o.w5, o.b5, s.classes, false);
        (h4, logits)
    }

    #[test]
    fn batched_forward_matches_a_direct_convolution() {
        // 72 values, 4 features: 9 first-layer positions (the last unused), 3 second-layer
        for (width, c, act) in [
            (72, 4, Activation::Tanh),
            (64, 4, Activation::Relu),
            (190, 19, Activation::Tanh),
        ] {
            let s = CnnShape::new(width, c, 3).expect("shape");
            let net = Cnn::new(s, act, 11).expect("net");
            let x = encoded(5, width, 3);
            let out = net.outputs(&x).expect("outputs");
            for i in 0..x.len() {
                let (e, l) = naive_forward(&net, x.row(i));
                let got_e = &out.embeddings[i * HIDDEN..(i + 1) * HIDDEN];
                let got_l = &out.logits[i * 3..(i + 1) * 3];
                for (a, b) in got_e.iter().chain(got_l).zip(e.iter().chain(&l)) {
                    assert!((a - b).abs() < 1e-4, "{width}/{c}: {a} vs {b}");
                }
            }
        }
    }

    /// Loss of `net` on a batch, and (with `grads`) its gradient by the hand-written pass.
    pub(super) fn loss(net: &Cnn, x: &Encoded, labels: &[u32], grads: Option<&mut [f32]>) -> f32 {
        let d = Dims::new(&net.shape);
        let mut w = Work::new(&d, x.len(), true);
        let mut win = vec![0.0; x.len() * d.used * d.c1];
        net.gather(x, 0..x.len(), d.used, &mut win);
        let idx: Vec<u32> = (0..x.len() as u32).collect();
        arrange(&win, &idx, &d, &mut w.x);
        net.forward_work(&mut w, x.len(), Parallelism::None);
        let l = softmax_cross_entropy(&w.logits, labels, d.classes, &mut w.dl);
        if let Some(g) = grads {
            net.backward_work(&mut w, g, Parallelism::None);
        }
        l
    }

    #[test]
    fn backward_pass_matches_finite_differences() {
        let s = CnnShape::new(72, 4, 3).expect("shape");
        let mut net = Cnn::new(s, Activation::Tanh, 2).expect("net");
        // larger weights than the init, so every layer's gradient is well above rounding
        for p in &mut net.params {
            *p *= 3.0;
        }
        let x = encoded(3, 72, 1);
        let labels = [0, 2, 1];
        let mut g = vec![0.0; net.offsets.total];
        loss(&net, &x, &labels, Some(&mut g));
        let o = net.offsets;
        let segments = [
            ("w1", o.w1, o.w2),
            ("w2", o.w2, o.b2),
            ("b2", o.b2, o.w3),
            ("w3", o.w3, o.b3),
            ("b3", o.b3, o.w4),
            ("w4", o.w4, o.b4),
            ("b4", o.b4, o.w5),
            ("w5", o.w5, o.b5),
            ("b5", o.b5, o.total),
        ];
        let h = 1e-2f32;
        for (name, start, end) in segments {
            let len = end - start;
            // 40 parameters spread over the segment (coprime stride), or all of a short one
            let picks: Vec<usize> = (0..len.min(40)).map(|k| start + (k * 7919) % len).collect();
            let mut biggest = 0.0f32;
            for i in picks {
                let orig = net.params[i];
                net.params[i] = orig + h;
                let up = loss(&net, &x, &labels, None);
                net.params[i] = orig - h;
                let down = loss(&net, &x, &labels, None);
                net.params[i] = orig;
                let fd = (up - down) / (2.0 * h);
                biggest = biggest.max(g[i].abs());
                assert!(
                    (fd - g[i]).abs() <= 2e-3 + 0.02 * g[i].abs(),
                    "{name}[{}]: analytic {} vs finite difference {fd}",
                    i - start,
                    g[i]
                );
            }
            assert!(
                biggest > 1e-3,
                "{name}: gradients all near zero ({biggest})"
            );
        }
    }

    #[test]
    fn same_seed_same_weights_and_training_learns_a_separable_task() {
        let s = CnnShape::new(40, 4, 2).expect("shape");
        let a = Cnn::new(s, Activation::Relu, 7).expect("net");
        let b = Cnn::new(s, Activation::Relu, 7).expect("net");
        let c = Cnn::new(s, Activation::Relu, 8).expect("net");
        assert_eq!(a.flat_weights().ok(), b.flat_weights().ok());
        assert_ne!(a.flat_weights().ok(), c.flat_weights().ok());
        // two classes: sign of the inputs
        let n = 40;
        let data: Vec<f32> = (0..n * 40)
            .map(|i| if (i / 40) % 2 == 0 { 1.0 } else { -1.0 } * (1.0 + (i % 7) as f32 * 0.1))
            .collect();
        let x = Encoded {
            width: 40,
            data,
            episodes: (0..n as u32).collect(),
        };
        let labels: Vec<u32> = (0..n as u32).map(|i| i % 2).collect();
        let cfg = TrainConfig {
            epochs: 30,
            batch_size: 10,
            shuffle: true,
            adam: AdamConfig::default(),
            until_loss: None,
        };
        for act in [Activation::Tanh, Activation::Relu] {
            let mut net = Cnn::new(s, act, 3).expect("net");
            let trace = net.train(&x, &labels, &cfg, 3, |_, _| {}).expect("train");
            assert!(trace[29] < trace[0] * 0.5, "{act:?}: {trace:?}");
            assert_eq!(net.predict(&x).expect("predict"), labels);
        }
    }

    #[test]
    fn training_until_a_loss_ends_after_the_first_epoch_that_reaches_it() {
        let s = CnnShape::new(190, 19, 2).expect("shape");
        let x = encoded(40, 190, 0);
        let labels: Vec<u32> = (0..40).map(|i| u32::from(i >= 20)).collect();
        let run = |until_loss: Option<f32>| {
            let cfg = TrainConfig {
                epochs: 40,
                batch_size: 10,
                shuffle: true,
                until_loss,
                ..TrainConfig::default()
            };
            let mut net = Cnn::new(s, Activation::Tanh, 2).expect("net");
            let trace = net.train(&x, &labels, &cfg, 2, |_, _| {}).expect("train");
            (trace, net.flat_weights().expect("weights"))
        };
        let (full, _) = run(None);
        assert_eq!(full.len(), 40);
        // a target that epoch k (a new lowest loss, k >= 5) is the first to reach
        let k = (5..40)
            .find(|&k| full[..k].iter().all(|&l| l > full[k]))
            .expect("the loss falls");
        let (short, weights) = run(Some(full[k]));
        assert_eq!(
            short,
            full[..=k],
            "the early stop must be the full run's prefix"
        );
        let cfg_k = TrainConfig {
            epochs: k + 1,
            batch_size: 10,
            shuffle: true,
            ..TrainConfig::default()
        };
        let mut net = Cnn::new(s, Activation::Tanh, 2).expect("net");
        net.train(&x, &labels, &cfg_k, 2, |_, _| {}).expect("train");
        assert_eq!(net.flat_weights().expect("weights"), weights);
    }

    #[test]
    fn one_thread_and_two_threads_train_to_the_same_bytes() {
        let s = CnnShape::new(190, 19, 2).expect("shape");
        let n = 100;
        let x = encoded(n, 190, 0);
        let labels: Vec<u32> = (0..n as u32).map(|i| u32::from(i >= 50)).collect();
        let cfg = TrainConfig {
            epochs: 3,
            ..TrainConfig::default()
        };
        let train = |threads: usize| {
            with_threads(threads, || {
                let mut net = Cnn::new(s, Activation::Tanh, 5).expect("net");
                net.train(&x, &labels, &cfg, 5, |_, _| {}).expect("train");
                let out = net.outputs(&x).expect("outputs");
                (net.flat_weights().expect("weights"), out)
            })
            .expect("pool")
        };
        assert_eq!(train(1), train(2));
    }
}
