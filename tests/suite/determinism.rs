//! Same scene, seed and build give byte-identical records, on one thread or several.

use std::path::Path;

use stackplay::agents::scripted::{Scripted, ScriptedPolicy};
use stackplay::dataset::io::records_to_csv;
use stackplay::observe::Silent;
use stackplay::scene::Scene;
use stackplay::sim::episodes::{EnvHooks, RunSpec, run_episodes};

fn run_bytes(scene: &Scene, name: &str, threads: usize, seed: u64) -> Vec<u8> {
    let theme = scene.theme(name).expect("object").clone();
    let (optimum, n) = (scene.file.action.optimum(), scene.file.action.n);
    let kind = Scripted::Centred { sigma: 5.0 };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool");
    let rows = pool
        .install(|| {
            let run = RunSpec {
                scene,
                theme: &theme,
                seed,
                hooks: &EnvHooks::none(),
            };
            run_episodes(
                run,
                40,
                |s| ScriptedPolicy::new(kind, optimum, n, s),
                &Silent,
            )
        })
        .expect("run");
    records_to_csv(&rows, true).into_bytes()
}

#[test]
fn same_seed_same_bytes_with_one_or_several_threads() {
    let scene = Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/paper.ron"))
        .expect("scene");
    for name in ["capsule", "cylinder"] {
        let a = run_bytes(&scene, name, 1, 7);
        let b = run_bytes(&scene, name, 1, 7);
        let c = run_bytes(&scene, name, 3, 7);
        assert_eq!(a, b, "{name}: two runs differ");
        assert_eq!(a, c, "{name}: thread count changed the records");
        assert_ne!(
            a,
            run_bytes(&scene, name, 2, 8),
            "{name}: another seed gives other rows"
        );
    }
}
