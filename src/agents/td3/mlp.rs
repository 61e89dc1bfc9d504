//! The multilayer perceptron behind actor and critics: torch's `Linear` init, and forward
//! and backward passes on host vectors that skip the gradients nobody asked for.

use rand_chacha::ChaCha8Rng;

use crate::agents::error::AgentError;
use crate::nn::{
    Activation, Dense, Parallelism, act_grad, dense_backward, dense_forward, torch_uniform,
};

/// A multilayer perceptron: ReLU between layers, identity or tanh at the output.
///
/// Parameters live in host vectors (`w` row-major `[in, out]`, so `y = x w + b`).
#[derive(Debug, Clone)]
pub(crate) struct Mlp {
    pub(crate) dims: Vec<usize>,
    /// `w0, b0, w1, b1, ...`
    pub(crate) params: Vec<Vec<f32>>,
    tanh_out: bool,
}

/// What a forward pass keeps for the backward pass: every layer's input, and the output.
pub(super) struct Cache {
    rows: usize,
    inputs: Vec<Vec<f32>>,
    pub(super) out: Vec<f32>,
}

impl Mlp {
    /// PyTorch's default `Linear` init: weights and biases uniform in +-1/sqrt(fan_in).
    pub(super) fn new(
        dims: Vec<usize>,
        tanh_out: bool,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self, AgentError> {
        let mut params = Vec::new();
        for l in dims.windows(2) {
            let (fan_in, fan_out) = (l[0], l[1]);
            let mut w = Vec::new();
            torch_uniform(rng, fan_in * fan_out, fan_in, &mut w);
            // Drawn in PyTorch's [out, in] order, stored transposed.
            params.push(transpose(&w, fan_out, fan_in));
            let mut b = Vec::new();
            torch_uniform(rng, fan_out, fan_in, &mut b);
            params.push(b);
        }
        Self::from_params(dims, params, tanh_out)
    }

    /// A network from its parameters; errors when they do not match the layer sizes.
    pub(crate) fn from_params(
        dims: Vec<usize>,
        params: Vec<Vec<f32>>,
        tanh_out: bool,
    ) -> Result<Self, AgentError> {
        let shapes = Self::shapes(&dims);
        let fits = params.len() == shapes.len()
            && params
                .iter()
                .zip(&shapes)
                .all(|(p, s)| p.len() == s.iter().product::<usize>());
        if dims.len() < 2 || !fits {
            return Err(AgentError::Config(format!(
                "network parameters do not match the layer sizes {dims:?}"
            )));
        }
        Ok(Self {
            dims,
            params,
            tanh_out,
        })
    }

    /// Shapes of the parameters, in `params` order.
    pub(crate) fn shapes(dims: &[usize]) -> Vec<Vec<usize>> {
        dims.windows(2)
            .flat_map(|l| [vec![l[0], l[1]], vec![l[1]]])
            .collect()
    }

    /// Layer `l`.
    fn layer(&self, l: usize) -> Dense<'_> {
        Dense {
            params: &self.params[2 * l],
            w_off: 0,
            bias: &self.params[2 * l + 1],
            n_in: self.dims[l],
            n_out: self.dims[l + 1],
        }
    }

    /// Layer `l`'s activation: ReLU, and at the output tanh or none.
    fn activation(&self, l: usize) -> Option<Activation> {
        if l + 2 < self.dims.len() {
            Some(Activation::Relu)
        } else if self.tanh_out {
            Some(Activation::ExactTanh)
        } else {
            None
        }
    }

    /// The output for one input row.
    pub(crate) fn act_one(&self, x: &[f32]) -> Result<Vec<f32>, AgentError> {
        if x.len() != self.dims[0] {
            return Err(AgentError::Size {
                what: "network input",
                expected: self.dims[0],
                found: x.len(),
            });
        }
        Ok(self.forward(x.to_vec(), 1).out)
    }

    /// Forward pass of a row-major `rows x in` input (its length checked by the caller).
    pub(super) fn forward(&self, x: Vec<f32>, rows: usize) -> Cache {
        let n_layers = self.dims.len() - 1;
        let mut inputs = Vec::with_capacity(n_layers);
        let mut h = x;
        for l in 0..n_layers {
            let mut y = vec![0.0; rows * self.dims[l + 1]];
            dense_forward(
                self.layer(l),
                rows,
                &h,
                &mut y,
                self.activation(l),
                Parallelism::None,
            );
            inputs.push(h);
            h = y;
        }
        Cache {
            rows,
            inputs,
            out: h,
        }
    }

    /// Backward pass from `g`, the loss gradient at the last layer's pre-activation.
    /// Returns the parameter gradients (when `params`; else none) and the input gradient
    /// (when `input`).
    pub(super) fn backward(
        &self,
        cache: &Cache,
        mut g: Vec<f32>,
        params: bool,
        input: bool,
    ) -> (Vec<Vec<f32>>, Option<Vec<f32>>) {
        let rows = cache.rows;
        let mut grads: Vec<Vec<f32>> = if params {
            self.params.iter().map(|p| vec![0.0; p.len()]).collect()
        } else {
            Vec::new()
        };
        for l in (0..self.dims.len() - 1).rev() {
            let need_dx = l > 0 || input;
            let mut dx = vec![0.0; if need_dx { rows * self.dims[l] } else { 0 }];
            let layer_grads = grads.get_mut(2 * l..2 * l + 2).and_then(|wb| match wb {
                [w, b] => Some((&mut w[..], &mut b[..])),
                _ => None,
            });
            let dx_out = need_dx.then_some(&mut dx[..]);
            let x = &cache.inputs[l];
            dense_backward(
                self.layer(l),
                rows,
                x,
                &g,
                layer_grads,
                dx_out,
                Parallelism::None,
            );
            if l == 0 {
                return (grads, input.then_some(dx));
            }
            act_grad(&mut dx, x, Activation::Relu);
            g = dx;
        }
        (grads, None)
    }

    /// Polyak step towards `online`: `self = (1 - tau) self + tau online`.
    pub(super) fn polyak(&mut self, online: &Mlp, tau: f32) {
        for (t, o) in self.params.iter_mut().zip(&online.params) {
            for (t, o) in t.iter_mut().zip(o) {
                *t = *t * (1.0 - tau) + o * tau;
            }
        }
    }
}

pub(super) fn transpose(w: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    let mut t = vec![0.0; w.len()];
    for r in 0..rows {
        for c in 0..cols {
            t[c * rows + r] = w[r * cols + c];
        }
    }
    t
}
