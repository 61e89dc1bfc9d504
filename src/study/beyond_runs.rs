//! The study's runs beyond the paper: the curriculum over every order of its candidates,
//! and a second suite of experiments (a one-class start, size features) on some datasets.

use std::collections::BTreeMap;

use super::StudyError;
use super::plan::{Sizes, Study};
use super::steps::{experiment_error, experiment_template, stage};
use super::summary::{ExperimentSummary, OrderSummary};
use crate::dataset::Dataset;
use crate::dataset::encode::FeatureSet;
use crate::novelty::curriculum::{CurriculumSpec, Strategy, all_orders, run_curriculum};
use crate::novelty::experiment::{EncoderKind, ExperimentSpec, NoveltyError, run_experiments};
use crate::novelty::rule::ThresholdChoice;
use crate::novelty::suite::Suite;
use crate::observe::Observer;

/// Per dataset of the study's `beyond.on`, the beyond suite's experiments by name (at the
/// study's protocol, threshold and novelty sizes); none without a `beyond`.
pub(super) fn beyond_experiments(
    study: &Study,
    sz: Sizes,
    seed: u64,
    datasets: &[(String, Dataset)],
    observer: &dyn Observer,
) -> Result<BTreeMap<String, BTreeMap<String, ExperimentSummary>>, StudyError> {
    let mut out = BTreeMap::new();
    let Some(b) = &study.file.beyond else {
        return Ok(out);
    };
    let suite = Suite::load(&study.resolve(std::path::Path::new(&b.suite)))?;
    let template = ExperimentSpec {
        protocol: study.file.protocol,
        until_loss: sz.until_loss,
        ..experiment_template(sz, study.file.threshold, seed)
    };
    for (name, ds) in datasets.iter().filter(|(n, _)| b.on.contains(n)) {
        let specs = suite.specs(&template);
        let epochs: usize = specs.iter().map(|s| s.reps * s.epochs).sum();
        stage(observer, &format!("beyond {name}"), epochs as u64)?;
        let mut per = BTreeMap::new();
        run_experiments(ds, &specs, observer, |r| {
            per.insert(
                r.name.clone(),
                ExperimentSummary::of(r, suite.entry(&r.name)),
            );
        })
        .map_err(|e| experiment_error(name, e))?;
        out.insert(name.clone(), per);
    }
    Ok(out)
}

/// Per dataset and strategy, the study's curriculum over every order of its candidates
/// (at the study's protocol and novelty sizes); none without a `curriculum`.
pub(super) fn curricula(
    study: &Study,
    (quick, seed): (bool, u64),
    sz: Sizes,
    datasets: &[(String, Dataset)],
    observer: &dyn Observer,
) -> Result<BTreeMap<String, BTreeMap<String, Vec<OrderSummary>>>, StudyError> {
    let mut out = BTreeMap::new();
    let Some(c) = &study.file.curriculum else {
        return Ok(out);
    };
    for (name, ds) in datasets.iter().filter(|(n, _)| c.on.contains(n)) {
        let mut per = BTreeMap::new();
        for strategy in Strategy::ALL {
            let spec = CurriculumSpec {
                start: c.start.clone(),
                orders: if quick {
                    c.quick_orders.of(&c.candidates)
                } else {
                    all_orders(&c.candidates)
                },
                strategy,
                features: FeatureSet::All,
                protocol: study.file.protocol,
                encoder: EncoderKind::Cnn,
                threshold: ThresholdChoice::Fixed(study.file.threshold),
                reps: if quick { c.quick_reps } else { sz.reps },
                seed,
                epochs: sz.epochs,
                until_loss: sz.until_loss,
                threads: 0,
            };
            let units = crate::novelty::curriculum::total_epochs(&spec);
            stage(
                observer,
                &format!("curriculum {name} {}", strategy.name()),
                units,
            )?;
            let r = run_curriculum(ds, &spec, observer).map_err(|e| match e {
                NoveltyError::Stopped => StudyError::Stopped,
                other => StudyError::Novelty(other),
            })?;
            per.insert(
                strategy.name().to_owned(),
                r.orders.iter().map(OrderSummary::of).collect(),
            );
        }
        out.insert(name.clone(), per);
    }
    Ok(out)
}
