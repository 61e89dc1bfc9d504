//! Beyond the paper: verdicts from any of the OOD scores, and thresholds calibrated on the
//! known classes alone (`--rule`, `--threshold auto[:ALPHA]`).

use stackplay::dataset::encode::FeatureSet;
use stackplay::dataset::{Dataset, DatasetObject, Provenance};
use stackplay::novelty::experiment::{
    DecisionRule, ExperimentResult, ExperimentSpec, run_experiment,
};
use stackplay::observe::Silent;

use crate::common::{centred_object as object, paper_scene as scene};

fn spec(rule: DecisionRule, alpha: Option<f64>) -> ExperimentSpec {
    let mut spec = ExperimentSpec::new(
        "rules",
        vec!["cube".into(), "sphere".into()],
        FeatureSet::All,
    );
    spec.reps = 2;
    spec.epochs = 60;
    spec.rule = rule;
    spec.calibration = alpha;
    spec.threads = 1;
    spec
}

fn thresholds(r: &ExperimentResult) -> Vec<(DecisionRule, Vec<f64>)> {
    r.rules
        .iter()
        .map(|x| (x.rule, x.calibration.threshold_per_rep.clone()))
        .collect()
}

#[test]
fn a_calibrated_threshold_comes_from_the_known_classes_alone() {
    let sc = scene();
    let known = [object(&sc, "cube", 60, 3), object(&sc, "sphere", 60, 3)];
    let with = |candidate: DatasetObject| {
        let mut objects = known.to_vec();
        objects.push(candidate);
        Dataset::new(Provenance::default(), objects).expect("dataset")
    };
    // the same candidate name with other episodes: another seed, and fewer of them
    let a = with(object(&sc, "cylinder", 40, 5));
    let b = with(object(&sc, "cylinder", 25, 99));
    let spec = spec(DecisionRule::Paper, Some(0.05));
    let ra = run_experiment(&a, &spec, &Silent).expect("run a");
    let rb = run_experiment(&b, &spec, &Silent).expect("run b");
    let cyl = |r: &ExperimentResult| r.candidates[2].statistic.clone();
    assert_ne!(cyl(&ra), cyl(&rb), "the candidate's data did change");
    assert_eq!(thresholds(&ra), thresholds(&rb), "every rule's T");
    // the result states how T was found, and its T is the paper rule's calibrated one
    let c = ra.calibration.as_ref().expect("calibration recorded");
    assert_eq!(c.alpha, 0.05);
    assert_eq!(c.threshold_per_rep, thresholds(&ra)[0].1);
    assert!(c.method.contains("half"), "{}", c.method);
    // a stricter share can only raise T
    let strict =
        run_experiment(&a, &self::spec(DecisionRule::Paper, Some(0.01)), &Silent).expect("strict");
    for (lo, hi) in thresholds(&ra).iter().zip(thresholds(&strict)) {
        for (t05, t01) in lo.1.iter().zip(&hi.1) {
            assert!(t01 >= t05, "{:?}: {t01} < {t05}", lo.0);
        }
    }
}

#[test]
fn each_rule_judges_its_statistic_against_its_threshold() {
    let sc = scene();
    let objects = vec![
        object(&sc, "cube", 60, 3),
        object(&sc, "sphere", 60, 3),
        object(&sc, "cylinder", 40, 5),
        object(&sc, "small_cube", 40, 5),
    ];
    let ds = Dataset::new(Provenance::default(), objects).expect("dataset");
    for rule in [
        DecisionRule::Knn,
        DecisionRule::Mahalanobis,
        DecisionRule::Msp,
    ] {
        let r = run_experiment(&ds, &spec(rule, Some(0.1)), &Silent).expect("run");
        assert_eq!(r.rule, rule);
        let ts = &r
            .calibration
            .as_ref()
            .expect("calibrated")
            .threshold_per_rep;
        for c in &r.candidates {
            for (k, &novel) in c.verdicts.iter().enumerate() {
                assert_eq!(novel, c.statistic[k] > ts[k], "{rule} {} rep {k}", c.object);
            }
        }
        // the rule's row in the comparison is this run's verdicts
        let row = r.rules.iter().find(|x| x.rule == rule).expect("row");
        assert_eq!(&row.calibration.threshold_per_rep, ts);
        for (c, (name, acc)) in r.candidates.iter().zip(&row.accuracy) {
            assert_eq!((&c.object, c.accuracy), (name, *acc));
        }
        assert!((row.mean_accuracy - r.mean_accuracy).abs() < 1e-12);
    }
    // kNN distances between unit vectors lie in [0, 2]
    let knn = run_experiment(&ds, &spec(DecisionRule::Knn, None), &Silent).expect("knn");
    let all: Vec<f64> = knn
        .candidates
        .iter()
        .flat_map(|c| c.statistic.clone())
        .collect();
    assert!(all.iter().all(|v| (0.0..=2.0).contains(v)), "{all:?}");
    // a fixed T with a score rule: the verdicts follow that T
    let mut fixed = spec(DecisionRule::Knn, None);
    fixed.threshold = 0.0;
    let r = run_experiment(&ds, &fixed, &Silent).expect("fixed");
    assert!(r.calibration.is_none() && r.threshold == 0.0);
    for c in &r.candidates {
        let expect: Vec<bool> = c.statistic.iter().map(|&v| v > 0.0).collect();
        assert_eq!(c.verdicts, expect, "{}", c.object);
    }
}
