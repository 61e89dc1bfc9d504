//! TD3 correctness independent of our physics: RL-Zoo's settings on Pendulum-v1 (gymnasium's
//! equations) must reach a mean return >= -250 over 10 greedy episodes (RL-Zoo: -152 +/- 90).

use stackplay::agents::td3::evaluate;
use stackplay::agents::{Pendulum, Td3Config, train};

/// The one seed this test uses (fixed in advance, not searched).
const SEED: u64 = 0;

#[test]
fn td3_rl_zoo_settings_solve_pendulum() {
    let cfg = Td3Config::rl_zoo_pendulum();
    let mut env = Pendulum::new();
    let trainer = train(
        &mut env,
        &cfg,
        Td3Config::RL_ZOO_PENDULUM_STEPS,
        SEED,
        |_| {},
    )
    .unwrap();
    let returns = evaluate(&mut Pendulum::new(), 10, SEED + 1000, |o| {
        trainer.agent().act(o)
    })
    .unwrap();
    let mean = returns.iter().sum::<f32>() / returns.len() as f32;
    let last: Vec<f32> = trainer
        .curve()
        .episode_rewards
        .iter()
        .rev()
        .take(5)
        .copied()
        .collect();
    eprintln!(
        "pendulum: seed {SEED}, eval mean return {mean:.1}, returns {returns:?}, last training episodes {last:?}"
    );
    assert_eq!(trainer.curve().episode_rewards.len(), 100);
    assert!(mean >= -250.0, "mean return {mean} < -250");
}
