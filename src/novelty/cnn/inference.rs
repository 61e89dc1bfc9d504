//! Inference without gradients: the input windows as a tensor, the forward pass on
//! tensors, and the embeddings, logits and predicted classes of whole data sets.

use candle_core::{Device, Tensor};

use super::shape::{Dims, HIDDEN};
use super::work::{Work, arrange};
use super::{Cnn, CnnError};
use crate::dataset::encode::Encoded;
use crate::nn::pool_parallelism;

/// Per-episode outputs of the network.
#[derive(Debug, Clone, PartialEq)]
pub struct Outputs {
    /// `n * 64` embedding values (output of the last hidden layer).
    pub embeddings: Vec<f32>,
    /// `n * classes` logits.
    pub logits: Vec<f32>,
}

impl Cnn {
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

    /// Embeddings and logits of every episode of `x` (in chunks, without gradients); the
    /// logits of the real classes only (no pretext classes).
    pub fn outputs(&self, x: &Encoded) -> Result<Outputs, CnnError> {
        const CHUNK: usize = 512;
        self.check_width(x)?;
        let d = Dims::new(&self.shape);
        let n = x.len();
        let mut embeddings = Vec::with_capacity(n * HIDDEN);
        let real = self.real_classes();
        let mut logits = Vec::with_capacity(n * real);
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
            for row in work.logits[..b * d.classes].chunks_exact(d.classes) {
                logits.extend_from_slice(&row[..real]);
            }
            start = end;
        }
        Ok(Outputs { embeddings, logits })
    }

    /// Predicted real class of each episode (argmax of the logits; ties to the lowest).
    pub fn predict(&self, x: &Encoded) -> Result<Vec<u32>, CnnError> {
        let out = self.outputs(x)?;
        Ok(argmax_rows(&out.logits, self.real_classes()))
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
