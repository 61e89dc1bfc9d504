//! torch's default initialisation of `Linear` and `Conv1d` layers.

use rand::Rng;

/// Appends `n` values drawn uniformly from `[-1/sqrt(fan_in), 1/sqrt(fan_in))` to `out`:
/// torch's default bounds for the weights and biases of a layer with `fan_in` inputs.
pub(crate) fn torch_uniform(rng: &mut impl Rng, n: usize, fan_in: usize, out: &mut Vec<f32>) {
    let bound = 1.0 / (fan_in as f32).sqrt();
    out.reserve(n);
    for _ in 0..n {
        out.push(rng.random_range(-bound..bound));
    }
}
