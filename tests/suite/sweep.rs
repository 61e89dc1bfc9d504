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
    // stopped with Ctrl-C while units run: nothing hidden is left, and the rerun below
    // merges to the numbers of an uninterrupted `paper`
    interrupt_local(&out);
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

    // an input changed after the merge (its manifest updated too): status calls the merge
    // stale, `sweep merge` redoes it; the input restored, the merge comes back to its bytes
    stale_merge_is_redone(&out, &bytes);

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

/// The hidden temporaries (`.<name>.tmp-…`) in `dir`.
fn hidden(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with('.') && n.contains(".tmp-"))
                .collect()
        })
        .unwrap_or_default()
}

/// Writes `DIR/plan.sha256` for `DIR/plan.json` as it is (a plan edited on purpose).
fn rehash(dir: &Path) {
    use sha2::{Digest, Sha256};
    let bytes = std::fs::read(dir.join("plan.json")).expect("plan.json");
    let hex: String = Sha256::digest(&bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    std::fs::write(dir.join("plan.sha256"), format!("{hex}  plan.json\n")).expect("hash");
}

/// Edits the plan in `dir` through `edit` and rehashes it.
fn edit_plan(dir: &Path, edit: impl FnOnce(&mut Value)) {
    let path = dir.join("plan.json");
    let mut plan = json(&path);
    edit(&mut plan);
    std::fs::write(&path, plan.to_string()).expect("write the plan");
    rehash(dir);
}

/// Starts `sweep local` on `dir`, sends it SIGINT once a unit fills its hidden folder, and
/// checks that nothing hidden is left when it has ended.
#[cfg(target_os = "linux")]
fn interrupt_local(dir: &Path) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_stackplay"))
        .args(["sweep", "local", s(dir), "--jobs", "2", "--quiet"])
        .spawn()
        .expect("spawn");
    let units = dir.join("units");
    wait_for(Duration::from_secs(120), "a unit under way", || {
        !hidden(&units).is_empty()
    });
    std::thread::sleep(Duration::from_millis(300));
    let pid = i32::try_from(child.id()).expect("pid");
    // SAFETY: sends a signal to the child this test started and has not reaped.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGINT) }, 0);
    let status = child.wait().expect("reaped");
    assert!(!status.success(), "an interrupted run succeeded");
    assert!(hidden(&units).is_empty(), "left {:?}", hidden(&units));
    assert!(hidden(dir).is_empty(), "left {:?}", hidden(dir));
    let printed = String::from_utf8(ok(&["sweep", "status", s(dir)])).expect("text");
    assert!(printed.contains("running   0"), "{printed}");
}

#[cfg(not(target_os = "linux"))]
fn interrupt_local(_: &Path) {}

/// Changes a novelty unit's result behind the merge (manifest and all), checks that the
/// merge is stale and redone, then restores it and checks the merge's bytes come back.
fn stale_merge_is_redone(out: &Path, merged: &[u8]) {
    let plan = json(&out.join("plan.json"));
    let id = &units_of(&plan, "novelty")[2];
    let file = out.join("units").join(id).join("experiment.ron");
    let manifest = out.join("units").join(id).join("manifest.json");
    let (text, kept) = (
        std::fs::read_to_string(&file).expect("experiment"),
        std::fs::read(&manifest).expect("manifest"),
    );
    let changed = text.replacen("accuracy: ", "accuracy: -", 1);
    std::fs::write(&file, &changed).expect("change");
    let mut m: Value = serde_json::from_slice(&kept).expect("JSON");
    let key = format!("units/{id}/experiment.ron");
    let hex: String = {
        use sha2::{Digest, Sha256};
        Sha256::digest(changed.as_bytes())
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    };
    m["files"][key.as_str()] = Value::from(hex);
    std::fs::write(&manifest, m.to_string()).expect("manifest");
    let status = String::from_utf8(ok(&["sweep", "status", s(out)])).expect("text");
    assert!(
        status.contains(&format!("stale merge: its input {id} changed")),
        "{status}"
    );
    ok(&["sweep", "merge", s(out)]);
    let redone = std::fs::read(out.join("summary.json")).expect("summary");
    assert!(redone != merged, "the merge was not redone");
    std::fs::write(&file, &text).expect("restore");
    std::fs::write(&manifest, &kept).expect("restore");
    let status = String::from_utf8(ok(&["sweep", "status", s(out)])).expect("text");
    assert!(status.contains("stale merge"), "{status}");
    ok(&["sweep", "local", s(out), "--jobs", "2", "--quiet"]);
    assert!(std::fs::read(out.join("summary.json")).expect("summary") == merged);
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
    // nobody holds the unit's lock: status calls it stopped and removes what it left
    assert!(
        !hidden(&units).is_empty(),
        "the killed unit left no hidden folder"
    );
    let status = String::from_utf8(ok(&["sweep", "status", s(&a)])).expect("text");
    assert!(status.contains("stopped   1"), "{status}");
    assert!(status.contains(&format!("stopped {unit}")), "{status}");
    assert!(
        hidden(&units).is_empty(),
        "status left {:?}",
        hidden(&units)
    );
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
    rehash(&b);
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

/// A quick one-seed plan in a fresh folder (planning only: nothing runs).
fn planned(name: &str) -> (crate::common::Tmp, PathBuf) {
    let dir = tmp_dir(name);
    let sweep = quick_sweep(&dir, "0");
    let out = dir.join("plan");
    ok(&["sweep", "plan", s(&sweep), "--out", s(&out)]);
    (dir, out)
}

/// Runs `stackplay` expecting it to fail; returns its stderr, checked to be one line.
fn refused(args: &[&str]) -> String {
    let o = stackplay(args);
    assert!(!o.status.success(), "{args:?} succeeded");
    let err = String::from_utf8_lossy(&o.stderr).trim().to_owned();
    assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
    err
}

/// Takes the flock on `path` from this test process, as a running holder would, writing
/// `holder` into it; held until the file is dropped.
#[cfg(target_os = "linux")]
fn hold_lock(path: &Path, holder: &str) -> std::fs::File {
    use std::os::fd::AsRawFd as _;
    if let Some(parent) = path.parent() {
        std::fs::create_dir_all(parent).expect("lock folder");
    }
    std::fs::write(path, holder).expect("lock file");
    let file = std::fs::File::open(path).expect("open the lock");
    // SAFETY: the descriptor belongs to `file`, open for the whole call.
    let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
    assert_eq!(rc, 0, "flock");
    file
}

const TRAIN: &str = "train.voxsim.imprecise.s0";

#[test]
#[cfg(target_os = "linux")]
fn a_second_runner_of_a_plan_or_a_unit_is_refused_naming_the_holder() {
    let (_dir, out) = planned("sweep-lock");
    let held = hold_lock(&out.join(".lock"), "4242 stackplay sweep local\n");
    let err = refused(&["sweep", "local", s(&out), "--quiet"]);
    assert!(
        err.contains(
            "is being run by process 4242 (stackplay sweep local); wait for it or stop it"
        ),
        "{err}"
    );
    assert!(err.contains(s(&out)), "{err}");
    drop(held);
    let held = hold_lock(
        &out.join("locks").join(format!("{TRAIN}.lock")),
        "4343 stackplay sweep run\n",
    );
    let err = refused(&["sweep", "run", s(&out), "--unit", TRAIN, "--quiet"]);
    assert!(err.contains(&format!("unit {TRAIN} of the plan")), "{err}");
    assert!(err.contains("process 4343"), "{err}");
    // a held unit with a hidden folder is running: status leaves the folder alone
    let tmp = out.join("units").join(format!(".{TRAIN}.tmp-1-0-00ff"));
    std::fs::create_dir_all(&tmp).expect("hidden folder");
    let status = String::from_utf8(ok(&["sweep", "status", s(&out)])).expect("text");
    assert!(status.contains("running   1"), "{status}");
    assert!(tmp.exists(), "status removed a running unit's folder");
    drop(held);
}

#[test]
fn a_plan_edited_by_hand_is_refused_and_its_units_must_be_plain_unique_and_complete() {
    let (dir, out) = planned("sweep-edited");
    let path = out.join("plan.json");
    let text = std::fs::read_to_string(&path).expect("plan");
    let edited = text.replacen("\"seed\": 0", "\"seed\": 7", 1);
    assert_ne!(edited, text);
    std::fs::write(&path, &edited).expect("edit");
    for cmd in ["status", "local", "merge"] {
        let err = refused(&["sweep", cmd, s(&out)]);
        assert!(err.contains(s(&path)), "{err}");
        assert!(
            err.contains("edited by hand; run `sweep plan` again"),
            "{err}"
        );
    }
    // planning the same sweep again restores it
    let sweep = dir.join("sweep.ron");
    ok(&["sweep", "plan", s(&sweep), "--out", s(&out)]);
    assert_eq!(std::fs::read_to_string(&path).expect("plan"), text);
    ok(&["sweep", "status", s(&out)]);

    edit_plan(&out, |p| p["units"][0]["id"] = Value::from("../../escape"));
    let err = refused(&["sweep", "status", s(&out)]);
    assert!(err.contains("is not a plain name"), "{err}");
    std::fs::write(&path, &text).expect("restore");
    edit_plan(&out, |p| {
        let id = p["units"][0]["id"].clone();
        p["units"][1]["id"] = id;
    });
    let err = refused(&["sweep", "status", s(&out)]);
    assert!(err.contains("is given twice"), "{err}");
    // a unit removed by hand: never "units done" with exit 0
    std::fs::write(&path, &text).expect("restore");
    edit_plan(&out, |p| {
        let units = p["units"].as_array_mut().expect("units");
        units.retain(|u| u["id"] != TRAIN);
    });
    let o = stackplay(&["sweep", "local", s(&out), "--quiet"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(TRAIN) && err.contains("not in the plan"),
        "{err}"
    );
    assert!(!String::from_utf8_lossy(&o.stdout).contains("units done"));
}

#[test]
fn sbatch_scripts_quote_odd_paths_and_unsafe_options_are_refused() {
    let dir = tmp_dir("sweep-sbatch");
    let sweep = quick_sweep(&dir, "0");
    let out = dir.join("it's a plan");
    ok(&["sweep", "plan", s(&sweep), "--out", s(&out)]);
    let opts = [
        "--partition",
        "debug",
        "--time",
        "1:00",
        "--mem",
        "1G",
        "--cpus",
        "1",
    ];
    let args: Vec<&str> = ["sweep", "slurm", s(&out)]
        .into_iter()
        .chain(opts)
        .collect();
    ok(&args);
    let scripts: Vec<PathBuf> = std::fs::read_dir(out.join("slurm"))
        .expect("slurm")
        .flatten()
        .map(|e| e.path())
        .collect();
    assert_eq!(scripts.len(), 4, "{scripts:?}");
    for script in &scripts {
        let o = Command::new("bash")
            .arg("-n")
            .arg(script)
            .output()
            .expect("bash");
        assert!(
            o.status.success(),
            "{}: {}",
            script.display(),
            String::from_utf8_lossy(&o.stderr)
        );
        let text = std::fs::read_to_string(script).expect("script");
        assert!(text.contains(r"'\''s a plan"), "{text}");
    }
    // the exec line, run by bash with an `echo` for the program, passes the path whole
    let text = std::fs::read_to_string(out.join("slurm/train.sbatch")).expect("script");
    let exec = text
        .lines()
        .find(|l| l.starts_with("exec "))
        .expect("exec line");
    let echo = exec.replacen("exec ", "printf '%s\\n' ", 1);
    let o = Command::new("bash")
        .args(["-c", &echo])
        .env("SLURM_ARRAY_TASK_ID", "3")
        .output()
        .expect("bash");
    let words = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(words.lines().any(|w| w == s(&out)), "{words}");
    for (option, value) in [
        ("--time", "1:00\nrm -rf x"),
        ("--time", "1:00; rm -rf x"),
        ("--mem", "4X"),
        ("--partition", "a b"),
        ("--cpus", "0"),
    ] {
        let err = refused(&["sweep", "slurm", s(&out), option, value]);
        assert!(
            err.contains(option) && err.contains("cannot be passed"),
            "{err}"
        );
    }
}

#[test]
fn a_stopped_unit_is_reported_and_what_it_left_is_removed_by_status_or_run() {
    let (_dir, out) = planned("sweep-stopped");
    let units = out.join("units");
    let tmp = units.join(format!(".{TRAIN}.tmp-1-0-00ff"));
    std::fs::create_dir_all(tmp.join("policy")).expect("hidden folder");
    let status = String::from_utf8(ok(&["sweep", "status", s(&out)])).expect("text");
    assert!(status.contains("stopped   1"), "{status}");
    assert!(status.contains(&format!("stopped {TRAIN}")), "{status}");
    assert!(hidden(&units).is_empty(), "{:?}", hidden(&units));
    let status = String::from_utf8(ok(&["sweep", "status", s(&out)])).expect("text");
    assert!(!status.contains("stopped   1"), "{status}");
    // a stopped merge's leftovers (its folder and the report's files) go with its next run
    std::fs::create_dir_all(units.join(".merge.tmp-1-0-00ff")).expect("hidden folder");
    std::fs::write(out.join(".summary.json.tmp-1-1-00ff"), "{").expect("hidden file");
    let o = stackplay(&["sweep", "run", s(&out), "--unit", "merge", "--quiet"]);
    assert!(!o.status.success(), "a merge of nothing succeeded");
    assert!(hidden(&units).is_empty(), "{:?}", hidden(&units));
    assert!(hidden(&out).is_empty(), "{:?}", hidden(&out));
}

#[test]
fn a_manifest_with_no_files_or_files_outside_its_unit_is_not_done() {
    let (_dir, out) = planned("sweep-manifest");
    let folder = out.join("units").join(TRAIN);
    std::fs::create_dir_all(folder.join("policy")).expect("folder");
    let hash = |bytes: &[u8]| -> String {
        use sha2::{Digest, Sha256};
        Sha256::digest(bytes)
            .iter()
            .map(|b| format!("{b:02x}"))
            .collect()
    };
    std::fs::write(folder.join("policy.ron"), "()").expect("result");
    std::fs::write(folder.join("policy/actor.bin"), "x").expect("policy");
    let plan = hash(&std::fs::read(out.join("plan.json")).expect("plan"));
    let ron = (format!("units/{TRAIN}/policy.ron"), hash(b"()"));
    let bin = (format!("units/{TRAIN}/policy/actor.bin"), hash(b"x"));
    let outside = (format!("units/{TRAIN}/../../plan.json"), plan.clone());
    let top = ("plan.json".to_owned(), plan);
    let train_done = |files: &[&(String, String)]| -> bool {
        let files: serde_json::Map<String, Value> = files
            .iter()
            .map(|(f, h)| (f.clone(), Value::from(h.as_str())))
            .collect();
        let m = serde_json::json!({"unit": TRAIN, "files": files, "seconds": 0.0});
        std::fs::write(folder.join("manifest.json"), m.to_string()).expect("manifest");
        let status = String::from_utf8(ok(&["sweep", "status", s(&out)])).expect("text");
        status.contains("train    done    1")
    };
    assert!(!train_done(&[]), "no files");
    assert!(!train_done(&[&ron]), "no policy folder");
    assert!(!train_done(&[&ron, &bin, &outside]), "a file outside");
    assert!(!train_done(&[&ron, &bin, &top]), "a file outside");
    assert!(train_done(&[&ron, &bin]), "the whole unit");
    // a file of the unit that its manifest does not list
    std::fs::write(folder.join("policy/critic.bin"), "y").expect("extra");
    assert!(!train_done(&[&ron, &bin]), "an unlisted file");
}
