//! One repetition of one order: the first network on the start classes, then per candidate
//! the judgement, the class list's update and the stage's training.

use rand_chacha::ChaCha8Rng;

use super::result::{RepRun, Stage};
use super::{CurriculumSpec, Strategy};
use crate::dataset::Dataset;
use crate::dataset::encode::{Encoded, Standardizer};
use crate::novelty::cnn::{Activation, CnnShape, HIDDEN, argmax_rows};
use crate::novelty::detect::{Judgement, judge_with_floor, majority, spread};
use crate::novelty::encoder::Encoder;
use crate::novelty::experiment::{DEV_EPISODES, NoveltyError, Truth, encode_objects};
use crate::novelty::pretext::{pretext_classes_for, pretext_set};
use crate::novelty::rule::{
    DecisionRule, ThresholdChoice, calibration_rng, d_calibration_values, quantile_threshold,
};
use crate::novelty::training::Training;
use crate::observe::reports::EmbeddingRow;
use crate::observe::{Observer, Report, StageReport};
use crate::seeds::episode_seed;

/// Every object's encoded episodes (raw and standardized on the start classes' training
/// episodes), shared by all orders and repetitions.
pub(super) struct Prepared {
    names: Vec<String>,
    kinds: Vec<String>,
    raw: Vec<Encoded>,
    standardized: Vec<Encoded>,
    /// Per object: its episodes less the held-out ones.
    train_eps: Vec<usize>,
    width: usize,
    channels: usize,
}

impl Prepared {
    pub(super) fn new(ds: &Dataset, spec: &CurriculumSpec) -> Result<Self, NoveltyError> {
        let raw = encode_objects(ds, spec.features)?;
        let mut train_eps = Vec::new();
        for (o, e) in ds.objects.iter().zip(&raw) {
            if e.len() <= DEV_EPISODES {
                return Err(NoveltyError::TooFewEpisodes {
                    object: o.name.clone(),
                    episodes: e.len(),
                    needed: DEV_EPISODES + 1,
                });
            }
            train_eps.push(e.len() - DEV_EPISODES);
        }
        let names: Vec<String> = ds.objects.iter().map(|o| o.name.clone()).collect();
        let start: Vec<Vec<usize>> = spec
            .start
            .iter()
            .filter_map(|s| names.iter().position(|n| n == s))
            .map(|i| vec![i])
            .collect();
        let mut p = Self {
            kinds: ds.objects.iter().map(|o| o.kind().to_owned()).collect(),
            names,
            width: raw.first().map_or(0, |e| e.width),
            channels: spec.features.len(),
            standardized: Vec::new(),
            train_eps,
            raw,
        };
        let std = Standardizer::fit(&p.training_set(&start, &p.raw).0);
        p.standardized = p.raw.iter().map(|e| std.apply(e)).collect();
        Ok(p)
    }

    /// The training episodes of `classes` from `inputs`, class by class, as many of each
    /// as the smallest class has (a class's objects taking turns), with their labels.
    fn training_set(&self, classes: &[Vec<usize>], inputs: &[Encoded]) -> (Encoded, Vec<u32>) {
        let pools: Vec<Vec<(usize, usize)>> = classes
            .iter()
            .map(|objs| {
                let most = objs.iter().map(|&o| self.train_eps[o]).max().unwrap_or(0);
                (0..most)
                    .flat_map(|i| objs.iter().map(move |&o| (o, i)))
                    .filter(|&(o, i)| i < self.train_eps[o])
                    .collect()
            })
            .collect();
        let m = pools.iter().map(Vec::len).min().unwrap_or(0);
        self.gather(&pools, m, inputs)
    }

    /// The held-out episodes of `classes`' objects, with their class labels.
    fn held_out(&self, classes: &[Vec<usize>]) -> (Encoded, Vec<u32>) {
        let pools: Vec<Vec<(usize, usize)>> = classes
            .iter()
            .map(|objs| {
                objs.iter()
                    .flat_map(|&o| (self.train_eps[o]..self.raw[o].len()).map(move |i| (o, i)))
                    .collect()
            })
            .collect();
        let mut data = Vec::new();
        let mut labels = Vec::new();
        for (c, pool) in pools.iter().enumerate() {
            for &(o, i) in pool {
                data.extend_from_slice(self.standardized[o].row(i));
                labels.push(c as u32);
            }
        }
        (self.encoded(data, labels.len()), labels)
    }

    fn gather(
        &self,
        pools: &[Vec<(usize, usize)>],
        m: usize,
        inputs: &[Encoded],
    ) -> (Encoded, Vec<u32>) {
        let mut data = Vec::new();
        let mut labels = Vec::new();
        for (c, pool) in pools.iter().enumerate() {
            for &(o, i) in &pool[..m.min(pool.len())] {
                data.extend_from_slice(inputs[o].row(i));
                labels.push(c as u32);
            }
        }
        (self.encoded(data, labels.len()), labels)
    }

    fn encoded(&self, data: Vec<f32>, n: usize) -> Encoded {
        Encoded {
            width: self.width,
            data,
            episodes: (0..n as u32).collect(),
        }
    }
}

/// The classes of a curriculum as they stand: each a list of object indices.
type Classes = Vec<Vec<usize>>;

/// A fresh network for `n` classes (seeded by `seed`); with one class, one that trains
/// against its pretext classes (see [`crate::novelty::pretext`]).
fn fresh_network(
    p: &Prepared,
    spec: &CurriculumSpec,
    n: usize,
    activation: Activation,
    seed: u64,
) -> Result<Encoder, NoveltyError> {
    let pretext = pretext_classes_for(n);
    let shape = CnnShape::new(p.width, p.channels, n + pretext)?;
    Ok(Encoder::new(spec.encoder, shape, activation, seed)?.with_pretext(pretext)?)
}

/// Trains `cnn` on `classes` for one stage (with its pretext classes, where it has them).
fn train_stage(
    p: &Prepared,
    training: &Training,
    cnn: &mut Encoder,
    classes: &Classes,
    seed: u64,
) -> Result<(), NoveltyError> {
    let (mut x, mut labels) = p.training_set(classes, &p.standardized);
    if cnn.pretext() > 0 {
        (x, labels) = pretext_set(&x, p.channels);
    }
    training.run(cnn, &x, &labels, seed)?;
    Ok(())
}

/// Share of `classes`' held-out episodes the network puts in their class.
fn held_out_accuracy(p: &Prepared, cnn: &Encoder, classes: &Classes) -> Result<f64, NoveltyError> {
    let (x, labels) = p.held_out(classes);
    let predicted = cnn.predict(&x)?;
    let right = predicted
        .iter()
        .zip(&labels)
        .filter(|(a, b)| a == b)
        .count();
    Ok(right as f64 / labels.len().max(1) as f64)
}

/// What judging a candidate gave: the class it voted for, the test, and T.
struct Verdict {
    class: usize,
    judgement: Judgement,
    threshold: f64,
}

/// Judges `cand` against the classes: the class its batch votes for, D against that
/// class's episodes, and T (fixed, or calibrated on the classes alone).
fn judge_candidate(
    p: &Prepared,
    spec: &CurriculumSpec,
    cnn: &Encoder,
    classes: &Classes,
    cand: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Verdict, NoveltyError> {
    let test = |o: usize| -> Result<Vec<f32>, NoveltyError> {
        let inputs = if spec.protocol.embeddings_from_raw() {
            &p.raw[o]
        } else {
            &p.standardized[o]
        };
        Ok(cnn.outputs(inputs)?.embeddings)
    };
    let class_emb: Vec<Vec<f32>> = classes
        .iter()
        .map(|objs| {
            objs.iter()
                .map(|&o| test(o))
                .collect::<Result<Vec<_>, _>>()
                .map(|v| v.concat())
        })
        .collect::<Result<_, _>>()?;
    let n = classes.len();
    let votes = argmax_rows(&cnn.outputs(&p.standardized[cand])?.logits, n);
    let class = majority(&votes, n) as usize;
    let mut floor = vec![0.0; HIDDEN];
    for e in &class_emb {
        for (f, s) in floor.iter_mut().zip(spread(e, HIDDEN)) {
            *f += s / n as f64;
        }
    }
    let params = spec.protocol.params(match spec.threshold {
        ThresholdChoice::Fixed(t) => t,
        ThresholdChoice::Auto { .. } => 0.0,
    });
    let judgement = judge_with_floor(
        &class_emb[class],
        &test(cand)?,
        HIDDEN,
        &params,
        Some(&floor),
    );
    let threshold = match spec.threshold {
        ThresholdChoice::Fixed(t) => t,
        ThresholdChoice::Auto { alpha } => {
            let known: Vec<&[f32]> = class_emb.iter().map(Vec::as_slice).collect();
            quantile_threshold(
                &d_calibration_values(&known, HIDDEN, &params, &floor, rng),
                alpha,
            )
        }
    };
    Ok(Verdict {
        class,
        judgement,
        threshold,
    })
}

/// Reports a stage to the observer: the verdict and the test embeddings of the objects
/// `met` so far, from `cnn` after the stage's training.
fn report_stage(
    p: &Prepared,
    spec: &CurriculumSpec,
    training: &Training,
    (stage, cnn, met): (usize, &Encoder, &[usize]),
    verdict: Option<String>,
) -> Result<(), NoveltyError> {
    let mut embeddings = Vec::new();
    for &o in met {
        let inputs = if spec.protocol.embeddings_from_raw() {
            &p.raw[o]
        } else {
            &p.standardized[o]
        };
        let e = cnn.outputs(inputs)?.embeddings;
        for (i, v) in e.chunks(HIDDEN).enumerate() {
            embeddings.push(EmbeddingRow {
                repetition: training.rep,
                object: o,
                episode: inputs.episodes[i],
                values: v.to_vec(),
            });
        }
    }
    training
        .observer
        .report(&Report::CurriculumStage(&StageReport {
            order: training.label,
            rep: training.rep,
            stage,
            objects: &p.names,
            start: &spec.start,
            verdict,
            embeddings,
        }));
    Ok(())
}

/// The name of a class: its objects joined by `+`.
fn class_name(p: &Prepared, objs: &[usize]) -> String {
    let names: Vec<&str> = objs.iter().map(|&o| p.names[o].as_str()).collect();
    names.join("+")
}

/// One repetition of order `order` of `spec`.
pub(super) fn run_order(
    p: &Prepared,
    spec: &CurriculumSpec,
    order: usize,
    rep: usize,
    observer: &dyn Observer,
) -> Result<RepRun, NoveltyError> {
    let index = |name: &String| p.names.iter().position(|n| n == name).unwrap_or(0);
    let start: Vec<usize> = spec.start.iter().map(index).collect();
    let mut classes: Classes = start.iter().map(|&o| vec![o]).collect();
    let rep_seed = episode_seed(spec.seed, rep as u64);
    let label = spec.orders[order].join("-");
    let activation = spec.protocol.activation();
    let seed0 = episode_seed(rep_seed, 0);
    let mut cnn = fresh_network(p, spec, classes.len(), activation, seed0)?;
    let training = Training {
        protocol: spec.protocol,
        epochs: spec.epochs,
        until_loss: spec.until_loss,
        label: &label,
        rep,
        observer,
    };
    train_stage(p, &training, &mut cnn, &classes, seed0)?;
    let start_classes = classes.clone();
    let start_dev_accuracy = held_out_accuracy(p, &cnn, &start_classes)?;
    let report = |stage: usize, cnn: &Encoder, met: &[usize], verdict: Option<String>| {
        report_stage(p, spec, &training, (stage, cnn, met), verdict)
    };
    report(0, &cnn, &start, None)?;
    let mut rng = calibration_rng(rep_seed, DecisionRule::Paper);
    let mut met: Vec<usize> = start.clone();
    let mut stages = Vec::new();
    for (k, name) in spec.orders[order].iter().enumerate() {
        let cand = index(name);
        let v = judge_candidate(p, spec, &cnn, &classes, cand, &mut rng)?;
        let novel = v.judgement.novel_at(v.threshold);
        let truth = if met.iter().any(|&o| p.kinds[o] == p.kinds[cand]) {
            Truth::Known
        } else {
            Truth::Novel
        };
        let most_similar = class_name(p, &classes[v.class]);
        let seed = episode_seed(rep_seed, k as u64 + 1);
        if novel {
            classes.push(vec![cand]);
        } else {
            classes[v.class].push(cand);
        }
        cnn = match (spec.strategy, novel) {
            (Strategy::Retrain, _) => fresh_network(p, spec, classes.len(), activation, seed)?,
            (Strategy::Finetune, true) => cnn.with_one_more_class(seed)?,
            (Strategy::Finetune, false) => cnn,
        };
        train_stage(p, &training, &mut cnn, &classes, seed)?;
        met.push(cand);
        let text = format!(
            "stage {}: {name} judged {} (most like {most_similar}, D {:.3}, T {:.3})",
            k + 1,
            if novel { "NOVEL" } else { "known" },
            v.judgement.dissimilarity,
            v.threshold
        );
        report(k + 1, &cnn, &met, Some(text))?;
        stages.push(Stage {
            candidate: name.clone(),
            truth,
            most_similar,
            novel,
            dissimilarity: v.judgement.dissimilarity,
            threshold: v.threshold,
            classes: classes.iter().map(|c| class_name(p, c)).collect(),
            dev_accuracy: held_out_accuracy(p, &cnn, &classes)?,
            start_dev_accuracy: held_out_accuracy(p, &cnn, &start_classes)?,
        });
    }
    Ok(RepRun {
        order,
        rep,
        start_dev_accuracy,
        stages,
    })
}
