//! Training: the [`TrainConfig`] and the epoch and batch loop of [`Cnn::train`] (Adam on the
//! mean cross-entropy, with seeded shuffling and an optional early stop).

use rand::{SeedableRng, seq::SliceRandom};
use rand_chacha::ChaCha8Rng;

use super::backward::softmax_cross_entropy;
use super::shape::Dims;
use super::work::{Work, arrange};
use super::{Cnn, CnnError};
use crate::dataset::encode::Encoded;
use crate::nn::{Adam, AdamConfig, pool_parallelism};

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

impl TrainConfig {
    /// The epoch and batch loop every classifier trains by: for each epoch, the episodes
    /// `0..n` in order or shuffled (seeded by `seed`), cut into whole batches (the last
    /// partial one dropped), each batch's indices given to `batch_step`, which trains on
    /// them and returns their mean loss; `on_epoch(epoch, mean loss)` after each epoch.
    /// Refuses, before any batch, labels that are not one per episode each below `classes`,
    /// and fewer episodes than one batch.
    /// Returns each epoch's mean loss (fewer than `epochs` when `until_loss` ended it).
    pub(crate) fn run_epochs(
        &self,
        (labels, classes, n): (&[u32], usize, usize),
        seed: u64,
        mut on_epoch: impl FnMut(usize, f32),
        mut batch_step: impl FnMut(&[u32]) -> f32,
    ) -> Result<Vec<f32>, CnnError> {
        if labels.len() != n || labels.iter().any(|&t| t as usize >= classes) {
            return Err(CnnError::Data(format!(
                "{n} episodes with {} labels, each below {classes}",
                labels.len()
            )));
        }
        let bs = self.batch_size.max(1);
        let batches = n / bs;
        if batches == 0 {
            return Err(CnnError::Data(format!(
                "{n} training episodes, fewer than one batch of {bs}"
            )));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5348_5546_464c_4521);
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut trace = Vec::with_capacity(self.epochs);
        for epoch in 0..self.epochs {
            if self.shuffle {
                order.shuffle(&mut rng);
            }
            let sum: f32 = order.chunks_exact(bs).map(&mut batch_step).sum();
            let mean = sum / batches as f32;
            trace.push(mean);
            on_epoch(epoch, mean);
            if self.stops_at(mean) {
                break;
            }
        }
        Ok(trace)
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
    /// Trains with Adam (no weight decay) and mean cross-entropy on `labels` (class indices),
    /// calling `on_epoch(epoch, mean loss)` after each epoch; `seed` drives shuffling only.
    /// Returns each epoch's mean loss (fewer than `cfg.epochs` when `cfg.until_loss` ended it).
    pub fn train(
        &mut self,
        x: &Encoded,
        labels: &[u32],
        cfg: &TrainConfig,
        seed: u64,
        on_epoch: impl FnMut(usize, f32),
    ) -> Result<Vec<f32>, CnnError> {
        self.check_width(x)?;
        let n = x.len();
        let bs = cfg.batch_size.max(1);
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
        let classes = self.shape.classes;
        cfg.run_epochs((labels, classes, n), seed, on_epoch, |idx| {
            arrange(&windows, idx, &d, &mut work.x);
            for (t, &i) in batch_labels.iter_mut().zip(idx) {
                *t = labels[i as usize];
            }
            self.forward_work(&mut work, bs, par);
            let loss = softmax_cross_entropy(&work.logits, &batch_labels, d.classes, &mut work.dl);
            self.backward_work(&mut work, &mut grads, par);
            adam.step(std::slice::from_mut(&mut self.params), &[&grads[..]], par);
            loss
        })
    }
}
