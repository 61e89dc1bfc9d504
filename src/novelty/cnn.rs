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

mod backward;
mod forward;
mod inference;
mod shape;
mod train;
mod work;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::dataset::encode::Encoded;
use crate::nn::torch_uniform;
pub use crate::nn::{Activation, AdamConfig, with_threads};

pub(crate) use backward::softmax_cross_entropy;
pub use inference::{Outputs, argmax_rows};
pub use shape::{
    CONV1_FILTERS, CONV1_STRIDE, CONV2_FILTERS, CONV2_KERNEL, CONV2_STRIDE, CnnShape, HIDDEN,
    conv_out_len,
};
use shape::{Offsets, WINDOW2};
pub use train::{TrainConfig, valid_loss_target};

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

/// The classifier with its trainable parameters.
pub struct Cnn {
    /// Layer sizes.
    pub shape: CnnShape,
    /// Hidden activation.
    pub activation: Activation,
    /// All parameters, laid out as [`Offsets`] says.
    params: Vec<f32>,
    offsets: Offsets,
    /// The head's last columns that are pretext classes (a one-class start, see
    /// [`crate::novelty::pretext`]): trained on, but hidden from every output.
    pretext: usize,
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
            pretext: 0,
        })
    }

    /// This network with the last `pretext` columns of its head made pretext classes: they
    /// train like any class, but [`Cnn::outputs`] and [`Cnn::predict`] leave them out, so
    /// votes and scores see only the real classes (at least one must remain).
    pub fn with_pretext(mut self, pretext: usize) -> Result<Self, CnnError> {
        if pretext >= self.shape.classes {
            return Err(CnnError::Data(format!(
                "{pretext} pretext classes leave none of the head's {} for a real class",
                self.shape.classes
            )));
        }
        self.pretext = pretext;
        Ok(self)
    }

    /// The head's pretext classes (0 unless [`Cnn::with_pretext`] made some).
    pub fn pretext(&self) -> usize {
        self.pretext
    }

    /// The real classes the outputs show: the head less its pretext classes.
    pub fn real_classes(&self) -> usize {
        self.shape.classes - self.pretext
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

    /// This network with one more class: every weight kept, the output layer grown by a
    /// column (and a bias) drawn from `seed` with torch's bounds, so the old classes'
    /// logits and the embeddings are unchanged (a curriculum's new class). Pretext columns
    /// are dropped: a second real class makes them unneeded.
    pub fn with_one_more_class(&self, seed: u64) -> Result<Self, CnnError> {
        let old = self.shape;
        let kept = self.real_classes();
        let shape = CnnShape::new(old.input_len, old.channels, kept + 1)?;
        let o = Offsets::new(&shape);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut fresh = Vec::with_capacity(HIDDEN + 1);
        torch_uniform(&mut rng, HIDDEN + 1, HIDDEN, &mut fresh);
        let w5 = self.offsets.w5;
        let mut params = self.params[..w5].to_vec();
        for (h, row) in self.params[w5..self.offsets.b5]
            .chunks_exact(old.classes)
            .enumerate()
        {
            params.extend_from_slice(&row[..kept]);
            params.push(fresh[h]);
        }
        params.extend_from_slice(&self.params[self.offsets.b5..self.offsets.b5 + kept]);
        params.push(fresh[HIDDEN]);
        debug_assert_eq!(params.len(), o.total);
        Ok(Self {
            shape,
            activation: self.activation,
            params,
            offsets: o,
            pretext: 0,
        })
    }

    /// The values of all parameters, flattened in layer order (to compare two networks).
    pub fn flat_weights(&self) -> Result<Vec<f32>, CnnError> {
        Ok(self.params.clone())
    }
}

#[cfg(test)]
mod oracle;

#[cfg(test)]
mod tests;
