//! One repetition of an experiment: the inputs every repetition shares (encoded,
//! standardized, split into training and dev-test episodes), then a classifier trained
//! on the known classes, evaluated on their dev-test episodes and judging every batch.

use super::*;
use crate::novelty::encoder::Encoder;
use crate::novelty::pretext::{pretext_classes_for, pretext_set};
use crate::novelty::rule::{
    DEFAULT_ALPHA, calibration_rng, d_calibration_values, quantile_threshold,
    score_calibration_values,
};

pub(super) struct RepOutcome {
    pub(super) epochs: usize,
    pub(super) dev_correct: usize,
    pub(super) dev_total: usize,
    pub(super) confusion: Vec<Vec<usize>>,
    pub(super) judgements: Vec<(u32, Judgement)>,
    /// Every rule's verdicts with its calibrated threshold, in [`DecisionRule::ALL`] order.
    pub(super) rules: Vec<RuleOutcome>,
    /// The experiment's own verdicts: its rule, at its threshold (fixed or calibrated).
    pub(super) verdict: RuleOutcome,
    pub(super) ood: OodPairs,
    pub(super) mahalanobis_identity: bool,
    pub(super) embeddings: Vec<EmbeddingRow>,
}

/// One rule's verdicts in one repetition: the threshold it used and, per object, the
/// statistic compared with it and the verdict.
#[derive(Debug, Clone)]
pub(super) struct RuleOutcome {
    pub(super) threshold: f64,
    pub(super) statistic: Vec<f64>,
    pub(super) novel: Vec<bool>,
}

/// Prepared, repetition-independent inputs.
pub(super) struct Prepared {
    pub(super) known_idx: Vec<usize>,
    pub(super) encoded: Vec<Encoded>,
    pub(super) standardized: Vec<Encoded>,
    pub(super) train: Encoded,
    pub(super) labels: Vec<u32>,
    pub(super) dev: Encoded,
    pub(super) dev_labels: Vec<u32>,
    pub(super) train_eps: usize,
    pub(super) truth: Vec<Truth>,
    pub(super) shape: CnnShape,
    /// The head's pretext classes: as [`pretext_classes_for`] says for the known classes.
    pub(super) pretext: usize,
}

pub(super) fn prepare(ds: &Dataset, spec: &ExperimentSpec) -> Result<Prepared, NoveltyError> {
    spec.validate()?;
    let known_idx = known_indices(ds, spec)?;
    let encoded = encode_objects(ds, spec.features)?;
    let train_eps = training_episodes(ds, &encoded, &known_idx)?;
    let part = |range: &dyn Fn(usize) -> std::ops::Range<usize>| {
        let parts: Vec<Encoded> = known_idx
            .iter()
            .map(|&i| encoded[i].slice(range(encoded[i].len())))
            .collect();
        Encoded::concat(&parts.iter().collect::<Vec<_>>())
    };
    let train_raw = part(&|_| 0..train_eps);
    let dev_raw = part(&|n| n - DEV_EPISODES..n);
    let class_labels = |per_class: usize| -> Vec<u32> {
        (0..known_idx.len() as u32)
            .flat_map(|c| std::iter::repeat_n(c, per_class))
            .collect()
    };
    let std = Standardizer::fit(&train_raw);
    let known_kinds: Vec<&str> = known_idx.iter().map(|&i| ds.objects[i].kind()).collect();
    let truth = ds
        .objects
        .iter()
        .map(|o| {
            if known_kinds.contains(&o.kind()) {
                Truth::Known
            } else {
                Truth::Novel
            }
        })
        .collect();
    let pretext = pretext_classes_for(known_idx.len());
    let (train, labels) = match pretext {
        0 => (std.apply(&train_raw), class_labels(train_eps)),
        _ => pretext_set(&std.apply(&train_raw), spec.features.len()),
    };
    let shape = CnnShape::new(
        train_raw.width,
        spec.features.len(),
        known_idx.len() + pretext,
    )?;
    Ok(Prepared {
        standardized: encoded.iter().map(|e| std.apply(e)).collect(),
        train,
        dev: std.apply(&dev_raw),
        labels,
        dev_labels: class_labels(DEV_EPISODES),
        known_idx,
        encoded,
        train_eps,
        truth,
        shape,
        pretext,
    })
}

/// Every object's episodes of `ds`, encoded with `features` (an error names the object).
pub(crate) fn encode_objects(
    ds: &Dataset,
    features: FeatureSet,
) -> Result<Vec<Encoded>, NoveltyError> {
    ds.objects
        .iter()
        .map(|o| {
            encode_episodes(&o.records, features).map_err(|source| NoveltyError::Encode {
                object: o.name.clone(),
                source,
            })
        })
        .collect()
}

/// The dataset indices of the known classes, sorted and without repeats; every known and
/// scored name must be one of the dataset's objects.
pub(super) fn known_indices(
    ds: &Dataset,
    spec: &ExperimentSpec,
) -> Result<Vec<usize>, NoveltyError> {
    let unknown = |name: &str| NoveltyError::UnknownObject {
        name: name.to_owned(),
        available: ds.object_names().join(", "),
    };
    let mut known_idx = Vec::new();
    for k in &spec.known {
        let i = ds
            .objects
            .iter()
            .position(|o| &o.name == k)
            .ok_or_else(|| unknown(k))?;
        if !known_idx.contains(&i) {
            known_idx.push(i);
        }
    }
    if known_idx.is_empty() {
        return Err(NoveltyError::NoKnown);
    }
    known_idx.sort_unstable();
    if let Some(s) = spec
        .scored
        .iter()
        .flatten()
        .find(|s| ds.object(s).is_none())
    {
        return Err(unknown(s));
    }
    Ok(known_idx)
}

/// Training episodes per known class: the smallest known class's episodes less the
/// [`DEV_EPISODES`] held out for the dev test, of which there must be at least one.
pub(super) fn training_episodes(
    ds: &Dataset,
    encoded: &[Encoded],
    known_idx: &[usize],
) -> Result<usize, NoveltyError> {
    let Some(&fewest) = known_idx.iter().min_by_key(|&&i| encoded[i].len()) else {
        return Err(NoveltyError::NoKnown);
    };
    let min_eps = encoded[fewest].len();
    if min_eps <= DEV_EPISODES {
        return Err(NoveltyError::TooFewEpisodes {
            object: ds.objects[fewest].name.clone(),
            episodes: min_eps,
            needed: DEV_EPISODES + 1,
        });
    }
    Ok(min_eps - DEV_EPISODES)
}

pub(super) fn rows(x: &[f32], dim: usize, range: std::ops::Range<usize>) -> &[f32] {
    &x[range.start * dim..range.end * dim]
}

/// The dev-test confusion matrix (rows: truth, columns: prediction).
pub(super) fn dev_confusion(truth: &[u32], predicted: &[u32], classes: usize) -> Vec<Vec<usize>> {
    let mut confusion = vec![vec![0usize; classes]; classes];
    for (&t, &y) in truth.iter().zip(predicted) {
        confusion[t as usize][y as usize] += 1;
    }
    confusion
}

/// AUROC and FPR95 of each OOD score, in the order of [`SCORE_NAMES`] (`None` where undefined).
type OodPairs = Vec<(Option<f64>, Option<f64>)>;

/// Each OOD score's AUROC and FPR95 on standardized inputs: the known classes' dev-test
/// episodes and the known-kind candidates against the truly novel candidates.
pub(super) fn ood_scores(
    cnn: &Encoder,
    p: &Prepared,
    std_out: &[Outputs],
) -> Result<(OodPairs, OodModel), NoveltyError> {
    let classes = p.known_idx.len();
    let train_out = cnn.outputs(&p.train)?;
    let model = OodModel::fit(&train_out.embeddings, &p.labels, HIDDEN, classes);
    let dev_out = cnn.outputs(&p.dev)?;
    let mut neg = model.scores(&dev_out.embeddings, &dev_out.logits, classes);
    let mut pos: [Vec<f64>; 4] = Default::default();
    for (o, out) in std_out.iter().enumerate() {
        if p.known_idx.contains(&o) {
            continue;
        }
        let sc = model.scores(&out.embeddings, &out.logits, classes);
        let target = if p.truth[o] == Truth::Novel {
            &mut pos
        } else {
            &mut neg
        };
        for (t, s) in target.iter_mut().zip(sc) {
            t.extend(s);
        }
    }
    let ood = (0..SCORE_NAMES.len())
        .map(|k| (auroc(&pos[k], &neg[k]), fpr_at_95_tpr(&pos[k], &neg[k])))
        .collect();
    Ok((ood, model))
}

pub(super) fn run_rep(
    ds: &Dataset,
    spec: &ExperimentSpec,
    p: &Prepared,
    rep: usize,
    observer: &dyn Observer,
) -> Result<RepOutcome, NoveltyError> {
    if observer.should_stop() {
        return Err(NoveltyError::Stopped);
    }
    let (cnn, epochs) = train_rep(spec, p, rep, observer)?;
    let dev_pred = cnn.predict(&p.dev)?;
    let dev_correct = p
        .dev_labels
        .iter()
        .zip(&dev_pred)
        .filter(|(a, b)| a == b)
        .count();
    let out = RepOutputs::of(&cnn, spec, p)?;
    let (ood, model) = ood_scores(&cnn, p, &out.standardized)?;
    let judgements = out.judgements(spec, p);
    let rules = out.rule_outcomes(spec, p, &cnn, &model, &judgements, rep)?;
    let verdict = own_verdict(spec, &judgements, &rules);
    let mut outcome = RepOutcome {
        epochs,
        dev_correct,
        dev_total: dev_pred.len(),
        confusion: dev_confusion(&p.dev_labels, &dev_pred, p.known_idx.len()),
        judgements,
        rules,
        verdict,
        ood,
        mahalanobis_identity: model.identity_fallback,
        embeddings: out.embedding_rows(p, rep),
    };
    observer.report(&Report::NoveltyRep(&rep_report(ds, spec, p, rep, &outcome)));
    if !spec.keep_embeddings {
        outcome.embeddings.clear();
    }
    Ok(outcome)
}

/// Trains one repetition's classifier (seeded by the experiment's seed and the repetition),
/// reporting each epoch; the classifier and the epochs it trained.
pub(super) fn train_rep(
    spec: &ExperimentSpec,
    p: &Prepared,
    rep: usize,
    observer: &dyn Observer,
) -> Result<(Encoder, usize), NoveltyError> {
    let seed = crate::seeds::episode_seed(spec.seed, rep as u64);
    let mut cnn = Encoder::new(spec.encoder, p.shape, spec.protocol.activation(), seed)?
        .with_pretext(p.pretext)?;
    let training = crate::novelty::training::Training {
        protocol: spec.protocol,
        epochs: spec.epochs,
        until_loss: spec.until_loss,
        label: &spec.name,
        rep,
        observer,
    };
    let epochs = training.run(&mut cnn, &p.train, &p.labels, seed)?;
    Ok((cnn, epochs))
}

/// One repetition's classifier outputs on every object: of the standardized inputs (votes,
/// OOD scores), and of the raw ones where the protocol takes its test embeddings there.
pub(super) struct RepOutputs {
    pub(super) standardized: Vec<Outputs>,
    pub(super) raw: Option<Vec<Outputs>>,
}

impl RepOutputs {
    fn of(cnn: &Encoder, spec: &ExperimentSpec, p: &Prepared) -> Result<Self, NoveltyError> {
        let all = |inputs: &[Encoded]| -> Result<Vec<Outputs>, NoveltyError> {
            Ok(inputs
                .iter()
                .map(|e| cnn.outputs(e))
                .collect::<Result<_, _>>()?)
        };
        Ok(Self {
            standardized: all(&p.standardized)?,
            raw: if spec.protocol.embeddings_from_raw() {
                Some(all(&p.encoded)?)
            } else {
                None
            },
        })
    }

    /// The embeddings the novelty test uses for object `o`.
    fn test_embeddings(&self, o: usize) -> &[f32] {
        match &self.raw {
            Some(r) => &r[o].embeddings,
            None => &self.standardized[o].embeddings,
        }
    }

    /// The known classes' mean within-class spread of the test embeddings.
    fn floor(&self, spec: &ExperimentSpec, p: &Prepared) -> Vec<f64> {
        known_spread(p, &|o| self.test_embeddings(o), &|o| {
            batch_range(spec, p, o)
        })
    }

    /// Per object, the known class its batch votes for and the test against that class.
    fn judgements(&self, spec: &ExperimentSpec, p: &Prepared) -> Vec<(u32, Judgement)> {
        let classes = p.known_idx.len();
        let params = spec.protocol.params(spec.threshold);
        let batch = |o: usize| batch_range(spec, p, o);
        let floor = self.floor(spec, p);
        self.standardized
            .iter()
            .enumerate()
            .map(|(o, out)| {
                let votes = argmax_rows(rows(&out.logits, classes, batch(o)), classes);
                let s = majority(&votes, classes);
                let so = p.known_idx[s as usize];
                let j = judge_with_floor(
                    rows(self.test_embeddings(so), HIDDEN, batch(so)),
                    rows(self.test_embeddings(o), HIDDEN, batch(o)),
                    HIDDEN,
                    &params,
                    Some(&floor),
                );
                (s, j)
            })
            .collect()
    }

    /// Every rule's verdicts on every object, each at the threshold calibrated on the known
    /// classes of this repetition (at the experiment's share, or [`DEFAULT_ALPHA`]).
    fn rule_outcomes(
        &self,
        spec: &ExperimentSpec,
        p: &Prepared,
        cnn: &Encoder,
        model: &OodModel,
        judgements: &[(u32, Judgement)],
        rep: usize,
    ) -> Result<Vec<RuleOutcome>, NoveltyError> {
        let alpha = spec.calibration.unwrap_or(DEFAULT_ALPHA);
        let rep_seed = crate::seeds::episode_seed(spec.seed, rep as u64);
        let classes = p.known_idx.len();
        let dev_out = cnn.outputs(&p.dev)?;
        let dev_scores = model.scores(&dev_out.embeddings, &dev_out.logits, classes);
        let scores: Vec<[Vec<f64>; 4]> = self
            .standardized
            .iter()
            .map(|o| model.scores(&o.embeddings, &o.logits, classes))
            .collect();
        let params = spec.protocol.params(spec.threshold);
        let floor = self.floor(spec, p);
        let known: Vec<&[f32]> = p
            .known_idx
            .iter()
            .map(|&k| rows(self.test_embeddings(k), HIDDEN, batch_range(spec, p, k)))
            .collect();
        let outcome = |rule: DecisionRule| {
            let mut rng = calibration_rng(rep_seed, rule);
            match rule.score_index() {
                None => {
                    let values = d_calibration_values(&known, HIDDEN, &params, &floor, &mut rng);
                    let t = quantile_threshold(&values, alpha);
                    RuleOutcome {
                        threshold: t,
                        statistic: judgements.iter().map(|(_, j)| j.dissimilarity).collect(),
                        novel: judgements.iter().map(|(_, j)| j.novel_at(t)).collect(),
                    }
                }
                Some(k) => {
                    let per_class: Vec<Vec<f64>> = dev_scores[k]
                        .chunks(DEV_EPISODES)
                        .map(<[f64]>::to_vec)
                        .collect();
                    let t =
                        quantile_threshold(&score_calibration_values(&per_class, &mut rng), alpha);
                    let statistic: Vec<f64> = scores
                        .iter()
                        .enumerate()
                        .map(|(o, s)| mean(&s[k][batch_range(spec, p, o)]))
                        .collect();
                    RuleOutcome {
                        threshold: t,
                        novel: statistic.iter().map(|&v| v > t).collect(),
                        statistic,
                    }
                }
            }
        };
        Ok(DecisionRule::ALL.into_iter().map(outcome).collect())
    }

    /// Every episode's test embedding, for the embeddings file and the panels' scatter.
    fn embedding_rows(&self, p: &Prepared, rep: usize) -> Vec<EmbeddingRow> {
        (0..p.encoded.len())
            .flat_map(|o| {
                self.test_embeddings(o)
                    .chunks(HIDDEN)
                    .enumerate()
                    .map(move |(i, v)| EmbeddingRow {
                        repetition: rep,
                        object: o,
                        episode: p.encoded[o].episodes[i],
                        values: v.to_vec(),
                    })
            })
            .collect()
    }
}

/// The experiment's own verdicts: its rule's calibrated ones with a calibration, else its
/// rule's statistic against the fixed T (for the paper's rule exactly the judgements').
fn own_verdict(
    spec: &ExperimentSpec,
    judgements: &[(u32, Judgement)],
    rules: &[RuleOutcome],
) -> RuleOutcome {
    let i = DecisionRule::ALL
        .iter()
        .position(|r| *r == spec.rule)
        .unwrap_or(0);
    let calibrated = &rules[i];
    if spec.calibration.is_some() {
        return calibrated.clone();
    }
    let t = spec.threshold;
    let novel = match spec.rule.score_index() {
        None => judgements.iter().map(|(_, j)| j.novel).collect(),
        Some(_) => calibrated.statistic.iter().map(|&v| v > t).collect(),
    };
    RuleOutcome {
        threshold: t,
        statistic: calibrated.statistic.clone(),
        novel,
    }
}

/// The episodes of object `o` that make its batch: all of them, or with `--batch held-out`
/// only those a known class did not train on.
pub(super) fn batch_range(spec: &ExperimentSpec, p: &Prepared, o: usize) -> std::ops::Range<usize> {
    let n = p.encoded[o].len();
    match spec.batch {
        BatchPolicy::HeldOut if p.known_idx.contains(&o) => p.train_eps..n,
        _ => 0..n,
    }
}

/// The known classes' mean within-class spread of the test embeddings (per dimension).
pub(super) fn known_spread<'e>(
    p: &Prepared,
    test_emb: &impl Fn(usize) -> &'e [f32],
    batch_range: &impl Fn(usize) -> std::ops::Range<usize>,
) -> Vec<f64> {
    let mut floor = vec![0.0; HIDDEN];
    for &k in &p.known_idx {
        let sd = crate::novelty::detect::spread(rows(test_emb(k), HIDDEN, batch_range(k)), HIDDEN);
        for (f, s) in floor.iter_mut().zip(sd) {
            *f += s / p.known_idx.len() as f64;
        }
    }
    floor
}

pub(super) fn rep_report<'a>(
    ds: &Dataset,
    spec: &'a ExperimentSpec,
    p: &Prepared,
    rep: usize,
    r: &'a RepOutcome,
) -> RepReport<'a> {
    let classes: Vec<String> = p
        .known_idx
        .iter()
        .map(|&i| ds.objects[i].name.clone())
        .collect();
    let verdicts = ds
        .objects
        .iter()
        .zip(&r.judgements)
        .zip(&p.truth)
        .zip(&r.verdict.novel)
        .map(|(((o, (s, j)), truth), &novel)| RepVerdict {
            object: o.name.clone(),
            most_similar: classes[*s as usize].clone(),
            novel,
            truth: *truth,
            dissimilarity: j.dissimilarity,
        })
        .collect();
    RepReport {
        experiment: &spec.name,
        rep,
        reps: spec.reps,
        objects: ds.objects.iter().map(|o| o.name.clone()).collect(),
        classes,
        verdicts,
        dev_accuracy: r.dev_correct as f64 / r.dev_total.max(1) as f64,
        confusion: &r.confusion,
        embeddings: &r.embeddings,
    }
}
