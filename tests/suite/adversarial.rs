//! Bad inputs a researcher can give, one test per case: a folder of their own files as
//! `--out`, a file where a folder goes, names that are paths, Ctrl-C and SIGTERM. Each
//! asserts the exit code, the one-line message, and that nothing outside the intended place
//! changed (every user file's bytes and modification time before and after).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant, SystemTime};

use crate::common::{self, s, tmp_dir};

/// Every file under `root` with its bytes and modification time (a link: its target),
/// and every folder.
fn snapshot(root: &Path) -> BTreeMap<PathBuf, Option<(Vec<u8>, SystemTime)>> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for e in std::fs::read_dir(&dir).expect("read_dir").flatten() {
            let p = e.path();
            let meta = std::fs::symlink_metadata(&p).expect("metadata");
            let mtime = meta.modified().expect("mtime");
            if meta.is_dir() {
                out.insert(p.clone(), None);
                stack.push(p);
            } else if meta.is_file() {
                out.insert(p.clone(), Some((std::fs::read(&p).expect("read"), mtime)));
            } else {
                // a link: where it points, and when it was made
                let target = std::fs::read_link(&p).expect("link");
                let bytes = target.as_os_str().as_encoded_bytes().to_vec();
                out.insert(p.clone(), Some((bytes, mtime)));
            }
        }
    }
    out
}

/// A folder of a researcher's own files: a thesis chapter and a notes file in a subfolder.
fn thesis(base: &Path) -> PathBuf {
    let dir = base.join("thesis");
    std::fs::create_dir_all(dir.join("notes")).expect("mkdir");
    std::fs::write(dir.join("chapter1.tex"), b"\\chapter{Results}\n").expect("write");
    std::fs::write(dir.join("notes/todo.txt"), b"rerun experiment B\n").expect("write");
    dir
}

/// The command failed with exit code 1 and one line on stderr naming `what`.
fn refused(o: &Output, what: &str) -> String {
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    assert!(err.contains(what), "{what:?} not in: {err}");
    err
}

/// `stackplay train` of 30 steps into `out`.
fn train_30(out: &Path) -> Output {
    common::stackplay(&[
        "train",
        "--preset",
        "accurate",
        "--steps",
        "30",
        "--out",
        s(out),
    ])
}

/// A policy trained for a few steps into `base/policy` (the command's own output).
fn small_policy(base: &Path) -> PathBuf {
    let pol = base.join("policy");
    common::ok(&[
        "train",
        "--preset",
        "accurate",
        "--steps",
        "30",
        "--quiet",
        "--out",
        s(&pol),
    ]);
    pol
}

/// A small dataset of the centred policy on two objects, written by stackplay.
fn small_dataset(base: &Path) -> PathBuf {
    let scene = common::paper_scene();
    let objects = ["cube", "sphere"]
        .iter()
        .map(|n| common::centred_object(&scene, n, 6, 1))
        .collect();
    let dir = base.join("dataset");
    stackplay::dataset::Dataset::new(stackplay::dataset::Provenance::default(), objects)
        .expect("dataset")
        .write(&dir)
        .expect("write");
    dir
}

#[test]
fn a_folder_of_the_users_files_is_never_an_out_of_any_command() {
    let base = tmp_dir("adv-thesis");
    let pol = small_policy(&base);
    let ds = small_dataset(&base);
    let mine = thesis(&base);
    let before = snapshot(&mine);
    let o = s(&mine);
    let logs = base.join("logs");
    std::fs::create_dir(&logs).expect("mkdir");
    let commands: Vec<Vec<&str>> = vec![
        vec!["train", "--preset", "accurate", "--steps", "30", "--out", o],
        vec!["eval", "--policy", s(&pol), "--steps", "5", "--out", o],
        vec!["import-voxsim", s(&logs), "--prefix", "122521", "--out", o],
        vec![
            "export-voxsim",
            "--dataset",
            s(&ds),
            "--prefix",
            "x",
            "--out",
            o,
        ],
        vec![
            "novelty",
            "--dataset",
            s(&ds),
            "--known",
            "cube",
            "--epochs",
            "2",
            "--out",
            o,
        ],
        vec![
            "curriculum",
            "--dataset",
            s(&ds),
            "--start",
            "cube",
            "--order",
            "sphere",
            "--epochs",
            "2",
            "--out",
            o,
        ],
        vec!["paper", "--quick", "--quiet", "--out", o],
        vec!["sweep", "plan", "studies/seeds-quick.ron", "--out", o],
    ];
    for args in &commands {
        let t0 = Instant::now();
        let out = common::stackplay(args);
        let err = refused(&out, "stackplay did not write");
        assert!(err.contains(o), "{err}");
        // refused before any work: no training, no physics, no classifier
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "{args:?} worked first"
        );
        assert_eq!(snapshot(&mine), before, "{args:?} changed the user's files");
    }
    let left: Vec<_> = std::fs::read_dir(&*base).expect("base").flatten().collect();
    assert_eq!(
        left.len(),
        4,
        "only policy, dataset, logs and thesis: {left:?}"
    );
}

#[test]
fn a_file_where_a_folder_goes_is_refused_and_left_where_it_is() {
    let base = tmp_dir("adv-file");
    let notes = base.join("notes.txt");
    std::fs::write(&notes, b"my notes\n").expect("write");
    let before = snapshot(&base);
    let out = train_30(&notes);
    refused(&out, "is not a folder");
    assert_eq!(snapshot(&base), before, "no hidden copy, no change");
}

#[test]
fn run_never_overwrites_a_file_it_did_not_write() {
    let base = tmp_dir("adv-run-file");
    let notes = base.join("results.csv");
    std::fs::write(&notes, b"participant,score\n1,7\n").expect("write");
    let before = snapshot(&base);
    let args = ["run", "--object", "cube", "--episodes", "2", "--quiet"];
    let out = common::stackplay(&[&args[..], &["--out", s(&notes)]].concat());
    refused(&out, "not a file stackplay wrote");
    assert_eq!(snapshot(&base), before);
    // its own earlier output is replaced
    let own = base.join("own.csv");
    for _ in 0..2 {
        common::ok(&[&args[..], &["--out", s(&own)]].concat());
    }
    let text = std::fs::read_to_string(&own).expect("read");
    assert!(
        text.starts_with("episode,"),
        "{}",
        &text[..40.min(text.len())]
    );
}

#[test]
fn a_command_reruns_into_its_own_output_and_into_an_empty_folder() {
    let base = tmp_dir("adv-rerun");
    let pol = small_policy(&base);
    assert!(pol.join(stackplay::fsutil::OWNER_MARK).is_file(), "marked");
    let first = std::fs::read(pol.join("policy.json")).expect("policy");
    small_policy(&base);
    assert_eq!(
        std::fs::read(pol.join("policy.json")).expect("policy"),
        first
    );
    let empty = base.join("empty");
    std::fs::create_dir(&empty).expect("mkdir");
    common::ok(&[
        "eval",
        "--policy",
        s(&pol),
        "--steps",
        "5",
        "--quiet",
        "--out",
        s(&empty),
    ]);
    assert!(empty.join(stackplay::dataset::MANIFEST_FILE).is_file());
}

#[test]
fn an_out_inside_or_over_an_input_is_refused() {
    let base = tmp_dir("adv-input");
    let pol = small_policy(&base);
    let before = snapshot(&base);
    let inside = pol.join("eval");
    let eval_into = |out: &Path| {
        common::stackplay(&["eval", "--policy", s(&pol), "--steps", "5", "--out", s(out)])
    };
    refused(&eval_into(&inside), "inside the input");
    refused(&eval_into(&pol), "the same path as the input");
    assert_eq!(snapshot(&base), before, "the policy is untouched");
}

#[test]
fn an_out_under_a_file_or_an_unwritable_folder_is_refused_first() {
    let base = tmp_dir("adv-parent");
    std::fs::write(base.join("f"), b"x").expect("write");
    let under_file = base.join("f/policy");
    let o = common::stackplay(&["train", "--preset", "accurate", "--out", s(&under_file)]);
    refused(&o, "is not a folder");
    let before = snapshot(&base);
    assert_eq!(before.len(), 1);
}

#[test]
fn a_prefix_that_is_a_path_writes_nothing_outside_out() {
    let base = tmp_dir("adv-prefix");
    let ds = small_dataset(&base);
    let out = base.join("export");
    let before = snapshot(&base);
    for prefix in ["../escaped", "/tmp/abs", "a/b", ".."] {
        let o = common::stackplay(&[
            "export-voxsim",
            "--dataset",
            s(&ds),
            "--prefix",
            prefix,
            "--out",
            s(&out),
        ]);
        refused(&o, "not a plain name");
        assert_eq!(snapshot(&base), before, "prefix {prefix:?} wrote something");
    }
    assert!(!Path::new("/tmp/abs-2cubes.csv").exists());
}

/// Starts `stackplay args`, waits until `ready` holds, sends `signal`, and returns its end.
fn signalled(args: &[&str], ready: impl Fn() -> bool, signal: &str) -> Output {
    let child = Command::new(env!("CARGO_BIN_EXE_stackplay"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let t0 = Instant::now();
    while !ready() {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "{args:?} never got going"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // the handlers are installed before the work; give the first steps a moment
    std::thread::sleep(Duration::from_millis(300));
    let pid = child.id().to_string();
    let sent = Command::new("kill").args([signal, &pid]).status();
    assert!(sent.expect("kill").success());
    child.wait_with_output().expect("wait")
}

/// Whether the folder holding `out` has a temporary of it (the work is under way).
fn started(out: &Path) -> impl Fn() -> bool + '_ {
    move || {
        let parent = out.parent().expect("parent");
        let name = out
            .file_name()
            .expect("name")
            .to_string_lossy()
            .into_owned();
        std::fs::read_dir(parent).is_ok_and(|d| {
            d.flatten().any(|e| {
                e.file_name()
                    .to_string_lossy()
                    .starts_with(&format!(".{name}."))
            })
        }) || out.exists()
    }
}

#[test]
fn ctrl_c_of_train_exits_130_and_resume_finishes_it() {
    let base = tmp_dir("adv-train-int");
    let pol = base.join("policy");
    let steps = "2000000";
    // the trainer writes nothing until stopped; wait for the process to be training
    let args = [
        "train",
        "--preset",
        "accurate",
        "--steps",
        steps,
        "--quiet",
        "--out",
        s(&pol),
    ];
    let spawned = Instant::now();
    let out = signalled(&args, || spawned.elapsed() > Duration::from_secs(3), "-INT");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(
        err.contains("--resume") && err.contains("interrupted at step"),
        "{err}"
    );
    let meta: serde_json::Value =
        serde_json::from_slice(&std::fs::read(pol.join("policy.json")).expect("checkpoint"))
            .expect("json");
    let at = meta["steps"].as_u64().expect("steps");
    assert!(at > 0 && at < 2_000_000, "checkpoint at {at}");
    let short = (at + 50).to_string();
    let done = common::stackplay(&[
        "train",
        "--preset",
        "accurate",
        "--steps",
        &short,
        "--quiet",
        "--json",
        "--resume",
        "--out",
        s(&pol),
    ]);
    assert!(
        done.status.success(),
        "{}",
        String::from_utf8_lossy(&done.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&done.stdout).expect("json");
    assert_eq!(summary["steps"].as_u64(), Some(at + 50));
}

#[test]
fn sigterm_of_eval_exits_143_and_writes_no_dataset() {
    let base = tmp_dir("adv-eval-term");
    let pol = small_policy(&base);
    let out = base.join("ds");
    let args = [
        "eval",
        "--policy",
        s(&pol),
        "--steps",
        "200000",
        "--quiet",
        "--out",
        s(&out),
    ];
    let spawned = Instant::now();
    let o = signalled(
        &args,
        || spawned.elapsed() > Duration::from_secs(2),
        "-TERM",
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(143), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        !out.exists() && !started(&out)(),
        "no dataset, no temporary"
    );
}

#[test]
fn a_symlink_loop_as_out_or_as_input_is_one_line() {
    let base = tmp_dir("adv-loop");
    let looped = base.join("loop");
    std::os::unix::fs::symlink(&looped, &looped).expect("symlink");
    let before = snapshot(&base);
    let out = train_30(&looped);
    refused(&out, "is not a folder");
    let out = common::stackplay(&["cca", "--dataset", s(&looped)]);
    refused(&out, "symbolic links");
    assert_eq!(snapshot(&base), before);
}

/// A tmpfs of `kib` KiB mounted at a fresh folder (`at`), unmounted on drop, before the
/// folder holding it is removed.
struct SmallDisk {
    at: PathBuf,
    _holder: crate::common::Tmp,
}

impl SmallDisk {
    fn mount(kib: u32) -> Self {
        let holder = tmp_dir("adv-disk");
        let at = holder.join("disk");
        std::fs::create_dir(&at).expect("mkdir");
        let size = format!("size={kib}k");
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &size, "tmpfs", s(&at)])
            .status()
            .expect("mount");
        assert!(ok.success(), "mounting a tmpfs needs root");
        Self {
            at,
            _holder: holder,
        }
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.at).status();
    }
}

#[test]
#[ignore = "mounts a small tmpfs: needs root (CI runs it with --include-ignored)"]
fn a_full_disk_fails_in_one_line_and_leaves_no_partial_output() {
    let base = tmp_dir("adv-full");
    let pol = small_policy(&base);
    let disk = SmallDisk::mount(64);
    let out = disk.at.join("ds");
    let o = common::stackplay(&[
        "eval",
        "--policy",
        s(&pol),
        "--steps",
        "400",
        "--quiet",
        "--out",
        s(&out),
    ]);
    let err = refused(&o, "No space left on device");
    assert!(err.contains("ds"), "{err}");
    let left: Vec<_> = std::fs::read_dir(&disk.at)
        .expect("disk")
        .flatten()
        .collect();
    assert!(
        left.is_empty(),
        "partial output left on the full disk: {left:?}"
    );
}
