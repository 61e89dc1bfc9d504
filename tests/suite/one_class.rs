//! The one-class start of the paper's future work: with a single known class the
//! classifier learns a self-supervised pretext task (the class's episodes against their
//! transformations), and novelty experiments and curricula start from it.

use std::sync::Mutex;

use stackplay::dataset::encode::FeatureSet;
use stackplay::dataset::{Dataset, Provenance};
use stackplay::novelty::curriculum::{CurriculumSpec, Strategy, run_curriculum};
use stackplay::novelty::experiment::{
    EncoderKind, ExperimentSpec, Protocol, ThresholdChoice, Truth, run_experiment,
};
use stackplay::observe::{Observer, Report, Silent};

use crate::common::{centred_object as object, paper_scene};

/// Every epoch's mean loss, in the order reported (one repetition at a time).
#[derive(Default)]
struct Losses(Mutex<Vec<f32>>);

impl Observer for Losses {
    fn report(&self, report: &Report<'_>) {
        if let Report::CnnEpoch { loss, .. } = report {
            self.0.lock().expect("lock").push(*loss);
        }
    }
}

fn dataset() -> Dataset {
    let sc = paper_scene();
    let objects = vec![
        object(&sc, "cube", 60, 3),
        object(&sc, "sphere", 60, 5),
        object(&sc, "small_cube", 60, 7),
    ];
    Dataset::new(Provenance::default(), objects).expect("dataset")
}

#[test]
fn one_known_class_learns_its_pretext_task_and_judges_every_object() {
    let ds = dataset();
    let mut spec = ExperimentSpec::new("cube only", vec!["cube".into()], FeatureSet::All);
    (spec.reps, spec.epochs, spec.threads) = (1, 60, 1);
    spec.protocol = Protocol::Robust;
    let losses = Losses::default();
    let r = run_experiment(&ds, &spec, &losses).expect("experiment");
    let losses = losses.0.into_inner().expect("lock");
    assert_eq!(losses.len(), 60);
    // four classes alike at first (the class and its three transformations): about ln 4,
    // where a softmax over one class would start (and stay) at 0
    assert!(
        (losses[0] - 4f32.ln()).abs() < 0.3,
        "first loss {}",
        losses[0]
    );
    assert!(
        losses[59] < 0.2,
        "the pretext task is learnt: last loss {}",
        losses[59]
    );
    // the pretext classes are hidden: one class in the confusion, every dev episode in it
    assert_eq!(r.known, ["cube"]);
    assert_eq!(r.confusion.counts, vec![vec![10]]);
    assert_eq!(r.dev_accuracy, 1.0);
    // every object is judged against the cube
    let truth = |name: &str| {
        r.candidates
            .iter()
            .find(|c| c.object == name)
            .expect(name)
            .truth
    };
    assert_eq!(truth("sphere"), Truth::Novel);
    assert_eq!(truth("small_cube"), Truth::Known);
    assert!(r.candidates.iter().all(|c| c.verdicts.len() == 1));
}

#[test]
fn a_curriculum_from_one_class_grows_to_two_when_it_finds_one() {
    let ds = dataset();
    for strategy in Strategy::ALL {
        let spec = CurriculumSpec {
            start: vec!["cube".into()],
            orders: vec![vec!["sphere".into(), "small_cube".into()]],
            strategy,
            features: FeatureSet::All,
            protocol: Protocol::Robust,
            encoder: EncoderKind::Cnn,
            threshold: ThresholdChoice::Fixed(25.0),
            reps: 1,
            seed: 0,
            epochs: 40,
            until_loss: None,
            threads: 1,
        };
        let r = run_curriculum(&ds, &spec, &Silent).expect("curriculum");
        let run = &r.orders[0].reps[0];
        let first = &run.stages[0];
        assert_eq!(first.truth, Truth::Novel);
        let expect: Vec<String> = if first.novel {
            vec!["cube".into(), "sphere".into()]
        } else {
            vec!["cube+sphere".into()]
        };
        assert_eq!(first.classes, expect, "{strategy:?}");
        // held-out accuracy is of the real classes only: with two it is a real share
        assert!((0.0..=1.0).contains(&first.dev_accuracy));
        assert_eq!(
            run.start_dev_accuracy, 1.0,
            "one class: every episode is in it"
        );
    }
}
