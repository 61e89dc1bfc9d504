//! The 1D-CNN classifier (candle): Conv1d(1 -> 256, kernel c, stride 8) -> act ->
//! Conv1d(256 -> 128, kernel 4, stride 2) -> act -> flatten -> Linear 64 -> act ->
//! Linear 64 -> act (the embedding) -> Linear classes.
//!
//! Both convolutions are computed as matrix products over their input windows (im2col):
//! the windows of the first layer are fixed per episode and gathered once; for the second
//! (kernel 4 = 2 x stride 2) the first layer's output is viewed as pairs of positions and
//! window j is pairs j and j + 1 side by side, so no gather is needed. This is the same function as torch's `Conv1d`
//! (weights stored as `[window position, input channel] x output channel`, a permutation of
//! torch's layout) and several times faster on the CPU for these tiny inputs.
//!
//! Weights are drawn from a ChaCha RNG with torch's default bounds (uniform in
//! +-1/sqrt(fan_in) for weights and biases), because candle's CPU RNG cannot be seeded:
//! the same seed gives the same numbers.

use candle_core::{D, DType, Device, Tensor, Var};
use candle_nn::optim::{AdamW, Optimizer, ParamsAdamW};
use rand::{Rng, SeedableRng, seq::SliceRandom};
use rand_chacha::ChaCha8Rng;

use super::encode::Encoded;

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
// The pair view of the second convolution needs kernel = 2 x stride.
const _: () = assert!(CONV2_KERNEL == 2 * CONV2_STRIDE);

/// Width of both hidden linear layers; the second one's output is the embedding.
pub const HIDDEN: usize = 64;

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

/// Hidden-layer activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// tanh (the reference notebooks).
    Tanh,
    /// ReLU (the paper's text).
    Relu,
}

impl Activation {
    fn apply(self, t: &Tensor) -> candle_core::Result<Tensor> {
        match self {
            Activation::Tanh => t.contiguous()?.apply_op1(FastTanh),
            Activation::Relu => t.relu(),
        }
    }
}

/// tanh as a custom op: `1 - 2 / (exp(2x) + 1)` with f32 `exp`, several times faster than
/// the libm `tanhf` candle calls per element; backward `grad * (1 - y^2)`.
struct FastTanh;

impl candle_core::CustomOp1 for FastTanh {
    fn name(&self) -> &'static str {
        "fast-tanh"
    }

    fn cpu_fwd(
        &self,
        storage: &candle_core::CpuStorage,
        layout: &candle_core::Layout,
    ) -> candle_core::Result<(candle_core::CpuStorage, candle_core::Shape)> {
        let candle_core::CpuStorage::F32(data) = storage else {
            candle_core::bail!("fast-tanh expects f32")
        };
        let Some((start, end)) = layout.contiguous_offsets() else {
            candle_core::bail!("fast-tanh expects a contiguous input")
        };
        let out: Vec<f32> = data[start..end]
            .iter()
            .map(|&x| 1.0 - 2.0 / ((2.0 * x).exp() + 1.0))
            .collect();
        Ok((candle_core::CpuStorage::F32(out), layout.shape().clone()))
    }

    fn bwd(
        &self,
        _arg: &Tensor,
        res: &Tensor,
        grad_res: &Tensor,
    ) -> candle_core::Result<Option<Tensor>> {
        Ok(Some((grad_res * res.sqr()?.affine(-1.0, 1.0)?)?))
    }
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

/// The classifier with its trainable variables.
pub struct Cnn {
    /// Layer sizes.
    pub shape: CnnShape,
    /// Hidden activation.
    pub activation: Activation,
    vars: Vec<Var>,
    device: Device,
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
    /// Adam learning rate.
    pub learning_rate: f64,
}

impl Default for TrainConfig {
    /// The reference: 500 epochs, batches of 100 in order, lr 1e-3.
    fn default() -> Self {
        Self {
            epochs: 500,
            batch_size: 100,
            shuffle: false,
            learning_rate: 1e-3,
        }
    }
}

fn uniform_var(
    rng: &mut ChaCha8Rng,
    shape: &[usize],
    fan_in: usize,
    device: &Device,
) -> Result<Var, CnnError> {
    let bound = 1.0 / (fan_in as f32).sqrt();
    let n: usize = shape.iter().product();
    let data: Vec<f32> = (0..n).map(|_| rng.random_range(-bound..bound)).collect();
    Ok(Var::from_vec(data, shape, device)?)
}

impl Cnn {
    /// A freshly initialised network; weights depend only on `seed`.
    pub fn new(shape: CnnShape, activation: Activation, seed: u64) -> Result<Self, CnnError> {
        let device = Device::Cpu;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let c = shape.channels;
        let k2 = CONV2_KERNEL * CONV1_FILTERS;
        let flat = shape.conv2_len * CONV2_FILTERS;
        let layers: [(usize, usize); 5] = [
            (c, CONV1_FILTERS),
            (k2, CONV2_FILTERS),
            (flat, HIDDEN),
            (HIDDEN, HIDDEN),
            (HIDDEN, shape.classes),
        ];
        // The first convolution carries its bias as the last row of its matrix (its windows
        // end with a constant 1); the second is split into the halves W2a, W2b of its
        // kernel plus a (1, 128) bias row; both spare candle's slow broadcast-sum backward.
        let mut vars = Vec::with_capacity(10);
        vars.push(uniform_var(&mut rng, &[c + 1, CONV1_FILTERS], c, &device)?);
        let half = k2 / 2;
        vars.push(uniform_var(&mut rng, &[half, CONV2_FILTERS], k2, &device)?);
        vars.push(uniform_var(&mut rng, &[half, CONV2_FILTERS], k2, &device)?);
        vars.push(uniform_var(&mut rng, &[1, CONV2_FILTERS], k2, &device)?);
        for &(fan_in, out) in &layers[2..] {
            vars.push(uniform_var(&mut rng, &[fan_in, out], fan_in, &device)?);
            vars.push(uniform_var(&mut rng, &[out], fan_in, &device)?);
        }
        Ok(Self {
            shape,
            activation,
            vars,
            device,
        })
    }

    /// The trainable variables: the first convolution's matrix (bias as last row), the
    /// second's two kernel halves and bias row, then weight and bias of the three linear layers.
    pub fn vars(&self) -> &[Var] {
        &self.vars
    }

    /// The first layer's input windows of all episodes, each followed by a constant 1 (the
    /// bias input): a tensor (n, conv1_len, c + 1).
    pub fn windows(&self, x: &Encoded) -> Result<Tensor, CnnError> {
        let s = self.shape;
        if x.width != s.input_len {
            return Err(CnnError::Data(format!(
                "episodes have {} values, the network expects {}",
                x.width, s.input_len
            )));
        }
        let mut data = Vec::with_capacity(x.len() * s.conv1_len * (s.channels + 1));
        for i in 0..x.len() {
            let row = x.row(i);
            for j in 0..s.conv1_len {
                let start = j * CONV1_STRIDE;
                data.extend_from_slice(&row[start..start + s.channels]);
                data.push(1.0);
            }
        }
        Ok(Tensor::from_vec(
            data,
            (x.len(), s.conv1_len, s.channels + 1),
            &self.device,
        )?)
    }

    /// Fully connected layer `layer` (0-2: the three linear layers after the convolutions).
    fn linear(&self, layer: usize, x: &Tensor) -> candle_core::Result<Tensor> {
        x.matmul(self.vars[4 + 2 * layer].as_tensor())?
            .broadcast_add(self.vars[5 + 2 * layer].as_tensor())
    }

    /// Forward pass on windows (b, conv1_len, c): (embedding (b, 64), logits (b, classes)).
    pub fn forward(&self, windows: &Tensor) -> Result<(Tensor, Tensor), CnnError> {
        let s = self.shape;
        let act = self.activation;
        let b = windows.dim(0)?;
        let x = windows.reshape((b * s.conv1_len, s.channels + 1))?;
        let h1 = act.apply(&x.matmul(self.vars[0].as_tensor())?)?;
        let h1 = h1.reshape((b, s.conv1_len, CONV1_FILTERS))?;
        // pairs of positions (2i, 2i + 1): (b * (conv2_len + 1), 2 * 256); window j is pairs
        // j and j + 1, so conv2 = pairs[j] W2a + pairs[j + 1] W2b (two products on the
        // whole pair tensor, then shifted views: no window copies)
        let npairs = s.conv2_len + 1;
        let used = CONV2_STRIDE * npairs;
        let h1 = if used == s.conv1_len {
            h1
        } else {
            h1.narrow(1, 0, used)?
        };
        let pairs = h1.reshape((b * npairs, CONV2_STRIDE * CONV1_FILTERS))?;
        let q = pairs
            .matmul(self.vars[1].as_tensor())?
            .reshape((b, npairs, CONV2_FILTERS))?;
        let r = pairs
            .matmul(self.vars[2].as_tensor())?
            .reshape((b, npairs, CONV2_FILTERS))?;
        let ones = Tensor::ones((b * s.conv2_len, 1), DType::F32, &self.device)?;
        let bias = ones.matmul(self.vars[3].as_tensor())?;
        let pre = (q
            .narrow(1, 0, s.conv2_len)?
            .reshape((b * s.conv2_len, CONV2_FILTERS))?
            + r.narrow(1, 1, s.conv2_len)?
                .reshape((b * s.conv2_len, CONV2_FILTERS))?)?;
        let h2 = act.apply(&(pre + bias)?)?;
        let flat = h2.reshape((b, s.conv2_len * CONV2_FILTERS))?;
        let h3 = act.apply(&self.linear(0, &flat)?)?;
        let emb = act.apply(&self.linear(1, &h3)?)?;
        let logits = self.linear(2, &emb)?;
        Ok((emb, logits))
    }

    /// Trains with Adam (no weight decay) and mean cross-entropy on `labels` (class indices),
    /// calling `on_epoch(epoch, mean loss)` after each epoch; `seed` drives shuffling only.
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
        let windows = self.windows(x)?;
        let targets = Tensor::from_slice(labels, n, &self.device)?;
        let mut opt = AdamW::new(
            self.vars.clone(),
            ParamsAdamW {
                lr: cfg.learning_rate,
                beta1: 0.9,
                beta2: 0.999,
                eps: 1e-8,
                weight_decay: 0.0,
            },
        )?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5348_5546_464c_4521);
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut trace = Vec::with_capacity(cfg.epochs);
        for epoch in 0..cfg.epochs {
            if cfg.shuffle {
                order.shuffle(&mut rng);
            }
            let mut loss_sum = 0.0f32;
            for k in 0..batches {
                let (xb, tb) = if cfg.shuffle {
                    let idx = Tensor::from_slice(&order[k * bs..(k + 1) * bs], bs, &self.device)?;
                    (
                        windows.index_select(&idx, 0)?,
                        targets.index_select(&idx, 0)?,
                    )
                } else {
                    (
                        windows.narrow(0, k * bs, bs)?,
                        targets.narrow(0, k * bs, bs)?,
                    )
                };
                let (_, logits) = self.forward(&xb)?;
                let loss = candle_nn::loss::cross_entropy(&logits, &tb)?;
                opt.backward_step(&loss)?;
                loss_sum += loss.to_scalar::<f32>()?;
            }
            let mean = loss_sum / batches as f32;
            trace.push(mean);
            on_epoch(epoch, mean);
        }
        Ok(trace)
    }

    /// Embeddings and logits of every episode of `x` (in chunks, without gradients).
    pub fn outputs(&self, x: &Encoded) -> Result<Outputs, CnnError> {
        const CHUNK: usize = 512;
        let mut embeddings = Vec::with_capacity(x.len() * HIDDEN);
        let mut logits = Vec::with_capacity(x.len() * self.shape.classes);
        let mut start = 0;
        while start < x.len() {
            let end = (start + CHUNK).min(x.len());
            let w = self.windows(&x.slice(start..end))?;
            let (e, l) = self.forward(&w)?;
            embeddings.extend(e.detach().flatten_all()?.to_vec1::<f32>()?);
            logits.extend(l.detach().flatten_all()?.to_vec1::<f32>()?);
            start = end;
        }
        Ok(Outputs { embeddings, logits })
    }

    /// Predicted class index of each episode (argmax of the logits; ties to the lowest).
    pub fn predict(&self, x: &Encoded) -> Result<Vec<u32>, CnnError> {
        let out = self.outputs(x)?;
        Ok(argmax_rows(&out.logits, self.shape.classes))
    }

    /// Softmax probabilities from `(n, classes)` logits (for tests and callers).
    pub fn softmax(logits: &Tensor) -> Result<Tensor, CnnError> {
        Ok(candle_nn::ops::softmax(logits, D::Minus1)?)
    }

    /// The values of all variables, flattened in layer order (to compare two networks).
    pub fn flat_weights(&self) -> Result<Vec<f32>, CnnError> {
        let mut out = Vec::new();
        for v in &self.vars {
            out.extend(
                v.as_tensor()
                    .to_dtype(DType::F32)?
                    .flatten_all()?
                    .to_vec1::<f32>()?,
            );
        }
        Ok(out)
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

/// Runs `f` on a dedicated rayon pool of `threads` threads (0 = all cores), so that
/// candle's matrix products use exactly that many threads.
pub fn with_threads<R: Send>(
    threads: usize,
    f: impl FnOnce() -> R + Send,
) -> Result<R, rayon::ThreadPoolBuildError> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()?;
    Ok(pool.install(f))
}

#[cfg(test)]
mod tests {
    use super::*;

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
            learning_rate: 1e-3,
        };
        let mut net = Cnn::new(s, Activation::Tanh, 3).expect("net");
        let trace = net.train(&x, &labels, &cfg, 3, |_, _| {}).expect("train");
        assert!(trace[29] < trace[0] * 0.5, "{trace:?}");
        assert_eq!(net.predict(&x).expect("predict"), labels);
    }

    #[test]
    fn one_thread_and_two_threads_train_to_the_same_bytes() {
        let s = CnnShape::new(190, 19, 2).expect("shape");
        let n = 100;
        let data: Vec<f32> = (0..n * 190)
            .map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0)
            .collect();
        let x = Encoded {
            width: 190,
            data,
            episodes: (0..n as u32).collect(),
        };
        let labels: Vec<u32> = (0..n as u32).map(|i| u32::from(i >= 50)).collect();
        let cfg = TrainConfig {
            epochs: 3,
            ..TrainConfig::default()
        };
        let train = |threads: usize| {
            with_threads(threads, || {
                let mut net = Cnn::new(s, Activation::Tanh, 5).expect("net");
                net.train(&x, &labels, &cfg, 5, |_, _| {}).expect("train");
                net.flat_weights().expect("weights")
            })
            .expect("pool")
        };
        assert_eq!(train(1), train(2));
    }
}
