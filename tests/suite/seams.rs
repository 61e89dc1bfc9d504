//! The seams every driver builds on: the schedule change left headless results byte for
//! byte as they were, a stop through the observer checkpoints a training that resumes to
//! the same weights, and TD3 leaves process-wide matmul settings alone.

use std::path::Path;
use std::process::Command;
use std::sync::atomic::{AtomicU64, Ordering};

use sha2::{Digest, Sha256};
use stackplay::agents::stacking::{TrainJob, TrainOutcome, TrainPlan, TrainStart, train_preset};
use stackplay::agents::td3::Algorithm;
use stackplay::observe::{Observer, Report, Silent, StopSignal};
use stackplay::scene::Scene;
use stackplay::sim::episodes::EnvHooks;

use crate::common::tmp_path as tmp;

fn stackplay(args: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_stackplay"))
        .args(args)
        .arg("--quiet")
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run stackplay");
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

fn sha256(path: &Path) -> String {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    format!("{:x}", Sha256::digest(bytes))
}

/// Golden hashes. What they pin: the exact bytes of what a user gets from a seed, i.e. the
/// attempt records of `run` (centred policy, 40 episodes, seed 7; random policy, 20
/// episodes, seed 3) for every shipped object, the weights of a 300-step `train --preset
/// accurate --seed 0`, and that policy's `eval --steps 100 --seed 0` records. A change to
/// the physics, the order of random draws, the network core's arithmetic or the CSV layout
/// changes them, and every published number with them; so a failure here means "results
/// changed", never "flaky". To regenerate on purpose (after such a change is intended and
/// said so in docs/): run the commands of the test below into a folder, take
/// `sha256sum` of each file named here, and replace the entries.
///
/// sha256 of the files the commands below wrote before physics moved into its own schedule
/// (taken with the build of commit 55ec2a1). The training and evaluation entries were
/// re-taken when plotters joined the dependencies: it enables num-traits' `std` feature, so
/// rand_distr's Gaussian draws use the platform's `exp`/`ln` instead of the libm crate's and
/// differ in the last bits. The commit before it (ad79602) with only that dependency added
/// writes these same bytes; the scripted runs are unchanged.
const FIXTURE: [(&str, &str); 16] = [
    (
        "run-capsule.csv",
        "1335220c3d59585394c3b65dc467fc690f58d210b115abf0acd72b75079a3c7f",
    ),
    (
        "run-cube.csv",
        "da62529e038ae4a52f6bb115608b855361220bff382344f38f12729586cac522",
    ),
    (
        "run-cylinder.csv",
        "91f5b1cfef5c0c8d6d25226464921fe21bf7755730a6022df5b886962cd90df1",
    ),
    (
        "run-small_cube.csv",
        "0c06261be29756172d4f465fda1d5ca46e67ff3f16a7931275ebe12e51044888",
    ),
    (
        "run-sphere.csv",
        "eac0651a36dfd86568a9908184143403e2a055312cfdb684686ffb61ce84bd0f",
    ),
    (
        "rand-capsule.csv",
        "126859968af405c3da515259a7a971a32012b8b3e08e9a0f57863f3172a47dd0",
    ),
    (
        "rand-cube.csv",
        "3f39a0155cb7834be98654b1e2ed54bbe437c0e2f40a0de1a1e73732e848008c",
    ),
    (
        "rand-cylinder.csv",
        "6008c1a6c2785086960e7816b7a090315124ca7afab4c517bbe9bf26ddb9f6ab",
    ),
    (
        "rand-small_cube.csv",
        "9f3d38a3a55dbc0a1f80cd74969a58b69ae8f7a413939a37db6b751335ce2b02",
    ),
    (
        "rand-sphere.csv",
        "d05fcf505115a9f3d64cdb9bd56a3b8d6d3a9b7a03997259381060570b866678",
    ),
    (
        "pol/weights.safetensors",
        "c825ddfa9ac7176b01efeee0e0bff432ecdaed84c4d5fc639c46348ea1abe539",
    ),
    (
        "eval/capsule.csv",
        "415664126fc57cc29f7a23b831f61a1ea71043a158093fa4b4d721ab82cf23e3",
    ),
    (
        "eval/cube.csv",
        "ee925b865be72396629dce70b7171475a2aa853ffbf226b7560a5fb097382704",
    ),
    (
        "eval/cylinder.csv",
        "3670e290fcd2131db3b4b3074054d1f3e7e6072db69da8d828ef62858f9a0406",
    ),
    (
        "eval/small_cube.csv",
        "81e85744f59058bee1a30ef4bf4f6c34b30f9c258df2a788db7048e67170a44e",
    ),
    (
        "eval/sphere.csv",
        "106dbbbb7ee5a2d8f867350dd47f48fcb0ff3d7114eb75a2857f9287bdc67215",
    ),
];

#[test]
fn headless_results_are_byte_for_byte_those_before_the_schedule_change() {
    let dir = tmp("fixture");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("dir");
    let at = |f: &str| dir.join(f).to_str().expect("utf8").to_owned();
    for o in ["cube", "sphere", "cylinder", "capsule", "small_cube"] {
        let run = at(&format!("run-{o}.csv"));
        stackplay(&[
            "run",
            "--object",
            o,
            "--episodes",
            "40",
            "--seed",
            "7",
            "--out",
            &run,
        ]);
        let rand = at(&format!("rand-{o}.csv"));
        stackplay(&[
            "run",
            "--object",
            o,
            "--policy",
            "random",
            "--episodes",
            "20",
            "--seed",
            "3",
            "--out",
            &rand,
        ]);
    }
    let pol = at("pol");
    stackplay(&[
        "train", "--preset", "accurate", "--steps", "300", "--seed", "0", "--out", &pol,
    ]);
    let eval = at("eval");
    stackplay(&[
        "eval", "--policy", &pol, "--steps", "100", "--seed", "0", "--out", &eval,
    ]);
    let changed: Vec<&str> = FIXTURE
        .iter()
        .filter(|(f, sum)| sha256(&dir.join(f)) != *sum)
        .map(|(f, _)| *f)
        .collect();
    assert!(changed.is_empty(), "these outputs changed: {changed:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Asks to stop once `after` training steps were reported (as a Stop button would).
struct StopAfter {
    after: u64,
    seen: AtomicU64,
    signal: StopSignal,
}

impl Observer for StopAfter {
    fn report(&self, report: &Report<'_>) {
        if let Report::TrainStep { .. } = report
            && self.seen.fetch_add(1, Ordering::SeqCst) + 1 >= self.after
        {
            self.signal.raise();
        }
    }

    fn should_stop(&self) -> bool {
        self.signal.is_raised()
    }
}

fn paper() -> Scene {
    Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper.ron")).expect("scene")
}

#[test]
fn a_stop_request_checkpoints_and_resume_reaches_the_same_weights() {
    let scene = paper();
    let plan = TrainPlan::new(&scene, "accurate", Algorithm::Td3, Some(400)).expect("plan");
    let hooks = EnvHooks::none();
    let (whole, parts) = (tmp("whole"), tmp("parts"));
    let job = |out, start| TrainJob {
        scene: &scene,
        plan: &plan,
        seed: 5,
        out,
        start,
        hooks: &hooks,
    };
    let stop = StopAfter {
        after: 170,
        seen: AtomicU64::new(0),
        signal: StopSignal::new(),
    };
    match train_preset(job(&parts, TrainStart::Fresh), &stop).expect("first part") {
        TrainOutcome::Stopped { step, .. } => assert_eq!(step, 170),
        TrainOutcome::Finished(_) => panic!("the stop request was ignored"),
    }
    let resumed = train_preset(job(&parts, TrainStart::Resume), &Silent).expect("resume");
    assert!(matches!(resumed, TrainOutcome::Finished(_)));
    assert!(matches!(
        train_preset(job(&whole, TrainStart::Fresh), &Silent).expect("whole"),
        TrainOutcome::Finished(_)
    ));
    let w = |d: &Path| std::fs::read(d.join("weights.safetensors")).expect("weights");
    assert!(
        w(&whole) == w(&parts),
        "interrupted + resumed weights differ"
    );
    let _ = std::fs::remove_dir_all(&whole);
    let _ = std::fs::remove_dir_all(&parts);
}

#[test]
fn td3_leaves_the_process_wide_matmul_settings_as_they_were() {
    let before = gemm::get_threading_threshold();
    let scene = paper();
    let plan = TrainPlan::new(&scene, "accurate", Algorithm::Td3, Some(150)).expect("plan");
    let mut env = stackplay::agents::stacking::StackTask::new(&scene, &plan.theme);
    let trainer = stackplay::agents::train(&mut env, &plan.config, 150, 0, |_| {}).expect("train");
    assert!(
        trainer.agent().n_updates() > 0,
        "the learner made gradient updates"
    );
    assert_eq!(
        gemm::get_threading_threshold(),
        before,
        "TD3 changed gemm's threading for the whole process"
    );
}
