//! Scripted policies: a noisy centred hand and a uniformly random one.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::sim::episodes::{EnvError, Policy};

/// Which scripted policy to run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Scripted {
    /// The optimum plus Gaussian noise of `sigma` action units per axis, clipped to [0, n].
    Centred { sigma: f32 },
    /// Uniform over [0, n]^2.
    Random,
}

/// A scripted policy with its own seeded RNG.
pub struct ScriptedPolicy {
    kind: Scripted,
    optimum: [f32; 2],
    n: f32,
    rng: ChaCha8Rng,
}

impl ScriptedPolicy {
    /// A policy of `kind` for an action space [0, n]^2 whose optimum is `optimum`.
    pub fn new(kind: Scripted, optimum: [f32; 2], n: f32, seed: u64) -> Self {
        // Offset the stream so the policy's draws differ from the world's draws of the same seed.
        let rng = ChaCha8Rng::seed_from_u64(seed ^ 0x05EE_D0FA_6E17);
        Self {
            kind,
            optimum,
            n,
            rng,
        }
    }
}

impl Policy for ScriptedPolicy {
    fn act(&mut self, _obs: [f32; 3]) -> Result<[f32; 2], EnvError> {
        let n = self.n;
        match self.kind {
            Scripted::Centred { sigma } => {
                let normal = Normal::new(0.0f32, sigma.max(0.0)).ok();
                let mut draw = |m: f32| {
                    let noise = normal.map_or(0.0, |d| d.sample(&mut self.rng));
                    (m + noise).clamp(0.0, n)
                };
                Ok([draw(self.optimum[0]), draw(self.optimum[1])])
            }
            Scripted::Random => Ok([
                self.rng.random_range(0.0..=n),
                self.rng.random_range(0.0..=n),
            ]),
        }
    }
}
