//! `train`, `eval` and `policy-check`: learned policies on the stacking world.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use stackplay::agents::stacking::{
    EvalJob, REWARD_SCALE, ScenePolicy, TrainJob, TrainOutcome, TrainPlan, TrainStart,
    check_records, evaluate, train_preset,
};
use stackplay::agents::td3::Algorithm;
use stackplay::observe::{Observers, Silent, StopSignal};
use stackplay::recording::Context as RecContext;
use stackplay::scene::Scene;
use stackplay::sim::episodes::{EnvHooks, RunSpec, run_episodes};

use super::{Bar, Count, RerunArgs, scene_path};

/// The learning algorithm.
/// Arguments of `stackplay train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// Scene file [default: scenes/paper.ron].
    #[arg(long)]
    scene: Option<PathBuf>,
    /// A preset of the scene (`accurate`, `imprecise` in paper.ron; `perturbed` in perturbed.ron).
    #[arg(long)]
    preset: String,
    #[arg(long, value_enum, default_value = "td3")]
    algo: Algorithm,
    /// Training timesteps [default: the preset's, 2000].
    #[arg(long, value_parser = super::count::<u64>(1, stackplay::limits::MAX_TRAIN_STEPS))]
    steps: Option<u64>,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The policy directory to write.
    #[arg(long)]
    out: PathBuf,
    /// Continue the run saved in --out (after Ctrl-C) up to --steps.
    #[arg(long, conflicts_with = "init_from")]
    resume: bool,
    /// Fine-tune: begin with the networks of the policy in DIR (trained on any scene or
    /// object that gives the same observation), with a fresh optimiser and replay buffer.
    #[arg(long, value_name = "DIR")]
    init_from: Option<PathBuf>,
    /// Print policy.json's summary as JSON.
    #[arg(long)]
    json: bool,
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    rerun: RerunArgs,
}

/// Trains a policy for a scene preset, saving it (and a checkpoint on Ctrl-C).
pub fn train(args: TrainArgs) -> Result<()> {
    let inputs: Vec<&std::path::Path> = args.init_from.iter().map(PathBuf::as_path).collect();
    super::check_out(&args.out, &inputs)?;
    let scene = Scene::load(&scene_path(args.scene.as_deref()))?;
    let plan = TrainPlan::new(&scene, &args.preset, args.algo, args.steps)?;
    let recorder = args.rerun.open("stackplay train")?;
    let hooks = stackplay::recording::hooks(recorder.as_ref(), RecContext::Train);
    let stop = StopSignal::ctrl_c()?;
    let bar = Bar::new(
        plan.steps,
        args.quiet || args.json,
        &format!("train {}", plan.preset),
        Count::TrainSteps {
            reward_scale: REWARD_SCALE,
        },
    );
    let training = recorder.as_ref().map(|r| r.training(REWARD_SCALE));
    let mut observers = Observers(vec![&bar, &stop]);
    if let Some(t) = &training {
        observers.0.push(t);
    }
    let job = TrainJob {
        scene: &scene,
        plan: &plan,
        seed: args.seed,
        out: &args.out,
        start: TrainStart::of(args.resume, args.init_from.as_deref()),
        hooks: &hooks,
    };
    let outcome = train_preset(job, &observers)
        .with_context(|| format!("training into {}", args.out.display()))?;
    drop(hooks);
    super::finish_recording(recorder)?;
    let meta = match outcome {
        TrainOutcome::Stopped { step, .. } => {
            bar.bar.abandon();
            return Err(super::Interrupted::error(format!(
                "interrupted at step {step} of {}: checkpoint saved to {}; continue with the same command and --resume",
                plan.steps,
                args.out.display()
            )));
        }
        TrainOutcome::Finished(meta) => meta,
    };
    bar.bar.finish_and_clear();
    let last: Vec<f32> = meta
        .curve
        .episode_rewards
        .iter()
        .rev()
        .take(20)
        .copied()
        .collect();
    let mean_last = last.iter().sum::<f32>() / last.len().max(1) as f32 / REWARD_SCALE;
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "policy": args.out, "preset": plan.preset, "algorithm": meta.algorithm, "steps": meta.steps,
                "episodes": meta.curve.episode_rewards.len(), "mean_reward_last_20_episodes": mean_last,
                "seed": meta.seed,
            })
        );
    } else {
        println!(
            "trained `{}` ({:?}, {} steps, {} episodes, seed {}): mean episode reward of the last 20 episodes {:.1}; saved to {}",
            plan.preset,
            meta.algorithm,
            meta.steps,
            meta.curve.episode_rewards.len(),
            meta.seed,
            mean_last,
            args.out.display()
        );
    }
    Ok(())
}

/// Arguments of `stackplay policy-check`.
#[derive(Debug, Args)]
pub struct PolicyCheckArgs {
    /// The policy directory.
    #[arg(long)]
    policy: PathBuf,
    /// Scene file [default: scenes/paper.ron].
    #[arg(long)]
    scene: Option<PathBuf>,
    #[arg(long)]
    object: String,
    #[arg(long, default_value_t = 100, value_parser = super::count::<u32>(1, stackplay::limits::MAX_EPISODES))]
    episodes: u32,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long)]
    json: bool,
}

/// Runs the trained policy (with its preset's tremor, no exploration) and prints how it does.
pub fn policy_check(args: PolicyCheckArgs) -> Result<()> {
    let scene = Scene::load(&scene_path(args.scene.as_deref()))?;
    let theme = scene.theme(&args.object)?.clone();
    let policy = ScenePolicy::load(&args.policy, &scene)?;
    let run = RunSpec {
        scene: &scene,
        theme: &theme,
        seed: args.seed,
        hooks: &EnvHooks::none(),
    };
    let records = run_episodes(run, args.episodes, |s| policy.actor(s), &Silent)?;
    let check = check_records(&scene, &theme.pred, &records);
    if args.json {
        println!("{}", serde_json::to_string(&check)?);
    } else {
        println!(
            "{} on {}: mean |action - optimum| {:.1} units, mean action ({:.1}, {:.1}), stacked {:.1}% (first attempt {:.1}%), mean episode reward {:.1}{}",
            args.policy.display(),
            theme.pred,
            check.mean_abs_action_error,
            check.mean_action[0],
            check.mean_action[1],
            100.0 * check.stacked_fraction,
            100.0 * check.first_attempt_fraction,
            check.mean_episode_reward,
            stackplay::sim::behaviour::towers_text(&check.towers)
        );
    }
    Ok(())
}

/// Arguments of `stackplay eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The policy directory.
    #[arg(long)]
    policy: PathBuf,
    /// Scene file [default: scenes/paper.ron].
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Objects to try, comma-separated [default: the scene's themes].
    #[arg(long, value_delimiter = ',')]
    objects: Vec<String>,
    /// Timesteps (attempts) per object.
    #[arg(long, default_value_t = 1000, value_parser = super::count::<usize>(1, stackplay::limits::MAX_ATTEMPTS))]
    steps: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The dataset directory to write.
    #[arg(long)]
    out: PathBuf,
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    rerun: RerunArgs,
}

/// Lets the policy play with each object and writes the logs as a dataset.
pub fn eval(args: EvalArgs) -> Result<()> {
    super::check_out(&args.out, &[&args.policy])?;
    let scene = Scene::load(&scene_path(args.scene.as_deref()))?;
    let objects = scene.themes(&args.objects)?;
    let policy = ScenePolicy::load(&args.policy, &scene)?;
    let recorder = args.rerun.open("stackplay eval")?;
    let hooks = stackplay::recording::hooks(recorder.as_ref(), RecContext::Eval);
    let stop = StopSignal::ctrl_c()?;
    let bar = Bar::new(
        (args.steps * objects.len()) as u64,
        args.quiet,
        "eval",
        Count::Attempts,
    );
    let job = EvalJob {
        scene: &scene,
        policy: &policy,
        policy_dir: &args.policy,
        objects: &args.objects,
        attempts: args.steps,
        seed: args.seed,
        hooks: &hooks,
    };
    let ds = evaluate(job, &Observers(vec![&bar, &stop]))?;
    drop(hooks);
    bar.bar.finish_and_clear();
    ds.write(&args.out)?;
    super::finish_recording(recorder)?;
    for o in &ds.objects {
        let s = stackplay::sim::behaviour::RunSummary::of(
            &o.name,
            &o.records,
            scene.file.tower.objects,
        );
        if !args.quiet {
            println!(
                "{:<12} {} attempts, {} episodes, stacked {:.1}%{}",
                o.name,
                s.attempts,
                s.episodes,
                100.0 * s.stacked_fraction,
                stackplay::sim::behaviour::towers_text(&s.towers)
            );
        }
    }
    println!("dataset written to {}", args.out.display());
    Ok(())
}
