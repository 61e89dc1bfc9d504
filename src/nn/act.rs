//! Activations and their gradients, element-wise (vectorized where the CPU allows).

use super::Parallelism;
use super::par::{piece_len, pieces};

/// A layer's activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    /// tanh as a fast rational function within a few ulp of tanh (the CNN's hidden layers,
    /// where it is evaluated millions of times per epoch; the reference notebooks' choice).
    Tanh,
    /// ReLU (the CNN in the paper's text; TD3's hidden layers).
    Relu,
    /// libm's tanh (TD3's actor output, as torch's `tanh`: a few values per step, where
    /// speed does not matter and the policy's bits should not depend on an approximation).
    #[serde(rename = "exact_tanh")]
    ExactTanh,
}

/// tanh as a rational function (Eigen's `ptanh_float`: odd degree-13 numerator over
/// degree-6 denominator, clamped beyond +-7.9 where f32 tanh is +-1): within a few ulp of
/// tanh, branch-free so loops over it vectorize, and several times faster than libm.
#[inline(always)]
pub(crate) fn fast_tanh(x: f32) -> f32 {
    const CLAMP: f32 = 7.905_311;
    const A1: f32 = 4.893_524_6e-3;
    const A3: f32 = 6.372_619_3e-4;
    const A5: f32 = 1.485_722_4e-5;
    const A7: f32 = 5.122_297e-8;
    const A9: f32 = -8.604_672e-11;
    const A11: f32 = 2.000_188e-13;
    const A13: f32 = -2.760_768_5e-16;
    const B0: f32 = 4.893_525e-3;
    const B2: f32 = 2.268_434_6e-3;
    const B4: f32 = 1.185_347_1e-4;
    const B6: f32 = 1.198_258_4e-6;
    let small = x.abs() < 4e-4;
    let xc = x.clamp(-CLAMP, CLAMP);
    let x2 = xc * xc;
    let mut p = A13;
    p = p * x2 + A11;
    p = p * x2 + A9;
    p = p * x2 + A7;
    p = p * x2 + A5;
    p = p * x2 + A3;
    p = p * x2 + A1;
    p *= xc;
    let mut q = B6;
    q = q * x2 + B4;
    q = q * x2 + B2;
    q = q * x2 + B0;
    if small { x } else { p / q }
}

impl Activation {
    /// The activation of one value.
    #[inline(always)]
    pub(crate) fn value(self, x: f32) -> f32 {
        match self {
            Activation::Tanh => fast_tanh(x),
            Activation::Relu => x.max(0.0),
            Activation::ExactTanh => x.tanh(),
        }
    }

    /// The derivative expressed through the output `y` (`1 - y^2`; ReLU: `y > 0`), times `g`.
    #[inline(always)]
    pub(crate) fn grad(self, y: f32, g: f32) -> f32 {
        match self {
            Activation::Tanh | Activation::ExactTanh => g * (1.0 - y * y),
            Activation::Relu => {
                if y > 0.0 {
                    g
                } else {
                    0.0
                }
            }
        }
    }
}

#[inline(always)]
fn bias_act_kernel(rows: &mut [f32], bias: &[f32], act: Option<Activation>) {
    let w = bias.len().max(1);
    match act {
        Some(act) if bias.is_empty() => rows.iter_mut().for_each(|y| *y = act.value(*y)),
        Some(act) => {
            for row in rows.chunks_exact_mut(w) {
                for (y, b) in row.iter_mut().zip(bias) {
                    *y = act.value(*y + b);
                }
            }
        }
        None => {
            for row in rows.chunks_exact_mut(w) {
                for (y, b) in row.iter_mut().zip(bias) {
                    *y += b;
                }
            }
        }
    }
}

simd_dispatch!(
    /// `rows[i][j] = act(rows[i][j] + bias[j])` (no bias when `bias` is empty; identity
    /// when `act` is `None`).
    pub(crate) fn bias_act(rows: &mut [f32], bias: &[f32], act: Option<Activation>) => bias_act_kernel
);

#[inline(always)]
fn act_grad_kernel(grad: &mut [f32], out: &[f32], act: Activation) {
    for (g, &y) in grad.iter_mut().zip(out) {
        *g = act.grad(y, *g);
    }
}

simd_dispatch!(
    /// `grad *= act'` given the activation's outputs `out` (gradient through the activation).
    pub(crate) fn act_grad(grad: &mut [f32], out: &[f32], act: Activation) => act_grad_kernel
);

/// [`bias_act`] split over the pool's threads (same result: element-wise).
pub(crate) fn par_bias_act(
    rows: &mut [f32],
    bias: &[f32],
    act: Option<Activation>,
    par: Parallelism,
) {
    use rayon::prelude::*;
    let n = pieces(par, rows.len());
    if n < 2 {
        return bias_act(rows, bias, act);
    }
    let len = piece_len(rows.len(), n, bias.len());
    rows.par_chunks_mut(len)
        .for_each(|r| bias_act(r, bias, act));
}

/// [`act_grad`] split over the pool's threads.
pub(crate) fn par_act_grad(grad: &mut [f32], out: &[f32], act: Activation, par: Parallelism) {
    use rayon::prelude::*;
    let n = pieces(par, grad.len());
    if n < 2 {
        return act_grad(grad, out, act);
    }
    let len = piece_len(grad.len(), n, 1);
    grad.par_chunks_mut(len)
        .zip(out.par_chunks(len))
        .for_each(|(g, y)| act_grad(g, y, act));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fast_tanh_is_within_a_few_ulp_of_tanh() {
        let mut worst = 0.0f64;
        for i in -200_000..=200_000 {
            let x = i as f32 * 5e-5;
            let exact = f64::from(x).tanh();
            let err = (f64::from(fast_tanh(x)) - exact).abs() / exact.abs().max(1e-30);
            worst = worst.max(err);
        }
        assert!(worst < 1e-6, "relative error {worst}");
        for x in [12.0f32, 100.0, f32::MAX] {
            assert_eq!(fast_tanh(x), 1.0);
            assert_eq!(fast_tanh(-x), -1.0);
        }
    }
}
