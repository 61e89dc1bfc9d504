//! An evaluation job: `stackplay eval` on a worker thread. Its feed holds each object's
//! records as they are made, for the evaluation panel's curves and table.

use std::path::PathBuf;
use std::sync::Arc;

use super::{Control, Feed, JobEnd, JobKind, Jobs};
use crate::agents::stacking::{EvalJob, ScenePolicy, StackingError, evaluate};
use crate::command::EvalCommand;
use crate::dataset::record::EpisodeRecord;
use crate::observe::{Observer, Report};
use crate::recording::Context;
use crate::scene::Scene;
use crate::sim::episodes::EnvError;

/// One object of an evaluation.
#[derive(Debug, Default, Clone)]
pub struct EvalObject {
    pub name: String,
    /// Its records so far, in order.
    pub records: Vec<EpisodeRecord>,
}

/// What the evaluation panel draws.
#[derive(Debug, Default)]
pub struct EvalFeed {
    pub title: String,
    /// Timesteps per object.
    pub attempts: usize,
    pub objects: Vec<EvalObject>,
    /// Where the dataset was written, once it is.
    pub written: Option<PathBuf>,
}

struct EvalObserver {
    feed: Feed<EvalFeed>,
    control: Control,
}

impl Observer for EvalObserver {
    fn report(&self, report: &Report<'_>) {
        let Report::Attempt { object, record, .. } = report else {
            return;
        };
        {
            let mut f = super::read(&self.feed);
            if let Some(o) = f.objects.iter_mut().find(|o| o.name == *object) {
                o.records.push(**record);
            }
        }
        self.control.wait_while_paused();
    }

    fn should_stop(&self) -> bool {
        self.control.stop.is_raised()
    }
}

/// Starts the evaluation `cmd` on `scene`, writing what `stackplay eval` writes with the
/// same arguments.
pub fn start(jobs: &mut Jobs, scene: &Scene, cmd: &EvalCommand) -> Result<(), String> {
    let policy_dir = cmd.policy.clone();
    let policy = ScenePolicy::load(&policy_dir, scene).map_err(|e| e.to_string())?;
    let names: Vec<String> = scene
        .themes(&cmd.objects)
        .map_err(|e| e.to_string())?
        .into_iter()
        .map(|o| o.pred)
        .collect();
    let feed = Arc::clone(&jobs.eval);
    let recorder = jobs.recorder();
    let scene = scene.clone();
    let cmd = cmd.clone();
    *super::read(&feed) = EvalFeed {
        title: format!(
            "{} on {}, {} timesteps each, seed {}",
            policy_dir.display(),
            names.join(", "),
            cmd.steps,
            cmd.seed
        ),
        attempts: cmd.steps,
        objects: names
            .iter()
            .map(|n| EvalObject {
                name: n.clone(),
                records: Vec::new(),
            })
            .collect(),
        written: None,
    };
    jobs.start(JobKind::Evaluate, move |control| {
        let hooks = crate::recording::hooks(recorder.as_ref(), Context::Eval);
        let observer = EvalObserver {
            feed: Arc::clone(&feed),
            control: control.clone(),
        };
        let job = EvalJob {
            scene: &scene,
            policy: &policy,
            policy_dir: &policy_dir,
            objects: &cmd.objects,
            attempts: cmd.steps,
            seed: cmd.seed,
            hooks: &hooks,
        };
        let out = cmd.out.clone();
        let ds = match evaluate(job, &observer) {
            Ok(ds) => ds,
            Err(StackingError::Env(EnvError::Stopped)) => {
                return JobEnd::stopped("evaluation stopped; nothing written".to_owned());
            }
            Err(e) => return JobEnd::failed(format!("evaluation failed: {e}")),
        };
        if let Err(e) = ds.write(&out) {
            return JobEnd::failed(format!("evaluation failed: {e}"));
        }
        if let Some(r) = &recorder {
            r.log_dataset(&ds);
        }
        super::read(&feed).written = Some(out.clone());
        JobEnd::finished(format!(
            "evaluated {} objects; dataset written to {}",
            ds.objects.len(),
            out.display()
        ))
    })
}
