//! `bench td3`: gradient updates per second and the wall time of a short training, on the
//! stand-in environment of the stacking task's shapes. A benchmark, not a test.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::agents::environment::{Environment, StandInEnv};
use crate::agents::error::AgentError;
use crate::agents::replay::{Batch, ReplayBuffer};
use crate::agents::td3::{Td3, Td3Config, train};

/// Figures of `bench td3`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct BenchTd3 {
    /// TD3 gradient steps (critic updates; actor every 2nd) per second, batch 100, 400-300.
    pub updates_per_s: f64,
    /// Wall time (s) of a 2000-step training with the paper's settings (learning_starts 100).
    pub train_2000_s: f64,
}

/// Measures [`BenchTd3`] with the paper's TD3 settings on [`StandInEnv`], on the current
/// rayon pool (its threads run the critics side by side).
pub fn bench_td3() -> Result<BenchTd3, AgentError> {
    let cfg = Td3Config::td3();
    let mut env = StandInEnv::new();
    let (od, ad) = (env.obs_dim(), env.act_dim());
    // Updates: a buffer of 1000 random transitions, then timed gradient steps.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut buffer = ReplayBuffer::new(od, ad, 1000);
    let mut obs = env.reset(0);
    for k in 0..1000u64 {
        let a: Vec<f32> = (0..ad).map(|_| rng.random_range(-1.0..=1.0)).collect();
        let tr = env.step(&a)?;
        buffer.push(&obs, &a, tr.reward, &tr.obs, tr.terminated)?;
        obs = if tr.done() { env.reset(k) } else { tr.obs };
    }
    let mut agent = Td3::new(od, ad, &cfg, 0)?;
    let mut batch = Batch::default();
    for _ in 0..20 {
        buffer.sample_into(cfg.batch_size, &mut rng, &mut batch);
        agent.update(&batch, &mut rng)?;
    }
    let start = Instant::now();
    let mut n = 0u64;
    while n < 100 || start.elapsed().as_secs_f64() < 3.0 {
        buffer.sample_into(cfg.batch_size, &mut rng, &mut batch);
        agent.update(&batch, &mut rng)?;
        n += 1;
    }
    let updates_per_s = n as f64 / start.elapsed().as_secs_f64();
    // A whole 2000-step training.
    let start = Instant::now();
    train(&mut env, &cfg, 2000, 0, |_| {})?;
    let train_2000_s = start.elapsed().as_secs_f64();
    Ok(BenchTd3 {
        updates_per_s,
        train_2000_s,
    })
}

/// A 500-step TD3 training on the stand-in environment, for benchmarks that must run after
/// a learner in the same process.
pub fn train_briefly() -> Result<(), AgentError> {
    let mut env = StandInEnv::new();
    train(&mut env, &Td3Config::td3(), 500, 0, |_| {})?;
    Ok(())
}
