//! rerun recordings of `run`, `train` and `novelty`, read back with rerun's own decoder and
//! entity database: entity paths, timelines, one `attempts` entry per CSV row, a blueprint.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::common;
use common::{ok, s, stackplay};

use crate::common::tmp_dir as tmp;

use re_entity_db::EntityDb;
use re_log_encoding::DecoderApp;
use re_sdk::{EntityPath, StoreKind};

/// A recording as the viewer would load it: its data store and whether a blueprint came with it.
struct Loaded {
    data: EntityDb,
    blueprint: Option<EntityDb>,
}

impl Loaded {
    fn read(path: &Path) -> Self {
        let file = std::io::BufReader::new(std::fs::File::open(path).expect("open .rrd"));
        let mut dbs: Vec<EntityDb> = Vec::new();
        for msg in DecoderApp::decode_eager(file).expect("an rrd file") {
            let msg = msg.expect("a decodable message");
            let id = msg.store_id().clone();
            let pos = match dbs.iter().position(|d| d.store_id() == &id) {
                Some(p) => p,
                None => {
                    dbs.push(EntityDb::new(id));
                    dbs.len() - 1
                }
            };
            dbs[pos]
                .add_log_msg(&msg)
                .expect("the store takes the message");
        }
        let take = |dbs: &mut Vec<EntityDb>, kind| {
            dbs.iter()
                .position(|d| d.store_kind() == kind)
                .map(|p| dbs.remove(p))
        };
        let data = take(&mut dbs, StoreKind::Recording).expect("a recording store");
        let blueprint = take(&mut dbs, StoreKind::Blueprint);
        Self { data, blueprint }
    }

    fn paths(&self) -> BTreeSet<String> {
        self.data
            .sorted_entity_paths()
            .map(|p| p.to_string().trim_start_matches('/').to_owned())
            .collect()
    }

    fn timelines(&self) -> BTreeSet<String> {
        self.data
            .timelines()
            .keys()
            .map(|t| t.to_string())
            .collect()
    }

    /// `f` of every chunk logged over time at `path` (static data aside).
    fn over_time<T>(&self, path: &str, f: impl Fn(&re_sdk::log::Chunk) -> T) -> Vec<T> {
        let path = EntityPath::from(path);
        let engine = self.data.storage_engine();
        engine
            .store()
            .iter_physical_chunks()
            .filter(|c| c.entity_path() == &path && !c.is_static())
            .map(|c| f(c))
            .collect()
    }

    /// Rows logged over time at `path` (each TextLog entry is one row).
    fn rows(&self, path: &str) -> usize {
        self.over_time(path, |c| c.num_rows()).into_iter().sum()
    }

    /// The archetypes logged over time at `path` (`rerun.archetypes.Boxes3D`, ...).
    fn archetypes(&self, path: &str) -> BTreeSet<String> {
        self.over_time(path, |c| {
            c.component_descriptors()
                .filter_map(|d| d.archetype.map(|a| a.to_string()))
                .collect::<Vec<_>>()
        })
        .into_iter()
        .flatten()
        .collect()
    }

    fn assert_has(&self, wanted: &[&str]) {
        let paths = self.paths();
        let missing: Vec<_> = wanted.iter().filter(|w| !paths.contains(**w)).collect();
        assert!(missing.is_empty(), "missing {missing:?} in {paths:?}");
    }

    fn assert_timelines(&self, wanted: &[&str]) {
        let t = self.timelines();
        for w in wanted {
            assert!(t.contains(*w), "no timeline {w} in {t:?}");
        }
    }

    fn assert_blueprint(&self) {
        let b = self.blueprint.as_ref().expect("a blueprint store");
        assert!(
            b.sorted_entity_paths()
                .any(|p| p.to_string().contains("view")),
            "the blueprint holds views"
        );
    }
}

fn csv_rows(path: &Path) -> usize {
    let text = std::fs::read_to_string(path).expect("csv");
    text.lines().count() - 1
}

const WORLD: [&str; 5] = [
    "world/ground",
    "world/destination",
    "world/theme",
    "world/target",
    "world/jitter",
];

#[test]
fn a_run_recording_holds_the_world_and_one_entry_per_attempt() {
    let dir = tmp("run");
    let (rrd, csv) = (dir.join("run.rrd"), dir.join("run.csv"));
    ok(&[
        "run",
        "--object",
        "capsule",
        "--episodes",
        "5",
        "--seed",
        "2",
        "--quiet",
        "--out",
        s(&csv),
        "--rerun",
        s(&rrd),
    ]);
    let rec = Loaded::read(&rrd);
    rec.assert_has(&WORLD);
    rec.assert_has(&[
        "attempts",
        "attempts/reward",
        "episodes/reward",
        "episodes/mean_reward",
    ]);
    rec.assert_timelines(&["sim_time", "attempt", "episode"]);
    let rows = csv_rows(&csv);
    assert!(rows >= 5, "{rows} rows");
    assert_eq!(rec.rows("attempts"), rows, "one attempts entry per CSV row");
    assert_eq!(rec.rows("attempts/reward"), rows);
    assert_eq!(rec.rows("episodes/reward"), 5, "one entry per episode");
    // Every physics step moved the theme: many more poses than attempts.
    assert!(
        rec.rows("world/theme") > 5 * rows,
        "{} poses",
        rec.rows("world/theme")
    );
    rec.assert_blueprint();
    // Thinning keeps fewer poses and the same attempts.
    let thin = dir.join("thin.rrd");
    ok(&[
        "run",
        "--object",
        "capsule",
        "--episodes",
        "5",
        "--seed",
        "2",
        "--quiet",
        "--rerun-every",
        "10",
        "--rerun",
        s(&thin),
    ]);
    let t = Loaded::read(&thin);
    assert_eq!(t.rows("attempts"), rows);
    assert!(t.rows("world/theme") * 5 < rec.rows("world/theme"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_training_recording_holds_its_curves_and_attempts_and_novelty_its_embeddings() {
    let dir = tmp("train");
    let (rrd, pol) = (dir.join("train.rrd"), dir.join("pol"));
    ok(&[
        "train",
        "--preset",
        "accurate",
        "--steps",
        "300",
        "--seed",
        "0",
        "--quiet",
        "--out",
        s(&pol),
        "--rerun",
        s(&rrd),
    ]);
    let rec = Loaded::read(&rrd);
    rec.assert_has(&WORLD);
    rec.assert_has(&[
        "attempts",
        "training/reward",
        "training/mean_reward",
        "training/critic_loss",
        "training/actor_loss",
    ]);
    rec.assert_timelines(&["sim_time", "attempt", "episode", "train_step"]);
    assert_eq!(rec.rows("attempts"), 300, "one attempt per training step");
    assert_eq!(rec.rows("training/reward"), 300);
    rec.assert_blueprint();

    // A small dataset from that policy, then one novelty repetition on it.
    let ds = dir.join("ds");
    ok(&[
        "eval",
        "--policy",
        s(&pol),
        "--steps",
        "200",
        "--objects",
        "cube,cylinder,sphere",
        "--quiet",
        "--out",
        s(&ds),
    ]);
    let nrrd = dir.join("novelty.rrd");
    ok(&[
        "novelty",
        "--dataset",
        s(&ds),
        "--known",
        "cube,sphere",
        "--reps",
        "1",
        "--epochs",
        "20",
        "--protocol",
        "paper",
        "--name",
        "A",
        "--quiet",
        "--rerun",
        s(&nrrd),
    ]);
    let n = Loaded::read(&nrrd);
    n.assert_has(&[
        "novelty/A/rep0/embeddings",
        "novelty/A/rep0/embeddings_raw",
        "novelty/A/confusion",
        "novelty/A/verdicts",
        "novelty/cca",
    ]);
    n.assert_timelines(&["epoch"]);
    assert_eq!(n.rows("novelty/A/verdicts"), 3, "a verdict per object");
    assert_eq!(n.rows("novelty/A/rep0/loss"), 20, "a loss per epoch");
    n.assert_blueprint();

    // A curriculum on the same dataset: each stage's embeddings on the `stage` timeline.
    let crrd = dir.join("curriculum.rrd");
    ok(&[
        "curriculum",
        "--dataset",
        s(&ds),
        "--start",
        "cube,sphere",
        "--order",
        "cylinder",
        "--reps",
        "1",
        "--epochs",
        "20",
        "--protocol",
        "paper",
        "--quiet",
        "--rerun",
        s(&crrd),
    ]);
    let c = Loaded::read(&crrd);
    c.assert_has(&[
        "curriculum/cylinder/rep0/embeddings",
        "curriculum/cylinder/rep0/verdicts",
    ]);
    c.assert_timelines(&["stage"]);
    assert_eq!(
        c.rows("curriculum/cylinder/rep0/embeddings"),
        2,
        "the start and the one stage"
    );
    assert_eq!(c.rows("curriculum/cylinder/rep0/verdicts"), 1);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn eval_recordings_plot_each_object_and_keep_the_dataset_bytes() {
    let dir = tmp("eval");
    let pol = dir.join("pol");
    ok(&[
        "train",
        "--preset",
        "accurate",
        "--steps",
        "200",
        "--quiet",
        "--out",
        s(&pol),
    ]);
    let (plain, recorded, rrd) = (dir.join("plain"), dir.join("recorded"), dir.join("e.rrd"));
    let args = |out: &Path| {
        vec![
            "eval".to_owned(),
            "--policy".into(),
            s(&pol).into(),
            "--steps".into(),
            "60".into(),
            "--objects".into(),
            "cube,sphere".into(),
            "--quiet".into(),
            "--out".into(),
            s(out).into(),
        ]
    };
    let run = |extra: &[&str], out: &Path| {
        let mut a = args(out);
        a.extend(extra.iter().map(|e| (*e).to_owned()));
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        ok(&a);
    };
    run(&[], &plain);
    run(&["--rerun", s(&rrd)], &recorded);
    for o in ["cube", "sphere"] {
        let f = format!("{o}.csv");
        assert_eq!(
            std::fs::read(plain.join(&f)).expect("plain"),
            std::fs::read(recorded.join(&f)).expect("recorded"),
            "recording changed {f}"
        );
    }
    let rec = Loaded::read(&rrd);
    rec.assert_has(&[
        "eval/cube/reward",
        "eval/cube/mean_reward",
        "eval/sphere/reward",
        "eval/sphere/mean_reward",
    ]);
    assert_eq!(
        rec.rows("attempts"),
        120,
        "both objects' attempts, in one story"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_rerun_path_that_cannot_be_written_is_one_line_before_any_work() {
    let dir = tmp("bad");
    let out = dir.join("pol");
    for bad in [
        dir.join("missing/x.rrd"),
        PathBuf::from("/proc/stackplay.rrd"),
    ] {
        let o = stackplay(&[
            "train",
            "--preset",
            "accurate",
            "--steps",
            "50",
            "--quiet",
            "--out",
            s(&out),
            "--rerun",
            s(&bad),
        ]);
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
        assert!(err.contains("--rerun"), "{err}");
        assert!(!out.exists(), "work started before the check");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_missing_viewer_is_a_warning_and_the_run_goes_on() {
    let dir = tmp("viewer");
    let csv = dir.join("r.csv");
    // Nothing listens on port 9; `rerun` is not on this PATH.
    let o = Command::new(env!("CARGO_BIN_EXE_stackplay"))
        .args([
            "run",
            "--object",
            "cube",
            "--episodes",
            "3",
            "--quiet",
            "--out",
            s(&csv),
            "--rerun-spawn",
            "--rerun-connect",
            "rerun+http://127.0.0.1:9/proxy",
        ])
        .env("PATH", "/nonexistent")
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("warning: --rerun-spawn"), "{err}");
    assert!(err.contains("no rerun viewer at"), "{err}");
    assert_eq!(csv_rows(&csv), 3, "the run was not lost");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Shards of a run finish in any order on two threads; the recording tells the same story.
#[test]
fn the_recording_does_not_depend_on_the_thread_count() {
    let dir = tmp("threads");
    let record = |threads: &str| {
        let rrd = dir.join(format!("t{threads}.rrd"));
        ok(&[
            "run",
            "--object",
            "capsule",
            "--episodes",
            "70",
            "--seed",
            "4",
            "--quiet",
            "--threads",
            threads,
            "--rerun",
            s(&rrd),
        ]);
        Loaded::read(&rrd)
    };
    let (one, two) = (record("1"), record("2"));
    assert_eq!(one.paths(), two.paths());
    for p in one.paths() {
        assert_eq!(one.rows(&p), two.rows(&p), "{p}");
    }
    for t in ["sim_time", "attempt", "episode"] {
        let name = re_sdk::TimelineName::from(t);
        let r1 = one.data.time_range_for(&name).expect("range");
        assert_eq!(Some(r1), two.data.time_range_for(&name), "{t}");
        assert!(r1.max().as_i64() > 0);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The window's recording toggle: the scene's attempts from the moment it is turned on
/// (a change of theme included, and again after a recorded job) and the jobs started while
/// it is on go to its file, with the same entity tree as `stackplay train --rerun`; nothing
/// after it is turned off does.
#[cfg(feature = "gui")]
#[cfg_attr(
    not(stackplay_window_tests),
    ignore = "needs a display: xvfb-run and a Vulkan driver (apt-get install xvfb mesa-vulkan-drivers libvulkan1), found when the tests were built"
)]
#[test]
fn the_window_records_the_session_while_the_toggle_is_on() {
    let dir = tmp("gui");
    let script = dir.join("script.ron");
    std::fs::write(
        &script,
        r#"[
            ClickAction(500.0, 500.0),
            Record("session.rrd"),
            ClickAction(500.0, 500.0),
            SelectObject("capsule"),
            ClickAction(500.0, 500.0),
            Train(preset: "accurate", steps: 200, seed: 0, out: "pol"),
            WaitJob,
            ClickAction(500.0, 500.0),
            Record(None),
            ClickAction(500.0, 500.0),
            Train(preset: "accurate", steps: 50, seed: 1, out: "pol2"),
            WaitJob,
            Quit,
        ]"#,
    )
    .expect("script");
    let o = Command::new("xvfb-run")
        .args(["-a", "-s", "-screen 0 1280x800x24"])
        .arg(env!("CARGO_BIN_EXE_stackplay"))
        .args(["gui", "--script", s(&script)])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("xvfb-run (apt-get install xvfb mesa-vulkan-drivers libvulkan1)");
    assert!(
        o.status.success(),
        "the window failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        dir.join("pol2/policy.json").exists(),
        "the second training ran"
    );
    let rec = Loaded::read(&dir.join("session.rrd"));
    rec.assert_has(&WORLD);
    rec.assert_has(&["attempts", "training/reward", "training/critic_loss"]);
    rec.assert_timelines(&["sim_time", "attempt", "episode", "train_step"]);
    assert_eq!(
        rec.rows("training/reward"),
        200,
        "the first training's steps, none of the second's"
    );
    assert_eq!(
        rec.rows("attempts"),
        203,
        "the three clicks while recording (one after the training) and the first training's 200 attempts"
    );
    // The training world's theme is the cube: the capsule comes from the window's world.
    let theme = rec.archetypes("world/theme");
    for a in ["rerun.archetypes.Capsules3D", "rerun.archetypes.Clear"] {
        assert!(theme.contains(a), "{a} at world/theme: {theme:?}");
    }
    rec.assert_blueprint();
    let _ = std::fs::remove_dir_all(&dir);
}
