//! candle's autograd as an independent oracle for the learner's hand-written backward
//! passes: the actor, both critics, the critic loss with target policy smoothing and its
//! clip, the terminal mask, and the actor loss through the first critic, each followed by
//! one step of candle's AdamW with weight decay 0 (which is Adam). Then, by hand on the same
//! case, the policy delay and the Polyak update. Tolerance: per parameter tensor, every
//! element within 1e-4 of the tensor's largest magnitude.

use candle_core::{Device, Tensor, Var};
use candle_nn::{Module, Optimizer};
use rand_distr::{Distribution, StandardNormal};

use super::mlp::transpose;
use super::*;
use crate::agents::replay::Batch;

const OBS: usize = 3;
const ACT: usize = 2;
const ROWS: usize = 8;

fn config() -> Td3Config {
    Td3Config {
        hidden: vec![16, 12],
        // large smoothing noise against a small clip, so that the clip decides
        target_policy_noise: 1.0,
        target_noise_clip: 0.3,
        ..Td3Config::td3()
    }
}

fn batch() -> Batch {
    let v = |n: usize, salt: usize| -> Vec<f32> {
        (0..n)
            .map(|i| (((i * 7919 + salt) % 200) as f32 / 100.0 - 1.0) * 0.9)
            .collect()
    };
    Batch {
        obs: v(ROWS * OBS, 1),
        act: v(ROWS * ACT, 2),
        reward: v(ROWS, 3).iter().map(|r| 10.0 * r).collect(),
        next_obs: v(ROWS * OBS, 4),
        // rows 2 and 5 end their episodes: no bootstrap there
        done: (0..ROWS)
            .map(|i| f32::from(u8::from(i == 2 || i == 5)))
            .collect(),
    }
}

/// An MLP's parameters as candle vars in torch's `[out, in]` layout.
fn vars(net: &Mlp) -> Vec<Var> {
    net.dims
        .windows(2)
        .enumerate()
        .flat_map(|(l, d)| {
            let w = transpose(&net.params[2 * l], d[0], d[1]);
            [
                Var::from_vec(w, (d[1], d[0]), &Device::Cpu).expect("w"),
                Var::from_slice(&net.params[2 * l + 1], d[1], &Device::Cpu).expect("b"),
            ]
        })
        .collect()
}

/// The MLP in candle: `candle_nn::Linear` layers, ReLU between, tanh or identity at the end.
fn forward(v: &[Var], x: &Tensor, tanh_out: bool) -> Tensor {
    let layers = v.len() / 2;
    let mut h = x.clone();
    for l in 0..layers {
        let lin = candle_nn::Linear::new(
            v[2 * l].as_tensor().clone(),
            Some(v[2 * l + 1].as_tensor().clone()),
        );
        h = lin.forward(&h).expect("linear");
        h = if l + 1 < layers {
            h.relu()
        } else if tanh_out {
            h.tanh()
        } else {
            Ok(h)
        }
        .expect("activation");
    }
    h
}

fn t2(data: &[f32], cols: usize) -> Tensor {
    Tensor::from_slice(data, (data.len() / cols, cols), &Device::Cpu).expect("tensor")
}

fn adam(v: Vec<Var>, c: &Td3Config) -> candle_nn::AdamW {
    let p = candle_nn::ParamsAdamW {
        lr: c.learning_rate,
        beta1: c.adam_beta1,
        beta2: c.adam_beta2,
        eps: c.adam_eps,
        weight_decay: 0.0,
    };
    candle_nn::AdamW::new(v, p).expect("adamw")
}

/// The candle vars back in our layout, for comparison with an `Mlp`'s params.
fn ours_layout(v: &[Var], dims: &[usize]) -> Vec<Vec<f32>> {
    dims.windows(2)
        .enumerate()
        .flat_map(|(l, d)| {
            let w: Vec<f32> = v[2 * l]
                .as_tensor()
                .flatten_all()
                .and_then(|t| t.to_vec1())
                .expect("w");
            let b: Vec<f32> = v[2 * l + 1].as_tensor().to_vec1().expect("b");
            [transpose(&w, d[1], d[0]), b]
        })
        .collect()
}

fn compare(what: &str, ours: &[Vec<f32>], theirs: &[Vec<f32>]) -> Result<(), String> {
    for (k, (a, b)) in ours.iter().zip(theirs).enumerate() {
        let scale = b.iter().fold(0.0f32, |m, x| m.max(x.abs()));
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            if (x - y).abs() > 1e-4 * scale {
                return Err(format!(
                    "{what} param {k}[{i}]: ours {x}, candle {y} (scale {scale})"
                ));
            }
        }
    }
    Ok(())
}

/// The smoothed target actions of `b` as our update draws them from `rng` (with or
/// without the clip of the noise), and the TD target y.
fn td_target(agent: &Td3, b: &Batch, rng: &mut ChaCha8Rng, clip: bool) -> Tensor {
    let c = &agent.config;
    let next = forward(&vars(&agent.actor_target), &t2(&b.next_obs, OBS), true);
    let noise: Vec<f32> = (0..ROWS * ACT)
        .map(|_| {
            let eps: f32 = StandardNormal.sample(rng);
            let n = eps * c.target_policy_noise as f32;
            if clip {
                n.clamp(-(c.target_noise_clip as f32), c.target_noise_clip as f32)
            } else {
                n
            }
        })
        .collect();
    let next = (next + t2(&noise, ACT))
        .and_then(|t| t.clamp(-1f32, 1f32))
        .expect("smooth");
    let xn = Tensor::cat(&[t2(&b.next_obs, OBS), next], 1).expect("cat");
    let qs: Vec<Tensor> = agent
        .critic_targets
        .iter()
        .map(|t| forward(&vars(t), &xn, false))
        .collect();
    let q = qs[0]
        .minimum(&qs[1])
        .expect("min")
        .flatten_all()
        .expect("flat");
    let r = Tensor::from_slice(&b.reward, ROWS, &Device::Cpu).expect("r");
    let keep: Vec<f32> = b.done.iter().map(|d| 1.0 - d).collect();
    let keep = Tensor::from_slice(&keep, ROWS, &Device::Cpu).expect("mask");
    (r + (q * keep).and_then(|t| t * c.gamma)).expect("y")
}

#[test]
fn networks_losses_and_adam_steps_match_candles_autograd() {
    let c = config();
    let mut agent = Td3::new(OBS, ACT, &c, 11).expect("agent");
    let b = batch();
    // forward passes: actor and both critics
    let x = t2(&b.obs, OBS);
    let a: Vec<f32> = forward(&vars(&agent.actor), &x, true)
        .flatten_all()
        .and_then(|t| t.to_vec1())
        .expect("a");
    let ours_a = agent.actor.forward(b.obs.clone(), ROWS).out;
    compare("actor output", &[ours_a], &[a]).unwrap_or_else(|e| panic!("{e}"));
    let xc = agent.critic_input(&b.obs, &b.act, ROWS);
    for critic in &agent.critics {
        let q: Vec<f32> = forward(&vars(critic), &t2(&xc, OBS + ACT), false)
            .flatten_all()
            .and_then(|t| t.to_vec1())
            .expect("q");
        compare(
            "critic output",
            &[critic.forward(xc.clone(), ROWS).out],
            &[q],
        )
        .unwrap_or_else(|e| panic!("{e}"));
    }

    // update 1: both critics step on the smoothed, clipped, masked TD target; no actor step
    let rng = ChaCha8Rng::seed_from_u64(3);
    let y = td_target(&agent, &b, &mut rng.clone(), true);
    let unclipped = td_target(&agent, &b, &mut rng.clone(), false);
    let gap = (&y - &unclipped)
        .and_then(|d| d.abs())
        .and_then(|d| d.max_all())
        .and_then(|d| d.to_scalar::<f32>())
        .expect("gap");
    assert!(gap > 1e-3, "the clip never acted: {gap}");
    let before = agent.clone();
    let mut expected_loss = 0.0f32;
    let mut stepped = Vec::new();
    for critic in &before.critics {
        let v = vars(critic);
        let q = forward(&v, &t2(&xc, OBS + ACT), false)
            .flatten_all()
            .expect("q");
        let loss = (q - &y)
            .and_then(|d| d.sqr())
            .and_then(|d| d.mean_all())
            .expect("loss");
        expected_loss += loss.to_scalar::<f32>().expect("loss");
        adam(v.clone(), &c).backward_step(&loss).expect("step");
        stepped.push(ours_layout(&v, &critic.dims));
    }
    let stats = agent.update(&b, &mut rng.clone()).expect("update");
    assert!(
        (stats.critic_loss - expected_loss).abs() <= 1e-4 * expected_loss,
        "{} vs {expected_loss}",
        stats.critic_loss
    );
    for (k, (ours, theirs)) in agent.critics.iter().zip(&stepped).enumerate() {
        compare(&format!("critic {k} after one step"), &ours.params, theirs)
            .unwrap_or_else(|e| panic!("{e}"));
    }
    // the policy delay: no actor step and no target move on the first update
    assert!(stats.actor_loss.is_none());
    assert_eq!(agent.actor.params, before.actor.params);
    assert_eq!(
        agent.critic_targets[0].params,
        before.critic_targets[0].params
    );

    // update 2: critics again, then the actor through the updated first critic, then Polyak
    let mut rng2 = ChaCha8Rng::seed_from_u64(4);
    let mid = agent.clone();
    let stats = agent.update(&b, &mut rng2).expect("update");
    let av = vars(&mid.actor);
    let qv = vars(&agent.critics[0]);
    let act = forward(&av, &x, true);
    let xa = Tensor::cat(&[x.clone(), act], 1).expect("cat");
    let actor_loss = forward(&qv, &xa, false)
        .mean_all()
        .and_then(|m| m.neg())
        .expect("actor loss");
    let want = actor_loss.to_scalar::<f32>().expect("loss");
    let got = stats
        .actor_loss
        .expect("the actor stepped on the second update");
    assert!(
        (got - want).abs() <= 1e-4 * want.abs().max(1e-3),
        "{got} vs {want}"
    );
    // only the actor's vars step: the critic's gradients are not applied
    adam(av.clone(), &c)
        .backward_step(&actor_loss)
        .expect("step");
    compare(
        "actor after one step",
        &agent.actor.params,
        &ours_layout(&av, &mid.actor.dims),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    // Polyak: target = (1 - tau) old target + tau new online, by hand
    let tau = c.tau as f32;
    let polyak = |old: &Mlp, online: &Mlp| -> Vec<Vec<f32>> {
        old.params
            .iter()
            .zip(&online.params)
            .map(|(t, o)| {
                t.iter()
                    .zip(o)
                    .map(|(t, o)| t * (1.0 - tau) + o * tau)
                    .collect()
            })
            .collect()
    };
    assert_eq!(
        agent.actor_target.params,
        polyak(&mid.actor_target, &agent.actor)
    );
    for k in 0..2 {
        assert_eq!(
            agent.critic_targets[k].params,
            polyak(&mid.critic_targets[k], &agent.critics[k])
        );
    }
}
