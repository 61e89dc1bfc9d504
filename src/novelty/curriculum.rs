//! The curriculum of the paper's future work: the classifier learns each class it finds.
//!
//! A curriculum starts from known classes (`start`) and meets the candidates one at a time,
//! in an order. At each stage the next candidate's batch (all its episodes) is judged
//! against the class its episodes vote for, as in an experiment. A batch judged novel
//! becomes a new class: the softmax head grows by one (`finetune`: the network keeps its
//! weights and trains on; `retrain`: a fresh network trains on every class). A batch judged
//! known is merged into the class it voted for. Either way the network then trains on the
//! classes as they stand, and its accuracy on every class's held-out episodes (the last
//! [`DEV_EPISODES`] of each object, never trained on) shows what it kept and what it lost.
//!
//! A candidate is truly novel when no object met before it (a start class or an earlier
//! candidate, whatever its verdict) is of its kind. The same repetition seeds the same
//! first network in every order, so orders compare pairwise.

mod request;
mod result;
mod stage;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::encoder::EncoderKind;
use super::experiment::{NoveltyError, Protocol};
use super::rule::ThresholdChoice;
use crate::dataset::Dataset;
use crate::dataset::encode::FeatureSet;
use crate::observe::Observer;

pub use request::{CurriculumRequest, RESULT_FILE, write_result};
pub use result::{CurriculumResult, OrderResult, RepRun, Stage, StageSummary};
use stage::{Prepared, run_order};

/// What a curriculum does with a class it finds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase", try_from = "String")]
pub enum Strategy {
    /// The network keeps its weights (its head grown by one for a new class) and trains on.
    Finetune,
    /// A fresh network is trained on every class as they stand.
    Retrain,
}

impl Strategy {
    /// Both strategies, in report order.
    pub const ALL: [Self; 2] = [Self::Finetune, Self::Retrain];

    /// Its name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Finetune => "finetune",
            Self::Retrain => "retrain",
        }
    }
}

impl std::str::FromStr for Strategy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|x| x.name() == s)
            .ok_or_else(|| format!("unknown strategy {s:?} (finetune | retrain)"))
    }
}

impl TryFrom<String> for Strategy {
    type Error = String;
    fn try_from(s: String) -> Result<Self, String> {
        s.parse()
    }
}

/// One curriculum run: its classes, orders and the classifier's settings.
#[derive(Debug, Clone, PartialEq)]
pub struct CurriculumSpec {
    /// The classes known at the start (object names of the dataset).
    pub start: Vec<String>,
    /// The orders in which candidates come (each a list of object names).
    pub orders: Vec<Vec<String>>,
    /// What happens to a class that is found.
    pub strategy: Strategy,
    /// Features the classifier sees.
    pub features: FeatureSet,
    /// Method variant (activation, training, the test's formula).
    pub protocol: Protocol,
    /// The network that encodes the episodes.
    pub encoder: EncoderKind,
    /// Threshold T: fixed, or calibrated at every stage on the classes known then.
    pub threshold: ThresholdChoice,
    /// Repetitions of every order.
    pub reps: usize,
    /// Seed from which every repetition's and stage's seed is derived.
    pub seed: u64,
    /// Training epochs of every stage (at most, with `until_loss`).
    pub epochs: usize,
    /// Ends a stage's training at the first epoch whose mean loss is at or below this.
    pub until_loss: Option<f32>,
    /// Threads (0 = all cores); repetitions run in parallel on them.
    pub threads: usize,
}

/// Every order of `candidates` (n! of them), the given order first.
pub fn all_orders(candidates: &[String]) -> Vec<Vec<String>> {
    if candidates.len() <= 1 {
        return vec![candidates.to_vec()];
    }
    let mut out = Vec::new();
    for (i, first) in candidates.iter().enumerate() {
        let mut rest = candidates.to_vec();
        rest.remove(i);
        for mut tail in all_orders(&rest) {
            tail.insert(0, first.clone());
            out.push(tail);
        }
    }
    out
}

/// The orders `text` names: `all` (every order of the dataset's objects that are not
/// start classes, in dataset order first) or one comma-separated list.
pub fn orders_named(text: &str, start: &[String], ds: &Dataset) -> Vec<Vec<String>> {
    if text == "all" {
        let rest: Vec<String> = ds
            .object_names()
            .into_iter()
            .filter(|n| !start.iter().any(|s| s == n))
            .map(str::to_owned)
            .collect();
        return all_orders(&rest);
    }
    vec![
        text.split(',')
            .map(|s| s.trim().to_owned())
            .filter(|s| !s.is_empty())
            .collect(),
    ]
}

impl CurriculumSpec {
    /// Errors on settings that cannot give a result.
    pub fn validate(&self, ds: &Dataset) -> Result<(), NoveltyError> {
        let bad = |what: String| {
            Err(NoveltyError::Spec {
                name: "curriculum".into(),
                what,
            })
        };
        if self.reps == 0 || self.epochs == 0 {
            return bad(format!(
                "{} repetitions of {} epochs: both must be at least 1",
                self.reps, self.epochs
            ));
        }
        if self.start.is_empty() {
            return Err(NoveltyError::NoKnown);
        }
        match self.threshold {
            ThresholdChoice::Fixed(t) if !(t.is_finite() && t >= 0.0) => {
                return bad(format!("threshold {t}: expected a finite number >= 0"));
            }
            ThresholdChoice::Auto { alpha } if !(alpha > 0.0 && alpha < 1.0) => {
                return bad(format!(
                    "calibration share {alpha}: expected a number strictly between 0 and 1"
                ));
            }
            _ => {}
        }
        let names = ds.object_names().join(", ");
        for name in self.start.iter().chain(self.orders.iter().flatten()) {
            if ds.object(name).is_none() {
                return Err(NoveltyError::UnknownObject {
                    name: name.clone(),
                    available: names,
                });
            }
        }
        for order in &self.orders {
            if let Some(dup) = order
                .iter()
                .enumerate()
                .find(|(i, o)| self.start.contains(o) || order[..*i].contains(o))
            {
                return bad(format!(
                    "{} comes twice (a start class or twice in the order {})",
                    dup.1,
                    order.join(",")
                ));
            }
        }
        if self.orders.is_empty() || self.orders.iter().any(Vec::is_empty) {
            return bad("no candidates to meet: give an order".into());
        }
        Ok(())
    }
}

/// Runs every order `spec.reps` times (repetitions in parallel), reporting every epoch to
/// `observer`; a stop request ends it with [`NoveltyError::Stopped`].
pub fn run_curriculum(
    ds: &Dataset,
    spec: &CurriculumSpec,
    observer: &dyn Observer,
) -> Result<CurriculumResult, NoveltyError> {
    spec.validate(ds)?;
    let p = Prepared::new(ds, spec)?;
    let jobs: Vec<(usize, usize)> = (0..spec.orders.len())
        .flat_map(|o| (0..spec.reps).map(move |r| (o, r)))
        .collect();
    let runs: Vec<RepRun> = super::cnn::with_threads(spec.threads, || {
        jobs.par_iter()
            .map(|&(o, rep)| run_order(&p, spec, o, rep, observer))
            .collect::<Result<Vec<_>, _>>()
    })
    .map_err(|e| NoveltyError::Threads(e.to_string()))??;
    Ok(CurriculumResult::of(spec, runs))
}

/// Epochs a curriculum trains at most (for progress bars): every stage of every order and
/// repetition.
pub fn total_epochs(spec: &CurriculumSpec) -> u64 {
    let stages: usize = spec.orders.iter().map(|o| o.len() + 1).sum();
    (stages * spec.reps * spec.epochs) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_order_of_three_candidates_once() {
        let c: Vec<String> = ["a", "b", "c"].map(String::from).to_vec();
        let all = all_orders(&c);
        assert_eq!(all.len(), 6);
        assert_eq!(all[0], c);
        let mut sorted = all.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), 6);
        assert!(all.iter().all(|o| {
            let mut s = o.clone();
            s.sort();
            s == c
        }));
    }
}
