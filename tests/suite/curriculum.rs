//! The curriculum of the paper's future work: a class found is learnt, a batch judged
//! known joins its class, and what the classifier keeps is measured on held-out episodes.

use stackplay::dataset::encode::FeatureSet;
use stackplay::dataset::{Dataset, DatasetObject, Provenance};
use stackplay::novelty::curriculum::{CurriculumSpec, Strategy, all_orders, run_curriculum};
use stackplay::novelty::experiment::{EncoderKind, Protocol, ThresholdChoice, Truth};
use stackplay::observe::Silent;

use crate::common::{centred_object as object, paper_scene};

fn spec(orders: Vec<Vec<String>>, strategy: Strategy) -> CurriculumSpec {
    CurriculumSpec {
        start: vec!["cube".into(), "sphere".into()],
        orders,
        strategy,
        features: FeatureSet::All,
        protocol: Protocol::Reference,
        encoder: EncoderKind::Cnn,
        threshold: ThresholdChoice::Fixed(25.0),
        reps: 2,
        seed: 0,
        epochs: 40,
        until_loss: None,
        threads: 1,
    }
}

fn names(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| (*s).to_owned()).collect()
}

#[test]
fn a_class_found_grows_the_classes_by_one_and_a_known_batch_joins_its_class() {
    let sc = paper_scene();
    let objects = vec![
        object(&sc, "cube", 60, 3),
        object(&sc, "sphere", 60, 3),
        object(&sc, "cylinder", 30, 5),
        object(&sc, "small_cube", 30, 5),
    ];
    let ds = Dataset::new(Provenance::default(), objects).expect("dataset");
    let candidates = names(&["cylinder", "small_cube"]);
    for strategy in Strategy::ALL {
        let r = run_curriculum(&ds, &spec(all_orders(&candidates), strategy), &Silent)
            .expect("curriculum");
        assert_eq!(r.orders.len(), 2);
        for o in &r.orders {
            for run in &o.reps {
                let mut classes = names(&["cube", "sphere"]);
                for st in &run.stages {
                    if st.novel {
                        classes.push(st.candidate.clone());
                    } else {
                        let c = classes
                            .iter_mut()
                            .find(|c| **c == st.most_similar)
                            .expect("the class it voted for");
                        *c = format!("{c}+{}", st.candidate);
                    }
                    assert_eq!(st.classes, classes, "{strategy:?} {:?}", o.order);
                    // a small cube is a cube: known whenever it comes; the cylinder's kind is new
                    let expect = if st.candidate == "small_cube" {
                        Truth::Known
                    } else {
                        Truth::Novel
                    };
                    assert_eq!(st.truth, expect);
                }
            }
            // the summary counts the repetitions' verdicts
            for (k, s) in o.stages.iter().enumerate() {
                let right = o
                    .reps
                    .iter()
                    .filter(|r| r.stages[k].novel == (r.stages[k].truth == Truth::Novel))
                    .count();
                assert_eq!(s.accuracy, right as f64 / o.reps.len() as f64);
            }
        }
        // the same repetition starts from the same network in every order
        let firsts: Vec<f64> = r
            .orders
            .iter()
            .map(|o| o.reps[0].start_dev_accuracy)
            .collect();
        assert_eq!(firsts[0], firsts[1]);
    }
}

/// `cube` whose last 10 episodes are the sphere's first 10, renumbered as the cube's.
fn cube_with_sphere_tail(cube: &DatasetObject, sphere: &DatasetObject) -> DatasetObject {
    let episodes: Vec<u32> = {
        let mut e: Vec<u32> = cube.records.iter().map(|r| r.episode).collect();
        e.dedup();
        e
    };
    let tail_from = episodes[episodes.len() - 10];
    let mut records: Vec<_> = cube
        .records
        .iter()
        .filter(|r| r.episode < tail_from)
        .cloned()
        .collect();
    let mut sphere_eps: Vec<u32> = sphere.records.iter().map(|r| r.episode).collect();
    sphere_eps.dedup();
    for (k, &e) in sphere_eps[..10].iter().enumerate() {
        for r in sphere.records.iter().filter(|r| r.episode == e) {
            let mut r = *r;
            r.episode = tail_from + k as u32;
            r.theme_type = cube.type_id;
            records.push(r);
        }
    }
    let mut o = DatasetObject::new("cube", cube.type_id, records);
    o.kind = cube.kind.clone();
    o
}

#[test]
fn what_the_classifier_keeps_is_measured_on_the_held_out_episodes_only() {
    let sc = paper_scene();
    let (cube, sphere) = (object(&sc, "cube", 60, 3), object(&sc, "sphere", 60, 3));
    let cylinder = object(&sc, "cylinder", 30, 5);
    let held_out_accuracy = |cube: DatasetObject| {
        let ds = Dataset::new(
            Provenance::default(),
            vec![cube, sphere.clone(), cylinder.clone()],
        )
        .expect("dataset");
        let r = run_curriculum(
            &ds,
            &spec(vec![names(&["cylinder"])], Strategy::Retrain),
            &Silent,
        )
        .expect("curriculum");
        r.orders[0].start_dev_accuracy
    };
    // cube and sphere are told apart on their own held-out episodes
    assert!(held_out_accuracy(cube.clone()) >= 0.9);
    // the cube's held-out episodes replaced by sphere episodes (never trained on as cube):
    // the classifier calls them spheres, so half the start classes' held-out are wrong
    let swapped = held_out_accuracy(cube_with_sphere_tail(&cube, &sphere));
    assert!(swapped <= 0.6, "{swapped}");
}
