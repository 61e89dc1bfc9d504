//! `bench sim`: attempts per second of the headless world, on one thread and on all.

use std::collections::BTreeMap;
use std::time::Instant;

use serde::Serialize;

use crate::agents::scripted::{Scripted, ScriptedPolicy};
use crate::observe::Silent;
use crate::scene::Scene;
use crate::sim::episodes::{EnvError, EnvHooks, RunSpec, StackEnv, run_episodes};

/// Throughput for one object.
#[derive(Debug, Clone, Serialize)]
pub struct SimBenchRow {
    /// One environment on one thread, episodes back to back.
    pub attempts_per_s_1: f64,
    /// The batch runner (as `run` uses it) on all of rayon's threads.
    pub attempts_per_s_all: f64,
    /// Physics steps an attempt took on average (what the rate mostly depends on).
    pub physics_steps_per_attempt: f64,
}

/// Throughput for each object measured.
#[derive(Debug, Clone, Serialize)]
pub struct SimBench {
    pub objects: BTreeMap<String, SimBenchRow>,
    /// Threads "all" used.
    pub threads_all: usize,
}

/// Measures each object of `objects` (the scene's themes when empty) with the centred policy
/// (sigma 5): `episodes` episodes on one thread, then `episodes` per thread with the batch
/// runner.
///
/// `hooks()` gives the hooks of each timed run (a recorder, to measure what recording costs).
pub fn bench_sim(
    scene: &Scene,
    objects: &[String],
    episodes: u32,
    hooks: &dyn Fn() -> EnvHooks,
) -> Result<SimBench, EnvError> {
    let (optimum, n) = (scene.file.action.optimum(), scene.file.action.n);
    let kind = Scripted::Centred { sigma: 5.0 };
    let all = rayon::current_num_threads();
    let mut rates = BTreeMap::new();
    for theme in scene.themes(objects)? {
        let name = &theme.pred;
        let mut env = StackEnv::with_hooks(scene, &theme, &hooks(), 0);
        let start = Instant::now();
        let mut rows = Vec::new();
        for ep in 0..episodes {
            let mut policy = ScriptedPolicy::new(kind, optimum, n, u64::from(ep));
            env.play_episode(
                ep,
                u64::from(ep),
                &mut policy,
                &mut rows,
                usize::MAX,
                &Silent,
            )?;
        }
        let attempts = rows.len();
        let attempts_per_s_1 = attempts as f64 / start.elapsed().as_secs_f64();
        let physics_steps_per_attempt = env.physics_steps as f64 / attempts.max(1) as f64;
        let start = Instant::now();
        let episodes_all = episodes.saturating_mul(u32::try_from(all).unwrap_or(u32::MAX));
        let run = RunSpec {
            scene,
            theme: &theme,
            seed: 0,
            hooks: &hooks(),
        };
        let rows = run_episodes(
            run,
            episodes_all,
            |s| ScriptedPolicy::new(kind, optimum, n, s),
            &Silent,
        )?;
        let attempts_per_s_all = rows.len() as f64 / start.elapsed().as_secs_f64();
        rates.insert(
            name.clone(),
            SimBenchRow {
                attempts_per_s_1,
                attempts_per_s_all,
                physics_steps_per_attempt,
            },
        );
    }
    Ok(SimBench {
        objects: rates,
        threads_all: all,
    })
}
