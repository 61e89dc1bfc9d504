//! `stackplay paper --quick`: the whole study in one command, its summary's keys, findings
//! recomputed from its own numbers, valid SVG figures that name their axes, and an
//! interrupted run that leaves nothing behind.

use std::path::Path;

use serde_json::Value;

use crate::common;
use common::{ok, s};

fn keys(v: &Value, want: &[&str], at: &str) {
    for k in want {
        assert!(v.get(k).is_some(), "{at} lacks {k:?}: {v}");
    }
}

/// Whether every accuracy of `object` with `truth` in `exps` (optionally with `features`)
/// is at least `min`; and the accuracies themselves.
fn accuracies(exps: &Value, object: &str, truth: &str, features: Option<&str>) -> Vec<f64> {
    let mut out = Vec::new();
    for e in exps.as_object().expect("experiments").values() {
        if features.is_some_and(|f| e["features"] != f) {
            continue;
        }
        let c = &e["candidates"][object];
        if c["truth"] == truth {
            out.push(c["accuracy"].as_f64().expect("accuracy"));
        }
    }
    out
}

/// The findings, recomputed from the summary's experiment numbers with the study file's rules.
fn recompute(exps: &Value) -> [(&'static str, bool); 3] {
    let novel = accuracies(exps, "capsule", "novel", None);
    let known = accuracies(exps, "small_cube", "known", None);
    let mean = |v: Vec<f64>| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let with = mean(accuracies(exps, "cylinder", "novel", Some("all")));
    let without = mean(accuracies(exps, "cylinder", "novel", Some("no-voxml")));
    [
        (
            "capsule_novel_when_unknown",
            !novel.is_empty() && novel.iter().all(|&a| a >= 0.9),
        ),
        (
            "small_cube_known",
            !known.is_empty() && known.iter().all(|&a| a >= 0.8),
        ),
        ("voxml_helps_cylinder", with >= 0.7 && with >= without),
    ]
}

fn axis_texts(svg: &str) -> Vec<String> {
    let doc = roxmltree::Document::parse(svg).expect("valid SVG (XML)");
    assert_eq!(doc.root_element().tag_name().name(), "svg");
    doc.descendants()
        .filter(|n| n.tag_name().name() == "text")
        .filter_map(|n| n.text().map(|t| t.trim().to_owned()))
        .collect()
}

/// The axis names each figure must show, by file name prefix.
const AXES: [(&str, [&str; 2]); 10] = [
    ("training", ["training episode", "episode reward"]),
    ("evaluation", ["episode", "episode reward"]),
    ("cca", ["object", "object"]),
    (
        "novelty",
        [
            "experiment (with VoxML features | without)",
            "mean accuracy",
        ],
    ),
    ("confusion", ["predicted class", "true class"]),
    (
        "embeddings",
        ["principal component 1", "principal component 2"],
    ),
    ("threshold", ["threshold T (log scale)", "mean accuracy"]),
    ("rules", ["experiment", "mean accuracy"]),
    ("beyond", ["object", "share judged novel"]),
    ("encoders", ["experiment", "mean accuracy"]),
];

fn check_figures(dir: &Path, report: &str) {
    let mut seen = 0;
    for entry in std::fs::read_dir(dir.join("figures")).expect("figures") {
        let path = entry.expect("entry").path();
        let name = path
            .file_name()
            .and_then(|n| n.to_str())
            .expect("name")
            .to_owned();
        let (_, axes) = AXES
            .iter()
            .find(|(p, _)| name.starts_with(p))
            .unwrap_or_else(|| panic!("unexpected figure {name}"));
        let texts = axis_texts(&std::fs::read_to_string(&path).expect("read"));
        for a in axes {
            assert!(
                texts.iter().any(|t| t == a),
                "{name} lacks axis {a:?}: {texts:?}"
            );
        }
        assert!(
            report.contains(&format!("figures/{name}")),
            "report lacks {name}"
        );
        seen += 1;
    }
    // training, 2 evaluations, 2 CCA maps + average + paper, 5 per dataset, the
    // experiments beyond the paper on both datasets, the encoders' comparison on the one
    // `--quick` runs it on
    assert_eq!(
        seen,
        1 + 2 + 2 + 2 + 2 * 5 + 2 + 1,
        "figures in {}",
        dir.display()
    );
}

/// The suite again with the GRU (the study's `encoders`): every experiment of the CNN's
/// run, with `--quick` on the imprecise dataset alone (the study's `quick.encoders_on`),
/// and the report says which run adds the other.
fn check_encoders(v: &serde_json::Value, report: &str) {
    assert!(
        v["encoders"]["gru"].get("accurate").is_none(),
        "--quick runs the GRU on imprecise alone: {}",
        v["encoders"]["gru"]
    );
    assert!(
        report.contains(
            "With `--quick` it runs on imprecise alone; `stackplay paper` without `--quick` adds accurate."
        ),
        "the report names the run that adds the other dataset"
    );
    for ds in ["imprecise"] {
        let cnn = v["datasets"][ds]["experiments"].as_object().expect("cnn");
        let gru = v["encoders"]["gru"][ds]["experiments"]
            .as_object()
            .expect("gru");
        assert_eq!(
            cnn.keys().collect::<Vec<_>>(),
            gru.keys().collect::<Vec<_>>(),
            "{ds}"
        );
        for e in gru.values() {
            let acc = e["mean_accuracy"].as_f64().expect("accuracy");
            assert!((0.0..=1.0).contains(&acc));
        }
    }
}

/// The experiments beyond the paper (assets/suites/beyond.ron) on both datasets: their
/// known classes and features as the suite says, every object judged.
fn check_beyond(v: &serde_json::Value) {
    for ds in ["accurate", "imprecise"] {
        let b = &v["beyond"][ds];
        let size = &b["A+size"];
        assert_eq!(size["known"], serde_json::json!(["cube", "sphere"]));
        assert_eq!(size["features"], "all+size");
        let one = &b["cube only"];
        assert_eq!(one["known"], serde_json::json!(["cube"]));
        assert_eq!(one["features"], "all");
        // the pretext classes are hidden: every cube dev episode is in the one class
        assert_eq!(one["dev_accuracy"], 1.0, "{ds}");
        for exp in [size, one] {
            let candidates = exp["candidates"].as_object().expect("candidates");
            assert_eq!(candidates.len(), 5, "{ds}: every object judged");
            assert_eq!(candidates["small_cube"]["truth"], "known");
        }
        assert_eq!(one["candidates"]["sphere"]["truth"], "novel");
    }
}

#[test]
fn paper_quick_writes_a_report_whose_findings_follow_from_its_numbers() {
    let base = common::tmp_dir("paper-quick");
    let dir = base.join("report");
    let out = ok(&["paper", "--quick", "--out", s(&dir), "--json", "--quiet"]);
    let v: Value = serde_json::from_slice(&out).expect("JSON on stdout");
    let file: Value =
        serde_json::from_slice(&std::fs::read(dir.join("summary.json")).expect("summary.json"))
            .expect("summary.json is JSON");
    assert_eq!(file["findings"], v["findings"]);
    keys(
        &v,
        &[
            "seconds",
            "policies",
            "datasets",
            "cca_average",
            "threshold_sweep",
            "findings",
        ],
        "summary",
    );
    for (p, scene) in [
        ("accurate", "voxsim.ron"),
        ("imprecise", "voxsim.ron"),
        ("perturbed", "perturbed.ron"),
    ] {
        keys(
            &v["policies"][p],
            &["steps", "final_mean_reward", "mean_abs_action_error"],
            p,
        );
        let on = v["policies"][p]["scene"].as_str().expect("scene");
        assert!(on.ends_with(&format!("scenes/{scene}")), "{p}: {on}");
    }
    // the perturbed policy learned the moved optimum; the accurate one the centre
    assert!(
        v["policies"]["accurate"]["mean_abs_action_error"]
            .as_f64()
            .expect("err")
            < 30.0
    );
    assert_eq!(
        v["until_loss"].as_f64(),
        Some(0.01),
        "the loss target of the study file's quick sizes"
    );
    let budget = v["epochs"].as_u64().expect("epochs");
    let mut stopped_early = 0;
    for d in ["accurate", "imprecise"] {
        let ds = &v["datasets"][d];
        keys(&ds["cca"], &["objects", "first"], d);
        let exps = &ds["experiments"];
        let names: Vec<&String> = exps.as_object().expect("experiments").keys().collect();
        assert_eq!(names, ["A", "B", "C", "D", "E", "F", "G", "H"], "{d}");
        for (name, e) in exps.as_object().expect("experiments") {
            keys(
                e,
                &[
                    "known",
                    "features",
                    "candidates",
                    "mean_accuracy",
                    "dev_accuracy",
                ],
                name,
            );
            for (o, c) in e["candidates"].as_object().expect("candidates") {
                keys(c, &["truth", "accuracy", "ci95"], o);
            }
            // every decision rule, each at its calibrated threshold, on the same classifiers
            let rules = e["rules"].as_object().expect("rules");
            let mut rule_names: Vec<&String> = rules.keys().collect();
            rule_names.sort();
            assert_eq!(
                rule_names,
                ["energy", "knn", "mahalanobis", "msp", "paper"],
                "{d} {name}"
            );
            for (r, x) in rules {
                let acc = x["mean_accuracy"].as_f64().expect("accuracy");
                assert!((0.0..=1.0).contains(&acc), "{d} {name} {r}: {acc}");
                assert_eq!(x["alpha"].as_f64(), Some(0.05), "{d} {name} {r}");
            }
            // the sweep re-judges the repetitions: at the run's own T it gives the run's accuracy
            let sweep = v["threshold_sweep"][d][name].as_array().expect("sweep");
            let at_t = sweep
                .iter()
                .find(|p| p[0] == v["threshold"])
                .expect("the study's T is in the sweep");
            let (a, b) = (
                at_t[1].as_f64().expect("acc"),
                e["mean_accuracy"].as_f64().expect("m"),
            );
            assert!((a - b).abs() < 1e-12, "{d} {name}: sweep {a} vs run {b}");
            // the study's classifiers stop at its loss target, within the epoch budget
            let epochs: Vec<u64> = e["epochs_per_rep"]
                .as_array()
                .expect("epochs_per_rep")
                .iter()
                .map(|x| x.as_u64().expect("epochs"))
                .collect();
            assert_eq!(epochs.len() as u64, v["reps"].as_u64().expect("reps"));
            assert!(
                epochs.iter().all(|&n| n >= 1 && n <= budget),
                "{d} {name}: epochs {epochs:?}, budget {budget}"
            );
            stopped_early += epochs.iter().filter(|&&n| n < budget).count();
        }
    }
    // (a pair of classes as alike as cube and cylinder may need the whole budget)
    assert!(stopped_early > 0, "no classifier reached the loss target");
    for (key, value) in recompute(&v["datasets"]["imprecise"]["experiments"]) {
        assert_eq!(
            v["findings"][key], value,
            "{key} does not follow from the numbers"
        );
        assert!(
            value,
            "{key} is false on our physics: {}",
            v["datasets"]["imprecise"]
        );
    }
    // the curriculum, with both strategies: with --quick the three rotations of the
    // candidates (the study's `quick_orders`), each candidate once in each place
    for strategy in ["finetune", "retrain"] {
        let orders = v["curricula"]["imprecise"][strategy]
            .as_array()
            .expect("curriculum orders");
        assert_eq!(orders.len(), 3, "{strategy}");
        for place in 0..3 {
            let mut at: Vec<&str> = orders
                .iter()
                .map(|o| o["order"][place].as_str().expect("name"))
                .collect();
            at.sort_unstable();
            assert_eq!(at, ["capsule", "cylinder", "small_cube"], "place {place}");
        }
        for o in orders {
            let stages = o["stages"].as_array().expect("stages");
            assert_eq!(stages.len(), 3);
            let names: Vec<&str> = stages
                .iter()
                .map(|st| st["candidate"].as_str().expect("candidate"))
                .collect();
            let order: Vec<&str> = o["order"]
                .as_array()
                .expect("order")
                .iter()
                .map(|x| x.as_str().expect("name"))
                .collect();
            assert_eq!(names, order);
            // the small cube is a cube, known wherever it comes
            let small = stages
                .iter()
                .find(|st| st["candidate"] == "small_cube")
                .expect("small cube");
            assert_eq!(small["truth"], "known");
        }
    }
    check_beyond(&v);
    let report = std::fs::read_to_string(dir.join("report.md")).expect("report.md");
    check_encoders(&v, &report);
    assert!(
        report.contains("(2022)") && report.contains("arXiv:2204.08107"),
        "the report names what to cite"
    );
    assert!(
        report.contains("## Beyond the paper: a recurrent encoder"),
        "the encoders' section is missing"
    );
    assert!(
        report.contains("## Beyond the paper: a one-class start and size features"),
        "the beyond suite's section is missing"
    );
    assert!(
        report.contains("## Beyond the paper: decision rules and a calibrated threshold"),
        "the rules' section is missing"
    );
    assert!(
        report.contains("## Beyond the paper: a curriculum"),
        "the curriculum's section is missing"
    );
    check_figures(&dir, &report);
}

#[test]
fn a_scene_that_cannot_be_read_is_one_line_before_any_training() {
    let base = common::tmp_dir("paper-scene");
    let dir = base.join("report");
    let o = common::stackplay(&[
        "paper",
        "--quick",
        "--scene",
        "scenes/no-such-scene.ron",
        "--out",
        s(&dir),
        "--quiet",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.trim().lines().count() == 1
            && err.contains("no-such-scene.ron")
            && err.matches("No such file").count() == 1,
        "{err}"
    );
    assert!(!dir.exists() && o.stdout.is_empty());
}

#[test]
fn an_interrupted_study_leaves_no_report_folder() {
    let base = common::tmp_dir("paper-stop");
    let dir = base.join("report");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_stackplay"))
        .args(["paper", "--quick", "--quiet", "--out", s(&dir)])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn");
    let t0 = std::time::Instant::now();
    // wait until the study is under way: its hidden working folder holds a first output
    // (Ctrl-C's handler is installed before that folder is made)
    let under_way = || {
        std::fs::read_dir(&*base)
            .expect("base")
            .flatten()
            .any(|work| std::fs::read_dir(work.path()).is_ok_and(|mut d| d.next().is_some()))
    };
    while !under_way() {
        assert!(t0.elapsed().as_secs() < 120, "the study never started");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let pid = child.id().to_string();
    let killed = std::process::Command::new("kill")
        .args(["-INT", &pid])
        .status();
    assert!(killed.expect("kill").success());
    let out = child.wait_with_output().expect("wait");
    assert!(
        !out.status.success(),
        "an interrupted study reports failure"
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("stopped"), "{err}");
    assert!(!dir.exists(), "a report folder was left behind");
    let left: Vec<_> = std::fs::read_dir(&base).expect("base").collect();
    assert!(left.is_empty(), "partial folders left: {left:?}");
    let _ = std::fs::remove_dir_all(&base);
}
