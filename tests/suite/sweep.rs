//! Sweeps: the plan is a pure function of the sweep file; a one-seed sweep merges to the
//! numbers of `paper` with that seed; a killed unit leaves nothing and reruns to the same
//! bytes; a failed unit's dependents do not run; the merge names a missing or corrupt
//! unit; Slurm and local runs of one plan merge to the same bytes.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::Value;

use crate::common::{ok, s, stackplay, tmp_dir};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn json(path: &Path) -> Value {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_slice(&bytes).expect("JSON")
}

/// A sweep file in `dir` over `seeds` of the shipped study at its quick sizes.
fn quick_sweep(dir: &Path, seeds: &str) -> PathBuf {
    let path = dir.join("sweep.ron");
    let study = root().join("studies/paper.ron");
    let text = format!(
        "(study: {:?}, quick: true, factors: (seeds: [{seeds}]))",
        s(&study)
    );
    std::fs::write(&path, text).expect("write the sweep");
    path
}

fn units_of(plan: &Value, stage: &str) -> Vec<String> {
    plan["units"]
        .as_array()
        .expect("units")
        .iter()
        .filter(|u| u["stage"] == stage)
        .map(|u| u["id"].as_str().expect("id").to_owned())
        .collect()
}

#[test]
fn planning_the_seeds_sweep_twice_gives_the_same_bytes_and_every_unit_once() {
    let dir = tmp_dir("sweep-plan");
    let out = dir.join("plan");
    let sweep = root().join("studies/seeds.ron");
    let printed =
        String::from_utf8(ok(&["sweep", "plan", s(&sweep), "--out", s(&out)])).expect("text");
    let first = std::fs::read(out.join("plan.json")).expect("plan.json");
    std::fs::remove_file(out.join("plan.json")).expect("remove");
    ok(&["sweep", "plan", s(&sweep), "--out", s(&out)]);
    assert_eq!(first, std::fs::read(out.join("plan.json")).expect("again"));
    // 10 seeds x 3 scenes x 2 evaluated policies, and the perturbed policy once per seed
    // (its own scene whatever the factor); 8 experiments per dataset; one merge
    let plan: Value = serde_json::from_slice(&first).expect("JSON");
    assert_eq!(units_of(&plan, "train").len(), 70);
    assert_eq!(units_of(&plan, "eval").len(), 60);
    assert_eq!(units_of(&plan, "novelty").len(), 480);
    assert_eq!(units_of(&plan, "merge").len(), 1);
    assert_eq!(plan["points"].as_array().map(Vec::len), Some(30));
    assert!(printed.contains("novelty    480 units"), "{printed}");
    // the same plan again is harmless; another plan into the same folder is refused
    ok(&["sweep", "plan", s(&sweep), "--out", s(&out)]);
    let other = quick_sweep(&dir, "0");
    let o = stackplay(&["sweep", "plan", s(&other), "--out", s(&out)]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("holds another plan"), "{err}");
    assert_eq!(first, std::fs::read(out.join("plan.json")).expect("kept"));
}

/// The numbers of a point that `paper --json` also reports, by dataset.
fn point_numbers(datasets: &Value) -> Vec<(String, Value)> {
    let mut out = Vec::new();
    for (name, d) in datasets.as_object().expect("datasets") {
        for key in ["experiments", "cca", "episodes"] {
            out.push((format!("{name}.{key}"), d[key].clone()));
        }
    }
    out
}

#[test]
fn a_one_seed_sweep_merges_to_the_numbers_of_paper_quick_and_names_a_missing_or_corrupt_unit() {
    let dir = tmp_dir("sweep-one");
    let sweep = quick_sweep(&dir, "3");
    let out = dir.join("plan");
    ok(&["sweep", "plan", s(&sweep), "--out", s(&out)]);
    ok(&["sweep", "local", s(&out), "--jobs", "2", "--quiet"]);
    let merged = json(&out.join("summary.json"));
    let paper: Value = serde_json::from_slice(&ok(&[
        "paper",
        "--quick",
        "--seed",
        "3",
        "--json",
        "--out",
        s(&dir.join("paper")),
    ]))
    .expect("paper's JSON");
    let point = &merged["points"][0];
    assert_eq!(point["seed"], 3);
    let ours = point_numbers(&point["datasets"]);
    let theirs = point_numbers(&paper["datasets"]);
    assert_eq!(ours.len(), 6, "two datasets");
    assert_eq!(ours, theirs);
    for key in ["findings", "findings_per_dataset", "cca_average"] {
        assert_eq!(point[key], paper[key], "{key}");
    }
    for (name, p) in paper["policies"].as_object().expect("policies") {
        for k in [
            "final_mean_reward",
            "mean_abs_action_error",
            "stacked_fraction",
        ] {
            assert_eq!(point["policies"][name][k], p[k], "{name}.{k}");
        }
    }
    for (name, per) in paper["threshold_sweep"].as_object().expect("sweep") {
        assert_eq!(&point["datasets"][name]["threshold_sweep"], per, "{name}");
    }
    // one seed: the group's interval is the point itself
    let g = &merged["groups"][0]["datasets"]["imprecise"]["A"]["mean_accuracy"];
    assert_eq!(g["mean"], g["ci95"][0]);
    let bytes = std::fs::read(out.join("summary.json")).expect("summary");
    assert!(out.join("report.md").is_file());
    assert!(out.join("figures/accuracy-imprecise.svg").is_file());

    // a unit run again is skipped
    let again = String::from_utf8(ok(&[
        "sweep",
        "run",
        s(&out),
        "--stage",
        "novelty",
        "--unit",
        "0",
    ]))
    .expect("text");
    assert!(again.contains("skipped"), "{again}");

    // a corrupt output and a missing unit: the merge names both and writes nothing
    let plan = json(&out.join("plan.json"));
    let novelty = units_of(&plan, "novelty");
    let corrupt = &novelty[0];
    let file = out.join("units").join(corrupt).join("experiment.ron");
    let text = std::fs::read_to_string(&file).expect("experiment");
    // a number changed behind the unit's back: still a well-formed file
    let changed = text.replacen("accuracy: ", "accuracy: -", 1);
    assert_ne!(changed, text);
    std::fs::write(&file, changed).expect("corrupt");
    let missing = &novelty[1];
    std::fs::remove_dir_all(out.join("units").join(missing)).expect("remove");
    std::fs::remove_file(out.join("summary.json")).expect("remove summary");
    let o = stackplay(&["sweep", "merge", s(&out)]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains(&format!("not run ({missing})")), "{err}");
    assert!(err.contains(&format!("corrupt: {corrupt}")), "{err}");
    assert!(!out.join("summary.json").exists());
    // running the plan again reruns just those two, and merges to the same bytes
    ok(&["sweep", "local", s(&out), "--jobs", "2", "--quiet"]);
    assert_eq!(
        bytes,
        std::fs::read(out.join("summary.json")).expect("merged again")
    );
}

/// Waits until `cond` holds, for at most `limit`.
fn wait_for(limit: Duration, what: &str, mut cond: impl FnMut() -> bool) {
    let start = Instant::now();
    while !cond() {
        assert!(start.elapsed() < limit, "{what}: not after {limit:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_killed_unit_leaves_nothing_and_reruns_to_the_same_bytes_and_a_failed_one_stops_its_dependents()
{
    let dir = tmp_dir("sweep-kill");
    let sweep = quick_sweep(&dir, "0");
    let (a, b) = (dir.join("a"), dir.join("b"));
    for p in [&a, &b] {
        ok(&["sweep", "plan", s(&sweep), "--out", s(p)]);
    }
    let unit = "train.voxsim.imprecise.s0";
    let units = a.join("units");
    let mut child = Command::new(env!("CARGO_BIN_EXE_stackplay"))
        .args(["sweep", "run", s(&a), "--unit", unit, "--quiet"])
        .spawn()
        .expect("spawn");
    let prefix = format!(".{unit}.tmp-");
    // killed while its hidden output folder fills
    wait_for(Duration::from_secs(120), "training under way", || {
        std::fs::read_dir(&units).is_ok_and(|rd| {
            rd.flatten()
                .any(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        })
    });
    std::thread::sleep(Duration::from_millis(300));
    child.kill().expect("SIGKILL");
    child.wait().expect("reaped");
    assert!(!units.join(unit).exists(), "a killed unit left outputs");
    let status = String::from_utf8(ok(&["sweep", "status", s(&a)])).expect("text");
    assert!(status.contains("running   1"), "{status}");
    ok(&["sweep", "run", s(&a), "--unit", unit, "--quiet"]);
    ok(&["sweep", "run", s(&b), "--unit", unit, "--quiet"]);
    let files = |p: &Path| json(&p.join("units").join(unit).join("manifest.json"))["files"].clone();
    assert_eq!(files(&a), files(&b), "the rerun's outputs differ");

    // a unit that fails: its dependents do not run, status names it and its log
    let plan_path = b.join("plan.json");
    let mut plan = json(&plan_path);
    let units = plan["units"].as_array_mut().expect("units");
    let eval = units
        .iter_mut()
        .find(|u| u["id"] == "eval.voxsim.imprecise.s0")
        .expect("the eval unit");
    eval["work"]["Eval"]["policy"] = Value::from("nobody");
    std::fs::write(&plan_path, plan.to_string()).expect("break the eval unit");
    let o = stackplay(&["sweep", "local", s(&b), "--jobs", "2", "--quiet"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("eval.voxsim.imprecise.s0"), "{err}");
    let status = String::from_utf8(ok(&["sweep", "status", s(&b)])).expect("text");
    let log = b.join("logs/eval.voxsim.imprecise.s0.log");
    assert!(
        status.contains("failed eval.voxsim.imprecise.s0"),
        "{status}"
    );
    assert!(status.contains(s(&log)), "{status}");
    assert!(
        std::fs::read_to_string(&log)
            .expect("log")
            .contains("nobody")
    );
    assert!(status.contains("waiting    8"), "{status}");
    assert!(!b.join("summary.json").exists());
}

/// Job ids printed by `sweep slurm --submit`, one `stage id` per line.
fn job_ids(printed: &str) -> Vec<String> {
    printed
        .lines()
        .filter_map(|l| l.split_whitespace().nth(1).map(str::to_owned))
        .collect()
}

/// The final state of every task of `job`, from `scontrol` (none while any is pending or
/// running).
fn final_states(job: &str) -> Option<Vec<String>> {
    let o = Command::new("scontrol")
        .args(["show", "job", job, "-o"])
        .output()
        .expect("scontrol");
    let text = String::from_utf8_lossy(&o.stdout);
    let states: Vec<String> = text
        .lines()
        .filter_map(|l| {
            l.split_whitespace()
                .find_map(|w| w.strip_prefix("JobState="))
        })
        .map(str::to_owned)
        .collect();
    let active = ["PENDING", "RUNNING", "CONFIGURING", "COMPLETING"];
    (!states.is_empty() && !states.iter().any(|s| active.contains(&s.as_str()))).then_some(states)
}

#[test]
#[ignore = "needs a running Slurm: scripts/slurm-up.sh (docs/sweeps.md)"]
fn slurm_and_local_runs_of_the_quick_sweep_merge_to_the_same_bytes() {
    let idle = Command::new("sinfo").args(["-h", "-o", "%T"]).output();
    let idle = idle.map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned());
    assert!(
        matches!(&idle, Ok(s) if s.contains("idle") || s.contains("mix") || s.contains("alloc")),
        "no Slurm node is up (sinfo: {idle:?}): start one with scripts/slurm-up.sh"
    );
    let dir = tmp_dir("sweep-slurm");
    let sweep = root().join("studies/seeds-quick.ron");
    let (on_slurm, here) = (dir.join("slurm"), dir.join("local"));
    for p in [&on_slurm, &here] {
        ok(&["sweep", "plan", s(&sweep), "--out", s(p)]);
    }
    let printed = String::from_utf8(ok(&[
        "sweep",
        "slurm",
        s(&on_slurm),
        "--cpus",
        "1",
        "--submit",
    ]))
    .expect("text");
    let ids = job_ids(&printed);
    assert_eq!(ids.len(), 4, "{printed}");
    for id in &ids {
        let mut states = None;
        wait_for(Duration::from_secs(1800), &format!("job {id}"), || {
            states = final_states(id);
            states.is_some()
        });
        let states = states.unwrap_or_default();
        assert!(
            states.iter().all(|s| s == "COMPLETED"),
            "job {id}: {states:?}; logs in {}",
            on_slurm.join("logs").display()
        );
    }
    ok(&["sweep", "local", s(&here), "--jobs", "2", "--quiet"]);
    let a = std::fs::read(on_slurm.join("summary.json")).expect("Slurm's merge");
    let b = std::fs::read(here.join("summary.json")).expect("the local merge");
    assert!(a == b, "the Slurm and local merges differ");
    let merged: Value = serde_json::from_slice(&a).expect("JSON");
    assert_eq!(
        merged["groups"].as_array().map(Vec::len),
        Some(3),
        "three scenes"
    );
    assert_eq!(merged["points"].as_array().map(Vec::len), Some(6));
}
