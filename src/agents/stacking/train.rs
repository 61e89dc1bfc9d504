//! Training a policy for a scene preset: the plan, how a run begins (fresh, resumed, or
//! fine-tuned from another policy), and the step loop with its checkpoint on a stop.

use super::*;
use crate::agents::policy::{load_trainer, read_meta, save_trainer};
use crate::agents::td3::Trainer;

/// What a training run needs from a scene preset, resolved.
#[derive(Debug, Clone)]
pub struct TrainPlan {
    /// Preset name.
    pub preset: String,
    /// The object trained on.
    pub theme: ObjectDef,
    /// Timesteps to train.
    pub steps: u64,
    /// Hand tremor (action units) the policy acts with afterwards.
    pub tremor: f32,
    /// Every hyperparameter.
    pub config: crate::agents::td3::Td3Config,
}

impl TrainPlan {
    /// The plan for preset `name` of `scene` with `algorithm`; `steps` overrides the preset's.
    pub fn new(
        scene: &Scene,
        name: &str,
        algorithm: crate::agents::td3::Algorithm,
        steps: Option<u64>,
    ) -> Result<Self, StackingError> {
        let p = scene.preset(name)?;
        let theme = match &p.theme {
            Some(t) => scene.theme(t)?.clone(),
            None => scene.destination.clone(),
        };
        let config = match algorithm {
            crate::agents::td3::Algorithm::Td3 => crate::agents::td3::Td3Config::td3(),
            crate::agents::td3::Algorithm::Ddpg => crate::agents::td3::Td3Config::ddpg(),
        };
        Ok(Self {
            preset: name.to_owned(),
            theme,
            steps: steps.unwrap_or(p.steps),
            tremor: p.tremor,
            config,
        })
    }

    /// Provenance written into `policy.json`: what the policy was trained on.
    pub fn info(&self, scene: &Scene) -> crate::agents::policy::PolicyInfo {
        crate::agents::policy::PolicyInfo {
            stacking: Some(crate::agents::policy::StackingInfo {
                scene_file: scene.path.display().to_string(),
                scene_name: scene.file.name.clone(),
                scene_hash: scene.hash.clone(),
                preset: self.preset.clone(),
                theme: self.theme.pred.clone(),
                tremor: self.tremor,
                noise: scene.file.noise,
                observation: scene.file.observation.layout(),
                parent: None,
            }),
        }
    }
}

/// How a training run begins.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrainStart<'a> {
    /// Fresh networks from the seed.
    Fresh,
    /// Continue the checkpoint in the job's `out` up to the plan's steps (`--resume`).
    Resume,
    /// The networks of the policy in this directory, on this scene and preset, with a fresh
    /// optimiser, replay buffer and random streams from the seed (`--init-from`).
    InitFrom(&'a Path),
}

impl<'a> TrainStart<'a> {
    /// The start that `--resume` and `--init-from` ask for (resuming wins: a resumed
    /// fine-tuning already holds its parent's networks).
    pub fn of(resume: bool, init_from: Option<&'a Path>) -> Self {
        match (resume, init_from) {
            (true, _) => Self::Resume,
            (false, Some(dir)) => Self::InitFrom(dir),
            (false, None) => Self::Fresh,
        }
    }
}

/// A training run of a scene preset: where it saves, how it begins.
#[derive(Debug, Clone, Copy)]
pub struct TrainJob<'a> {
    pub scene: &'a Scene,
    pub plan: &'a TrainPlan,
    pub seed: u64,
    /// The policy directory written (and read with [`TrainStart::Resume`]).
    pub out: &'a Path,
    pub start: TrainStart<'a>,
    pub hooks: &'a EnvHooks,
}

/// How a training run ended.
#[derive(Debug, Clone)]
pub enum TrainOutcome {
    /// All steps done; the policy is saved.
    Finished(Box<PolicyMeta>),
    /// Stopped on request at `step`; a checkpoint that `resume` continues is saved.
    Stopped { step: u64, meta: Box<PolicyMeta> },
}

/// Trains a policy for `job`, reporting every step to `observer`. A stop request saves a
/// checkpoint (weights, optimiser state, RNGs, replay buffer) that `resume` continues, so
/// an interrupted and resumed run ends with the same weights as an uninterrupted one.
pub fn train_preset(
    job: TrainJob<'_>,
    observer: &dyn Observer,
) -> Result<TrainOutcome, StackingError> {
    let plan = job.plan;
    let mut env = StackTask::with_hooks(job.scene, &plan.theme, job.hooks);
    let mut info = plan.info(job.scene);
    let mut trainer = match job.start {
        TrainStart::Resume => {
            // A resumed fine-tuning keeps naming its parent.
            set_parent(
                &mut info,
                read_meta(job.out)?.info.stacking.and_then(|s| s.parent),
            );
            load_trainer(job.out, env.obs_dim(), env.act_dim())?
        }
        TrainStart::Fresh => Trainer::new(env.obs_dim(), env.act_dim(), &plan.config, job.seed)?,
        TrainStart::InitFrom(dir) => {
            let mut trainer = Trainer::new(env.obs_dim(), env.act_dim(), &plan.config, job.seed)?;
            let parent = init_from(dir, job.scene, &mut trainer)?;
            set_parent(&mut info, Some(parent));
            trainer
        }
    };
    while trainer.steps_done() < plan.steps {
        if observer.should_stop() {
            let meta = save_trainer(job.out, &trainer, &info, true)?;
            return Ok(TrainOutcome::Stopped {
                step: trainer.steps_done(),
                meta: Box::new(meta),
            });
        }
        let step = trainer.step(&mut env)?;
        observer.report(&Report::TrainStep {
            info: &step,
            total: plan.steps,
        });
    }
    let meta = save_trainer(job.out, &trainer, &info, false)?;
    Ok(TrainOutcome::Finished(Box::new(meta)))
}

fn set_parent(
    info: &mut crate::agents::policy::PolicyInfo,
    parent: Option<crate::agents::policy::ParentPolicy>,
) {
    if let Some(s) = info.stacking.as_mut() {
        s.parent = parent;
    }
}

/// Loads the networks of the stacking policy in `dir` into `trainer`, refusing a policy
/// that observes other components than `scene` gives; what it was is returned.
fn init_from(
    dir: &Path,
    scene: &Scene,
    trainer: &mut Trainer,
) -> Result<crate::agents::policy::ParentPolicy, StackingError> {
    let meta = read_meta(dir)?;
    let Some(info) = meta.info.stacking.clone() else {
        return Err(StackingError::NotStacking(dir.to_path_buf()));
    };
    check_observation(dir, &info, scene)?;
    crate::agents::policy::init_networks(dir, &meta, trainer)?;
    Ok(crate::agents::policy::ParentPolicy {
        dir: dir.display().to_string(),
        scene_name: info.scene_name,
        preset: info.preset,
        theme: info.theme,
        steps: meta.steps,
    })
}
