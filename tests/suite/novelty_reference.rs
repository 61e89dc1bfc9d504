//! End-to-end checks on the real VoxSim logs of dataset 122521, read from the folder
//! `STACKPLAY_VOXSIM` names. They are ignored in a plain `cargo test` (reported as ignored,
//! never as passed); `-- --include-ignored` runs them, and CI always does.

use stackplay::analysis::cca::cca_table;
use stackplay::dataset::Dataset;
use stackplay::dataset::encode::FeatureSet;
use stackplay::dataset::voxsim::{ExportLayout, export_voxsim, import_voxsim, import_voxsim_to};
use stackplay::novelty::experiment::{ExperimentSpec, run_experiment};
use stackplay::novelty::suite::{Suite, suite_path};

use crate::common;

use crate::common::tmp_path as temp;

/// The exact (classical) first canonical correlations of the reference README.
const EXACT_FIRST: [[f64; 5]; 5] = [
    [1.000, 0.425, 0.967, 0.747, 0.990],
    [0.425, 1.000, 0.358, 0.832, 0.353],
    [0.967, 0.358, 1.000, 0.780, 0.540],
    [0.747, 0.832, 0.780, 1.000, 0.565],
    [0.990, 0.353, 0.540, 0.565, 1.000],
];

#[test]
#[ignore = "needs the VoxSim logs: set STACKPLAY_VOXSIM (README)"]
fn cca_on_122521_matches_the_exact_table() {
    let dir = common::voxsim_logs();
    let ds = import_voxsim(&dir, "122521").expect("import");
    let t = cca_table(&ds, 1000, 2).expect("cca");
    for (i, expected_row) in EXACT_FIRST.iter().enumerate() {
        for (j, expected) in expected_row.iter().enumerate() {
            let got = t.first[i][j];
            assert!(
                (got - expected).abs() <= 0.005,
                "{} / {}: {got:.4} vs {expected}",
                t.objects[i],
                t.objects[j],
            );
        }
    }
    let second = t.second.expect("two components");
    assert!(
        second
            .iter()
            .flatten()
            .all(|v| v.is_finite() && (0.0..=1.0).contains(v))
    );
}

#[test]
#[ignore = "needs the VoxSim logs: set STACKPLAY_VOXSIM (README)"]
fn import_export_round_trip_on_122521() {
    let dir = common::voxsim_logs();
    let out = temp("rt");
    let ds = import_voxsim_to(&dir, "122521", &out.join("ds")).expect("import");
    let rows: Vec<usize> = ds.objects.iter().map(|o| o.records.len()).collect();
    assert_eq!(rows, vec![997, 988, 999, 980, 1000]);
    let loaded = Dataset::load(&out.join("ds")).expect("load");
    assert_eq!(loaded.objects, ds.objects);
    export_voxsim(&loaded, "122521", &out.join("vox"), ExportLayout::Original).expect("export");
    let back = import_voxsim(&out.join("vox"), "122521").expect("re-import");
    assert_eq!(back.objects, ds.objects);
    let _ = std::fs::remove_dir_all(&out);
}

/// Reference protocol, T = 20, 10 repetitions, every experiment A-H, ONE fixed seed
/// (20211; no seed search): each mean accuracy within 0.2 of the notebook's and the
/// dev-test accuracy of A >= 0.95. The notebook's own numbers vary by about +-0.2 from run
/// to run, so this checks the method, not one lucky draw.
#[test]
#[ignore = "needs the VoxSim logs: set STACKPLAY_VOXSIM (README)"]
fn reference_protocol_reproduces_experiments_a_to_h() {
    let dir = common::voxsim_logs();
    let ds = import_voxsim(&dir, "122521").expect("import");
    let mut template = ExperimentSpec::new("template", Vec::new(), FeatureSet::All);
    template.threshold = 20.0;
    template.reps = 10;
    template.seed = 20211;
    let mut failures = Vec::new();
    let suite = Suite::load(&suite_path(
        "paper",
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")),
    ))
    .expect("paper suite");
    for (spec, entry) in suite.specs(&template).iter().zip(&suite.file.experiments) {
        let r = run_experiment(&ds, spec, &stackplay::observe::Silent).expect("experiment");
        let notebook = entry.notebook_mean.expect("notebook mean");
        eprintln!(
            "{}: mean {:.2} (notebook {:.2}), dev {:.3}",
            r.name, r.mean_accuracy, notebook, r.dev_accuracy
        );
        if (r.mean_accuracy - notebook).abs() > 0.2 {
            failures.push(format!(
                "{}: {:.2} vs {:.2}",
                r.name, r.mean_accuracy, notebook
            ));
        }
        if r.name == "A" && r.dev_accuracy < 0.95 {
            failures.push(format!("A: dev accuracy {:.3}", r.dev_accuracy));
        }
    }
    assert!(
        failures.is_empty(),
        "seed 20211 (the only seed tried): {failures:?}"
    );
}
