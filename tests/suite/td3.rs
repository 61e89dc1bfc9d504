//! TD3/DDPG: reproducibility, policy files, and the contract errors.

use stackplay::agents::policy::{PolicyInfo, StackingInfo, WEIGHTS_FILE};
use stackplay::agents::td3::evaluate;
use stackplay::agents::{
    AgentError, Environment, Pendulum, StandInEnv, Td3Config, Trainer, load_policy, load_trainer,
    save_trainer, train,
};

use crate::common::tmp_path as tmp;

fn params(t: &Trainer) -> Vec<(String, Vec<f32>)> {
    t.agent()
        .named_params()
        .into_iter()
        .map(|(n, _, p)| (n, p.to_vec()))
        .collect()
}

const PROBES: [[f32; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [0.5, -0.5, 0.9],
    [-1.0, 1.0, 0.2],
    [0.3, 0.3, -0.7],
];

fn actions(act: impl Fn(&[f32]) -> Result<Vec<f32>, AgentError>) -> Vec<Vec<f32>> {
    PROBES.iter().map(|o| act(o).unwrap()).collect()
}

#[test]
fn same_seed_same_weights_and_actions() {
    let cfg = Td3Config::td3();
    let a = train(&mut StandInEnv::new(), &cfg, 300, 42, |_| {}).unwrap();
    let b = train(&mut StandInEnv::new(), &cfg, 300, 42, |_| {}).unwrap();
    assert_eq!(a.agent().n_updates(), 200);
    let (pa, pb) = (params(&a), params(&b));
    assert_eq!(
        pa.len(),
        6 * 3 * 2,
        "actor, 2 critics and 3 targets, 3 layers of weight and bias"
    );
    assert!(pa == pb, "same seed gave different weights");
    assert_eq!(actions(|o| a.agent().act(o)), actions(|o| b.agent().act(o)));
    assert_eq!(a.curve(), b.curve());
    // And the seed matters: another one gives other weights.
    let c = train(&mut StandInEnv::new(), &cfg, 300, 43, |_| {}).unwrap();
    assert!(params(&c) != pa);
    // Training changed the networks, and the targets trail the online ones.
    let fresh = Trainer::new(3, 2, &cfg, 42).unwrap();
    assert!(params(&fresh) != pa);
    let get = |name: &str| {
        pa.iter()
            .find(|(n, _)| n == name)
            .map(|(_, p)| p.clone())
            .unwrap()
    };
    assert!(get("actor.1.weight") != get("actor_target.1.weight"));
}

#[test]
fn fresh_networks_use_torch_default_init_and_are_seeded() {
    let cfg = Td3Config::td3();
    let a = Trainer::new(3, 2, &cfg, 5).unwrap();
    let b = Trainer::new(3, 2, &cfg, 5).unwrap();
    assert!(params(&a) == params(&b));
    for (name, p) in params(&a) {
        let fan_in = if name.starts_with("actor") {
            [3, 400, 300]
        } else {
            [5, 400, 300]
        };
        let layer: usize = name.split('.').nth(1).unwrap().parse().unwrap();
        let bound = 1.0 / (fan_in[layer] as f32).sqrt();
        let max = p.iter().fold(0.0f32, |m, x| m.max(x.abs()));
        assert!(max <= bound, "{name}: max |w| {max}, bound {bound}");
        if p.len() >= 100 {
            assert!(max > 0.95 * bound, "{name}: max |w| {max}, bound {bound}");
        }
    }
    // Targets start equal to the online networks.
    let pa = params(&a);
    let get = |name: &str| {
        pa.iter()
            .find(|(n, _)| n == name)
            .map(|(_, p)| p.clone())
            .unwrap()
    };
    assert_eq!(get("critic1.1.weight"), get("critic_target1.1.weight"));
    assert!(get("critic0.1.weight") != get("critic1.1.weight"));
}

#[test]
fn ddpg_is_one_critic_without_delay() {
    let cfg = Td3Config::ddpg();
    let t = train(&mut StandInEnv::new(), &cfg, 150, 1, |_| {}).unwrap();
    let names: Vec<String> = params(&t).into_iter().map(|(n, _)| n).collect();
    assert!(names.iter().any(|n| n.starts_with("critic0")));
    assert!(!names.iter().any(|n| n.starts_with("critic1")));
    // Every update moved the actor's target (delay 1): it differs from the initial actor.
    let fresh = Trainer::new(3, 2, &cfg, 1).unwrap();
    let p0 = params(&fresh);
    let p1 = params(&t);
    assert!(
        p0.iter()
            .zip(&p1)
            .all(|((n, a), (_, b))| !n.starts_with("actor_target") || a != b)
    );
}

#[test]
fn save_load_round_trip_gives_identical_actions() {
    let cfg = Td3Config::td3();
    let t = train(&mut StandInEnv::new(), &cfg, 250, 7, |_| {}).unwrap();
    let dir = tmp("roundtrip");
    let info = PolicyInfo {
        stacking: Some(StackingInfo {
            scene_file: "scenes/paper.ron".into(),
            scene_name: "paper".into(),
            scene_hash: "abc".into(),
            preset: "accurate".into(),
            theme: "cube".into(),
            tremor: 30.0,
            noise: Default::default(),
            observation: vec!["stack_height".into(), "cog_x".into(), "cog_z".into()],
            parent: None,
        }),
    };
    let meta = save_trainer(&dir, &t, &info, false).unwrap();
    assert_eq!(meta.steps, 250);
    let p = load_policy(&dir, 3, 2).unwrap();
    assert_eq!(actions(|o| p.act(o)), actions(|o| t.agent().act(o)));
    assert_eq!(p.meta, meta);
    let stacking = p.meta.info.stacking.as_ref().expect("stacking info");
    assert_eq!(
        (stacking.preset.as_str(), stacking.tremor),
        ("accurate", 30.0)
    );
    assert_eq!(p.meta.program_version, env!("CARGO_PKG_VERSION"));
    assert_eq!(p.meta.curve.running_mean_reward.len(), 250);
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("policy.json")).unwrap()).unwrap();
    assert_eq!(json["config"]["gamma"], 0.99);
    assert_eq!(json["algorithm"], "td3");
    // No temporary directory is left beside it: its fresh folder holds it alone.
    let beside: Vec<_> = std::fs::read_dir(dir.parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(beside, [std::ffi::OsString::from("roundtrip")]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn resume_continues_the_run_exactly() {
    // Saved on an episode boundary (10-step episodes), so nothing of the run is lost.
    let cfg = Td3Config::td3();
    let mut env = StandInEnv::new();
    let whole = train(&mut env, &cfg, 400, 3, |_| {}).unwrap();
    let half = train(&mut env, &cfg, 300, 3, |_| {}).unwrap();
    let dir = tmp("resume");
    save_trainer(&dir, &half, &PolicyInfo::default(), true).unwrap();
    let mut resumed = load_trainer(&dir, 3, 2).unwrap();
    assert_eq!(resumed.steps_done(), 300);
    assert_eq!(resumed.buffer(), half.buffer());
    for _ in 0..100 {
        resumed.step(&mut env).unwrap();
    }
    assert!(params(&resumed) == params(&whole), "resumed run diverged");
    assert_eq!(
        resumed.curve().episode_rewards,
        whole.curve().episode_rewards
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn loading_for_other_sizes_or_corrupt_files_is_an_error() {
    let cfg = Td3Config {
        hidden: vec![16, 8],
        ..Td3Config::td3()
    };
    let t = train(&mut StandInEnv::new(), &cfg, 120, 0, |_| {}).unwrap();
    let dir = tmp("errors");
    save_trainer(&dir, &t, &PolicyInfo::default(), false).unwrap();
    let p = Pendulum::new();
    match load_policy(&dir, p.obs_dim(), p.act_dim()) {
        Err(AgentError::DimMismatch {
            what: "action",
            policy: 2,
            env: 1,
            ..
        }) => {}
        other => panic!("expected an action size mismatch, got {other:?}"),
    }
    assert!(matches!(
        load_policy(&dir, 4, 2),
        Err(AgentError::DimMismatch {
            what: "observation",
            ..
        })
    ));
    assert!(matches!(
        load_trainer(&dir, 3, 1),
        Err(AgentError::DimMismatch { .. })
    ));
    let msg = load_policy(&dir, 4, 2).unwrap_err().to_string();
    assert!(
        msg.contains("observation size is 3 in the policy, 4 in the environment"),
        "{msg}"
    );

    // Truncated weights.
    let w = dir.join(WEIGHTS_FILE);
    let bytes = std::fs::read(&w).unwrap();
    std::fs::write(&w, &bytes[..bytes.len() / 2]).unwrap();
    assert!(matches!(
        load_policy(&dir, 3, 2),
        Err(AgentError::Corrupt { .. })
    ));
    // Garbage weights.
    std::fs::write(&w, b"not a safetensors file").unwrap();
    assert!(matches!(
        load_policy(&dir, 3, 2),
        Err(AgentError::Corrupt { .. })
    ));
    // Missing weights.
    std::fs::remove_file(&w).unwrap();
    assert!(matches!(
        load_policy(&dir, 3, 2),
        Err(AgentError::Corrupt { .. })
    ));
    // Weights of other shapes (policy.json says 16-8, weights are 400-300).
    let big = train(&mut StandInEnv::new(), &Td3Config::td3(), 5, 0, |_| {}).unwrap();
    let other = tmp("errors-other");
    save_trainer(&other, &big, &PolicyInfo::default(), false).unwrap();
    std::fs::copy(other.join(WEIGHTS_FILE), &w).unwrap();
    let err = load_policy(&dir, 3, 2).unwrap_err();
    assert!(
        matches!(err, AgentError::Corrupt { .. })
            && err.to_string().contains("expected f32 [3, 16]"),
        "{err}"
    );
    // Broken policy.json; missing directory.
    std::fs::write(dir.join("policy.json"), b"{").unwrap();
    assert!(matches!(
        load_policy(&dir, 3, 2),
        Err(AgentError::Corrupt { .. })
    ));
    assert!(matches!(
        load_policy(&tmp("nothing"), 3, 2),
        Err(AgentError::Io { .. })
    ));
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&other);
}

#[test]
fn td3_learns_the_stand_in_task() {
    // 2000 steps with the paper's settings: the greedy action approaches the optimum.
    let cfg = Td3Config::td3();
    let t = train(&mut StandInEnv::new(), &cfg, 2000, 0, |_| {}).unwrap();
    let returns = evaluate(&mut StandInEnv::new(), 10, 99, |o| t.agent().act(o)).unwrap();
    let mean = returns.iter().sum::<f32>() / returns.len() as f32;
    let a = t.agent().act(&[0.1, -0.2, 0.3]).unwrap();
    let err = (a[0] - StandInEnv::TARGET[0])
        .abs()
        .max((a[1] - StandInEnv::TARGET[1]).abs());
    eprintln!("stand-in: mean return {mean:.3} (max 10), action {a:?}, error {err:.3}");
    assert!(err < 0.1, "action {a:?} is {err} from the optimum");
    assert!(mean > 9.9, "mean return {mean}");
}

#[test]
fn invalid_configurations_are_rejected() {
    for cfg in [
        Td3Config {
            batch_size: 0,
            ..Td3Config::td3()
        },
        Td3Config {
            hidden: vec![],
            ..Td3Config::td3()
        },
        Td3Config {
            gamma: 1.5,
            ..Td3Config::td3()
        },
        Td3Config {
            policy_delay: 0,
            ..Td3Config::td3()
        },
        Td3Config {
            exploration_noise: f64::NAN,
            ..Td3Config::td3()
        },
    ] {
        assert!(
            matches!(Trainer::new(3, 2, &cfg, 0), Err(AgentError::Config(_))),
            "{cfg:?}"
        );
    }
    let mut t = Trainer::new(3, 2, &Td3Config::td3(), 0).unwrap();
    assert!(matches!(
        t.step(&mut Pendulum::new()),
        Err(AgentError::DimMismatch { .. })
    ));
    assert!(matches!(
        t.agent().act(&[1.0]),
        Err(AgentError::Size { .. })
    ));
}

#[test]
fn presets_have_the_documented_values() {
    let z = Td3Config::rl_zoo_pendulum();
    assert_eq!(
        (
            z.gamma,
            z.buffer_size,
            z.learning_starts,
            z.exploration_noise
        ),
        (0.98, 200_000, 10_000, 0.1)
    );
    assert_eq!(z.hidden, vec![400, 300]);
    let d = Td3Config::ddpg();
    assert_eq!(
        (d.n_critics, d.policy_delay, d.target_policy_noise),
        (1, 1, 0.0)
    );
    let t = Td3Config::default();
    assert_eq!(
        (
            t.batch_size,
            t.learning_starts,
            t.tau,
            t.policy_delay,
            t.n_critics
        ),
        (100, 100, 0.005, 2, 2)
    );
    let back: Td3Config = serde_json::from_str(&serde_json::to_string(&z).unwrap()).unwrap();
    assert_eq!(back, z);
}

#[test]
fn a_policy_that_records_no_scene_or_has_an_old_format_is_refused() {
    let t = train(&mut StandInEnv::new(), &Td3Config::td3(), 120, 1, |_| {}).unwrap();
    let dir = tmp("untyped");
    save_trainer(&dir, &t, &PolicyInfo::default(), false).unwrap();
    let scene = stackplay::scene::Scene::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper.ron"),
    )
    .unwrap();
    // no stacking provenance: refused, not run with the scene check silently off
    let e = stackplay::agents::stacking::ScenePolicy::load(&dir, &scene)
        .err()
        .expect("refused")
        .to_string();
    assert!(e.contains("not a stacking policy"), "{e}");
    // a policy.json of the earlier free-form layout is named as such
    let path = dir.join("policy.json");
    let mut v: serde_json::Value = serde_json::from_slice(&std::fs::read(&path).unwrap()).unwrap();
    v["format"] = 1.into();
    std::fs::write(&path, serde_json::to_vec(&v).unwrap()).unwrap();
    let e = load_policy(&dir, 3, 2).expect_err("refused").to_string();
    assert!(
        e.contains("policy format 1") && e.contains("train the policy again"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
