//! The recurrent encoder (the paper's future work: the CNN "involves padding the data ... a
//! recurrent approach that could consume variable-sized inputs"): a GRU over an episode's
//! attempts, one step per attempt, of the episode's true length; its last state is the
//! embedding, and a linear head gives the logits, trained with the CNN's objective (mean
//! cross-entropy, Adam, the same [`TrainConfig`]).
//!
//! torch's GRU (gates r, z, n in that order; `n = tanh(W_in x + b_in + r * (W_hn h + b_hn))`,
//! `h' = (1 - z) * n + z * h`), hidden size [`HIDDEN`] so the embeddings have the CNN's width,
//! every weight and bias drawn uniform in +-1/sqrt(HIDDEN) from a ChaCha RNG as torch does.
//! An episode's true length is its rows less the padding (`encode` repeats the last attempt
//! to [`EPISODE_ROWS`] rows): the trailing rows equal to the row before them. Forward and
//! backward are written by hand (backpropagation through time) and checked against candle's
//! autograd (`gru::oracle`); one training runs on one thread, so its result is the same on
//! any machine.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::cnn::{CnnError, HIDDEN, Outputs, TrainConfig, argmax_rows, softmax_cross_entropy};
use crate::dataset::encode::{EPISODE_ROWS, Encoded};
use crate::nn::{Adam, Parallelism, torch_uniform};

const H: usize = HIDDEN;
const G: usize = 3 * HIDDEN;

/// Where each parameter tensor starts in the flat vector.
#[derive(Debug, Clone, Copy)]
struct Layout {
    /// Input weights `[channels, 3H]`, then their bias `[3H]`.
    wi: usize,
    bi: usize,
    /// Recurrent weights `[H, 3H]`, then their bias `[3H]`.
    wh: usize,
    bh: usize,
    /// Head weights `[H, classes]`, then its bias `[classes]`.
    wo: usize,
    bo: usize,
    total: usize,
}

impl Layout {
    fn new(channels: usize, classes: usize) -> Self {
        let bi = channels * G;
        let wh = bi + G;
        let bh = wh + H * G;
        let wo = bh + G;
        let bo = wo + H * classes;
        Self {
            wi: 0,
            bi,
            wh,
            bh,
            wo,
            bo,
            total: bo + classes,
        }
    }
}

/// The recurrent classifier with its trainable parameters.
pub struct Gru {
    /// Features per attempt (the input of one step).
    pub channels: usize,
    /// The head's classes, pretext classes included.
    pub classes: usize,
    params: Vec<f32>,
    layout: Layout,
    /// The head's last columns that are pretext classes (see [`crate::novelty::pretext`]).
    pretext: usize,
}

/// One step's values the backward pass needs, per episode of the batch.
struct StepCache {
    h_prev: Vec<f32>,
    r: Vec<f32>,
    z: Vec<f32>,
    n: Vec<f32>,
    /// `W_hn h + b_hn`.
    hn: Vec<f32>,
}

/// A batch's forward pass: every step's cache, the episodes' lengths, the embeddings and
/// the logits.
struct Pass {
    steps: Vec<StepCache>,
    lengths: Vec<usize>,
    h: Vec<f32>,
    logits: Vec<f32>,
}

fn sigmoid(v: f32) -> f32 {
    1.0 / (1.0 + (-v).exp())
}

/// `out += a * row`.
fn axpy(a: f32, row: &[f32], out: &mut [f32]) {
    for (o, r) in out.iter_mut().zip(row) {
        *o += a * r;
    }
}

/// The true length of an episode of `rows` rows of `c` features: without the trailing rows
/// equal to the row before them (the padding), at least 1.
pub fn true_length(episode: &[f32], c: usize) -> usize {
    let rows = episode.len() / c.max(1);
    let row = |i: usize| &episode[i * c..(i + 1) * c];
    let mut len = rows;
    while len > 1 && row(len - 1) == row(len - 2) {
        len -= 1;
    }
    len
}

impl Gru {
    /// A freshly initialised network for episodes of `channels` features per attempt;
    /// weights depend only on `seed`.
    pub fn new(channels: usize, classes: usize, seed: u64) -> Result<Self, CnnError> {
        if channels == 0 || classes == 0 {
            return Err(CnnError::Data(format!(
                "a GRU needs features and classes ({channels} features, {classes} classes)"
            )));
        }
        let layout = Layout::new(channels, classes);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut params = Vec::with_capacity(layout.total);
        torch_uniform(&mut rng, layout.total, H, &mut params);
        Ok(Self {
            channels,
            classes,
            params,
            layout,
            pretext: 0,
        })
    }

    /// This network with the head's last `pretext` columns made pretext classes (hidden
    /// from the outputs; at least one real class must remain).
    pub fn with_pretext(mut self, pretext: usize) -> Result<Self, CnnError> {
        if pretext >= self.classes {
            return Err(CnnError::Data(format!(
                "{pretext} pretext classes leave none of the head's {} for a real class",
                self.classes
            )));
        }
        self.pretext = pretext;
        Ok(self)
    }

    /// The head's pretext classes.
    pub fn pretext(&self) -> usize {
        self.pretext
    }

    /// The real classes the outputs show.
    pub fn real_classes(&self) -> usize {
        self.classes - self.pretext
    }

    /// This network with one more class: the recurrent weights and the real classes' head
    /// columns kept, pretext columns dropped, one column (and bias) drawn from `seed`.
    pub fn with_one_more_class(&self, seed: u64) -> Result<Self, CnnError> {
        let kept = self.real_classes();
        let layout = Layout::new(self.channels, kept + 1);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut fresh = Vec::with_capacity(H + 1);
        torch_uniform(&mut rng, H + 1, H, &mut fresh);
        let old = self.layout;
        let mut params = self.params[..old.wo].to_vec();
        for (h, row) in self.params[old.wo..old.bo]
            .chunks_exact(self.classes)
            .enumerate()
        {
            params.extend_from_slice(&row[..kept]);
            params.push(fresh[h]);
        }
        params.extend_from_slice(&self.params[old.bo..old.bo + kept]);
        params.push(fresh[H]);
        debug_assert_eq!(params.len(), layout.total);
        Ok(Self {
            channels: self.channels,
            classes: kept + 1,
            params,
            layout,
            pretext: 0,
        })
    }

    /// The values of all parameters, flattened (to compare two networks).
    pub fn flat_weights(&self) -> Vec<f32> {
        self.params.clone()
    }

    fn check_width(&self, x: &Encoded) -> Result<(), CnnError> {
        if x.width != EPISODE_ROWS * self.channels {
            return Err(CnnError::Data(format!(
                "episodes have {} values, the network expects {} ({EPISODE_ROWS} attempts of {})",
                x.width,
                EPISODE_ROWS * self.channels,
                self.channels
            )));
        }
        Ok(())
    }

    /// One GRU step for the episodes still running (`active`); the others keep their state.
    fn step(&self, xs: &[&[f32]], t: usize, active: &[bool], h: &[f32]) -> (StepCache, Vec<f32>) {
        let (c, l, p) = (self.channels, self.layout, &self.params);
        let b = xs.len();
        let mut cache = StepCache {
            h_prev: h.to_vec(),
            r: vec![0.0; b * H],
            z: vec![0.0; b * H],
            n: vec![0.0; b * H],
            hn: vec![0.0; b * H],
        };
        let mut out = h.to_vec();
        let (mut gx, mut gh) = (vec![0.0; G], vec![0.0; G]);
        for e in (0..b).filter(|&e| active[e]) {
            let x = &xs[e][t * c..(t + 1) * c];
            gx.copy_from_slice(&p[l.bi..l.bi + G]);
            for (k, &v) in x.iter().enumerate() {
                axpy(v, &p[l.wi + k * G..l.wi + (k + 1) * G], &mut gx);
            }
            gh.copy_from_slice(&p[l.bh..l.bh + G]);
            for (k, &v) in h[e * H..(e + 1) * H].iter().enumerate() {
                axpy(v, &p[l.wh + k * G..l.wh + (k + 1) * G], &mut gh);
            }
            for j in 0..H {
                let r = sigmoid(gx[j] + gh[j]);
                let z = sigmoid(gx[H + j] + gh[H + j]);
                let hn = gh[2 * H + j];
                let n = (gx[2 * H + j] + r * hn).tanh();
                let i = e * H + j;
                out[i] = (1.0 - z) * n + z * h[i];
                (cache.r[i], cache.z[i], cache.n[i], cache.hn[i]) = (r, z, n, hn);
            }
        }
        (cache, out)
    }

    /// The forward pass of episodes `xs` (each [`EPISODE_ROWS`] rows of `channels`).
    fn forward(&self, xs: &[&[f32]]) -> Pass {
        let lengths: Vec<usize> = xs.iter().map(|x| true_length(x, self.channels)).collect();
        let mut h = vec![0.0; xs.len() * H];
        let mut steps = Vec::with_capacity(EPISODE_ROWS);
        for t in 0..EPISODE_ROWS {
            let active: Vec<bool> = lengths.iter().map(|&n| t < n).collect();
            let (cache, next) = self.step(xs, t, &active, &h);
            steps.push(cache);
            h = next;
        }
        let (l, k) = (self.layout, self.classes);
        let mut logits = Vec::with_capacity(xs.len() * k);
        for e in 0..xs.len() {
            let mut row = self.params[l.bo..l.bo + k].to_vec();
            for (j, &v) in h[e * H..(e + 1) * H].iter().enumerate() {
                axpy(v, &self.params[l.wo + j * k..l.wo + (j + 1) * k], &mut row);
            }
            logits.extend(row);
        }
        Pass {
            steps,
            lengths,
            h,
            logits,
        }
    }

    /// Gradients of every parameter (into `g`, overwritten) from the logits' gradient `dl`.
    fn backward(&self, xs: &[&[f32]], pass: &Pass, dl: &[f32], g: &mut [f32]) {
        g.fill(0.0);
        let (c, l, k, p) = (self.channels, self.layout, self.classes, &self.params);
        let b = xs.len();
        let mut dh = vec![0.0; b * H];
        for e in 0..b {
            let d = &dl[e * k..(e + 1) * k];
            axpy(1.0, d, &mut g[l.bo..l.bo + k]);
            for j in 0..H {
                axpy(
                    pass.h[e * H + j],
                    d,
                    &mut g[l.wo + j * k..l.wo + (j + 1) * k],
                );
                let w = &p[l.wo + j * k..l.wo + (j + 1) * k];
                dh[e * H + j] = w.iter().zip(d).map(|(a, b)| a * b).sum();
            }
        }
        let (mut dgx, mut dgh) = (vec![0.0; G], vec![0.0; G]);
        for t in (0..EPISODE_ROWS).rev() {
            let s = &pass.steps[t];
            for e in (0..b).filter(|&e| t < pass.lengths[e]) {
                for j in 0..H {
                    let i = e * H + j;
                    let (r, z, n, hn) = (s.r[i], s.z[i], s.n[i], s.hn[i]);
                    let d = dh[i];
                    let dn = d * (1.0 - z) * (1.0 - n * n);
                    let dz = d * (s.h_prev[i] - n) * z * (1.0 - z);
                    let dr = dn * hn * r * (1.0 - r);
                    (dgx[j], dgx[H + j], dgx[2 * H + j]) = (dr, dz, dn);
                    (dgh[j], dgh[H + j], dgh[2 * H + j]) = (dr, dz, dn * r);
                    dh[i] = d * z;
                }
                let x = &xs[e][t * c..(t + 1) * c];
                axpy(1.0, &dgx, &mut g[l.bi..l.bi + G]);
                for (q, &v) in x.iter().enumerate() {
                    axpy(v, &dgx, &mut g[l.wi + q * G..l.wi + (q + 1) * G]);
                }
                axpy(1.0, &dgh, &mut g[l.bh..l.bh + G]);
                for q in 0..H {
                    let v = s.h_prev[e * H + q];
                    axpy(v, &dgh, &mut g[l.wh + q * G..l.wh + (q + 1) * G]);
                    let w = &p[l.wh + q * G..l.wh + (q + 1) * G];
                    dh[e * H + q] += w.iter().zip(&dgh).map(|(a, b)| a * b).sum::<f32>();
                }
            }
        }
    }

    /// Embeddings (last states) and the real classes' logits of every episode of `x`.
    pub fn outputs(&self, x: &Encoded) -> Result<Outputs, CnnError> {
        self.check_width(x)?;
        let real = self.real_classes();
        let mut embeddings = Vec::with_capacity(x.len() * H);
        let mut logits = Vec::with_capacity(x.len() * real);
        for start in (0..x.len()).step_by(256) {
            let xs: Vec<&[f32]> = (start..(start + 256).min(x.len()))
                .map(|i| x.row(i))
                .collect();
            let pass = self.forward(&xs);
            embeddings.extend_from_slice(&pass.h);
            for row in pass.logits.chunks_exact(self.classes) {
                logits.extend_from_slice(&row[..real]);
            }
        }
        Ok(Outputs { embeddings, logits })
    }

    /// Predicted real class of each episode (argmax of the logits; ties to the lowest).
    pub fn predict(&self, x: &Encoded) -> Result<Vec<u32>, CnnError> {
        Ok(argmax_rows(&self.outputs(x)?.logits, self.real_classes()))
    }

    /// Trains as [`super::cnn::Cnn::train`] does (Adam on the mean cross-entropy, batches in
    /// order or shuffled by `seed`, the last partial batch dropped); each epoch's mean loss.
    pub fn train(
        &mut self,
        x: &Encoded,
        labels: &[u32],
        cfg: &TrainConfig,
        seed: u64,
        on_epoch: impl FnMut(usize, f32),
    ) -> Result<Vec<f32>, CnnError> {
        self.check_width(x)?;
        let bs = cfg.batch_size.max(1);
        let mut grads = vec![0.0; self.layout.total];
        let mut adam = Adam::new(cfg.adam, [self.layout.total]);
        let mut dl = vec![0.0; bs * self.classes];
        let classes = self.classes;
        cfg.run_epochs((labels, classes, x.len()), seed, on_epoch, |idx| {
            let xs: Vec<&[f32]> = idx.iter().map(|&i| x.row(i as usize)).collect();
            let ys: Vec<u32> = idx.iter().map(|&i| labels[i as usize]).collect();
            let pass = self.forward(&xs);
            let loss = softmax_cross_entropy(&pass.logits, &ys, classes, &mut dl);
            self.backward(&xs, &pass, &dl, &mut grads);
            adam.step(
                std::slice::from_mut(&mut self.params),
                &[&grads[..]],
                Parallelism::None,
            );
            loss
        })
    }
}

#[cfg(test)]
mod oracle;
