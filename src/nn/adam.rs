//! Adam without weight decay, as `torch.optim.Adam` computes it, with its state.

use super::Parallelism;
use super::par::{piece_len, pieces};

/// Moments below this are flushed to zero: moments of parameters whose gradient stays zero
/// (dead ReLU units) decay geometrically into subnormal floats, ~100x slower on x86, while
/// their contribution is below 1e-30 anyway.
const TINY: f32 = 1e-30;

/// Adam's hyperparameters; the default is torch's (lr 1e-3, betas 0.9 and 0.999, eps 1e-8).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay.
    pub beta1: f64,
    /// Second-moment decay.
    pub beta2: f64,
    /// Added to the root of the second moment.
    pub eps: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

/// Constants of step `t`: torch's `step_size = lr / (1 - beta1^t)` and
/// `1 / sqrt(1 - beta2^t)`, computed in f64 as torch computes them in Python floats.
#[derive(Debug, Clone, Copy)]
struct Step {
    beta1: f32,
    beta2: f32,
    step_size: f32,
    inv_bc2: f32,
    eps: f32,
}

impl Step {
    fn new(c: &AdamConfig, t: u64) -> Self {
        let t = i32::try_from(t).unwrap_or(i32::MAX);
        let bc1 = 1.0 - c.beta1.powi(t);
        let bc2_sqrt = (1.0 - c.beta2.powi(t)).sqrt();
        Self {
            beta1: c.beta1 as f32,
            beta2: c.beta2 as f32,
            step_size: (c.lr / bc1) as f32,
            inv_bc2: (1.0 / bc2_sqrt) as f32,
            eps: c.eps as f32,
        }
    }
}

#[inline(always)]
fn adam_kernel(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], s: Step) {
    let (b1, b2) = (s.beta1, s.beta2);
    for (((p, &g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
        let nm = b1 * *m + (1.0 - b1) * g;
        let nv = b2 * *v + (1.0 - b2) * g * g;
        *m = if nm.abs() < TINY { 0.0 } else { nm };
        *v = if nv < TINY { 0.0 } else { nv };
        *p -= s.step_size * *m / (v.sqrt() * s.inv_bc2 + s.eps);
    }
}

simd_dispatch!(
    /// One Adam update of parameters `p` with gradients `g` and moments `m`, `v`.
    fn adam_update(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], s: Step) => adam_kernel
);

/// [`adam_update`] split over the pool's threads (same result: element-wise).
fn par_adam(p: &mut [f32], g: &[f32], m: &mut [f32], v: &mut [f32], s: Step, par: Parallelism) {
    use rayon::prelude::*;
    let n = pieces(par, p.len());
    if n < 2 {
        return adam_update(p, g, m, v, s);
    }
    let len = piece_len(p.len(), n, 1);
    p.par_chunks_mut(len)
        .zip(g.par_chunks(len))
        .zip(m.par_chunks_mut(len))
        .zip(v.par_chunks_mut(len))
        .for_each(|(((p, g), m), v)| adam_update(p, g, m, v, s));
}

/// Adam's state for a list of parameter tensors: the step count and both moments of every
/// tensor (saved with a policy so that training can resume).
#[derive(Debug, Clone, PartialEq)]
pub struct Adam {
    /// The hyperparameters.
    pub config: AdamConfig,
    /// Steps taken.
    pub t: u64,
    /// First moments, one vector per parameter tensor.
    pub m: Vec<Vec<f32>>,
    /// Second moments.
    pub v: Vec<Vec<f32>>,
}

impl Adam {
    /// Zero moments for tensors of these lengths.
    pub fn new(config: AdamConfig, lens: impl IntoIterator<Item = usize>) -> Self {
        let zeros: Vec<Vec<f32>> = lens.into_iter().map(|n| vec![0.0; n]).collect();
        Self::restore(config, 0, zeros.clone(), zeros)
    }

    /// A state saved earlier.
    pub fn restore(config: AdamConfig, t: u64, m: Vec<Vec<f32>>, v: Vec<Vec<f32>>) -> Self {
        Self { config, t, m, v }
    }

    /// One step: every tensor of `params` moves against its gradient in `grads`.
    ///
    /// # Panics
    /// When `params` and `grads` do not have the moments' shapes (the tensors' count and
    /// lengths the optimiser was made for): a network and its optimiser out of step is a bug,
    /// and updating part of a tensor would hide it.
    pub fn step<P, G>(&mut self, params: &mut [P], grads: &[G], par: Parallelism)
    where
        P: AsMut<[f32]>,
        G: AsRef<[f32]>,
    {
        assert!(
            params.len() == self.m.len() && grads.len() == self.m.len(),
            "Adam: {} parameter and {} gradient tensors for {} moments",
            params.len(),
            grads.len(),
            self.m.len()
        );
        self.t += 1;
        let s = Step::new(&self.config, self.t);
        for (((p, g), m), v) in params
            .iter_mut()
            .zip(grads)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            let (p, g) = (p.as_mut(), g.as_ref());
            assert!(
                p.len() == m.len() && g.len() == m.len(),
                "Adam: a tensor of {} parameters and {} gradients for {} moments",
                p.len(),
                g.len(),
                m.len()
            );
            par_adam(p, g, m, v, s, par);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[should_panic(expected = "a tensor of 2 parameters and 3 gradients for 3 moments")]
    fn a_tensor_shorter_than_its_moments_is_a_bug_not_a_partial_update() {
        let mut adam = Adam::new(AdamConfig::default(), [3]);
        let mut params = [vec![1.0f32, 2.0]];
        adam.step(&mut params, &[vec![0.1f32; 3]], Parallelism::None);
    }

    #[test]
    #[should_panic(expected = "1 parameter and 1 gradient tensors for 2 moments")]
    fn a_missing_tensor_is_a_bug() {
        let mut adam = Adam::new(AdamConfig::default(), [1, 1]);
        adam.step(&mut [vec![1.0f32]], &[vec![0.1f32]], Parallelism::None);
    }
}
