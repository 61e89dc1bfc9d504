//! `run`, `objects` and `bench sim`.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use stackplay::agents::scripted::{Scripted, ScriptedPolicy};
use stackplay::dataset::io::records_to_csv;
use stackplay::observe::Observers;
use stackplay::recording::Context as RecContext;
use stackplay::scene::Scene;
use stackplay::sim::behaviour::RunSummary;
use stackplay::sim::episodes::{RunSpec, run_episodes};

use super::{Bar, Count, RerunArgs, scene_path};

/// Scripted policies the `run` command offers.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum PolicyArg {
    /// The optimum plus Gaussian noise of `--sigma` action units.
    Centred,
    /// Uniform over the whole action space.
    Random,
}

/// Arguments of `stackplay run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Scene file [default: scenes/paper.ron].
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Theme object to stack (see `stackplay objects`).
    #[arg(long)]
    object: String,
    #[arg(long, value_enum, default_value = "centred")]
    policy: PolicyArg,
    /// Noise of the centred policy, action units.
    #[arg(long, default_value_t = 5.0)]
    sigma: f32,
    #[arg(long, default_value_t = 20, value_parser = super::count::<u32>(1, stackplay::limits::MAX_EPISODES))]
    episodes: u32,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Write the records (CSV with a header row) here.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print the summary as one JSON object.
    #[arg(long)]
    json: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Worker threads [default: all cores].
    #[arg(long, value_parser = super::count::<usize>(1, stackplay::limits::MAX_THREADS))]
    threads: Option<usize>,
    #[command(flatten)]
    rerun: RerunArgs,
}

fn pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        b = b.num_threads(t.max(1));
    }
    b.build().context("cannot start worker threads")
}

/// Runs a scripted policy on one object and writes/prints what happened.
pub fn run(args: RunArgs) -> Result<()> {
    if let Some(out) = &args.out {
        let header = stackplay::dataset::COLUMN_NAMES.join(",");
        stackplay::fsutil::check_out_file(out, header.as_bytes(), &[])?;
    }
    let scene = Scene::load(&scene_path(args.scene.as_deref()))?;
    let theme = scene.theme(&args.object)?.clone();
    if !(args.sigma.is_finite() && args.sigma >= 0.0) {
        anyhow::bail!("--sigma must be a finite number >= 0, got {}", args.sigma);
    }
    let kind = match args.policy {
        PolicyArg::Centred => Scripted::Centred { sigma: args.sigma },
        PolicyArg::Random => Scripted::Random,
    };
    let (optimum, n) = (scene.file.action.optimum(), scene.file.action.n);
    let recorder = args.rerun.open("stackplay run")?;
    let hooks = stackplay::recording::hooks(recorder.as_ref(), RecContext::Run);
    let bar = Bar::new(
        u64::from(args.episodes),
        args.quiet || args.json,
        &args.object,
        Count::Episodes,
    );
    let stop = stackplay::observe::StopSignal::ctrl_c()?;
    let run = RunSpec {
        scene: &scene,
        theme: &theme,
        seed: args.seed,
        hooks: &hooks,
    };
    let records = pool(args.threads)?.install(|| {
        run_episodes(
            run,
            args.episodes,
            |s| ScriptedPolicy::new(kind, optimum, n, s),
            &Observers(vec![&bar, &stop]),
        )
    })?;
    drop(hooks);
    bar.bar.finish_and_clear();
    if let Some(out) = &args.out {
        let bytes = records_to_csv(&records, true).into_bytes();
        stackplay::fsutil::write_file_atomic(out, &bytes)
            .with_context(|| format!("cannot write {}", out.display()))?;
    }
    super::finish_recording(recorder)?;
    let summary = RunSummary::of(&theme.pred, &records, scene.file.tower.objects);
    if args.json {
        println!("{}", serde_json::to_string(&summary)?);
    } else {
        println!(
            "{}: {} episodes, {} attempts, stacked {:.1}% (first attempt {:.1}%), mean episode reward {:.1}{}",
            summary.object,
            summary.episodes,
            summary.attempts,
            100.0 * summary.stacked_fraction,
            100.0 * summary.first_attempt_fraction,
            summary.mean_episode_reward,
            stackplay::sim::behaviour::towers_text(&summary.towers)
        );
        if let Some(out) = &args.out {
            println!("records written to {}", out.display());
        }
    }
    Ok(())
}

/// Arguments of `stackplay objects`.
#[derive(Debug, Args)]
pub struct ObjectsArgs {
    /// Scene file [default: scenes/paper.ron].
    #[arg(long)]
    scene: Option<PathBuf>,
    #[arg(long)]
    json: bool,
}

/// Lists the objects a scene can use.
pub fn objects(args: ObjectsArgs) -> Result<()> {
    let scene = Scene::load(&scene_path(args.scene.as_deref()))?;
    if args.json {
        let list: Vec<_> = scene.objects.iter().collect();
        println!("{}", serde_json::to_string(&list)?);
        return Ok(());
    }
    println!(
        "objects in {} (scene `{}`):",
        scene.objects.dir.display(),
        scene.file.name
    );
    for o in scene.objects.iter() {
        let mut roles = Vec::new();
        if o.pred == scene.destination.pred {
            roles.push("destination");
        }
        if scene.file.themes.contains(&o.pred) {
            roles.push("theme");
        }
        println!(
            "  {:<12} id {:<3} {:<18} rotat_sym {:<10} {:<40} {}",
            o.pred,
            o.type_id,
            o.head,
            format!("{:?}", o.rotat_sym),
            o.shape.to_string(),
            roles.join(", ")
        );
    }
    Ok(())
}

/// Arguments of `stackplay bench sim`.
#[derive(Debug, Args)]
pub struct BenchSimArgs {
    /// Scene file [default: scenes/paper.ron].
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Episodes per object and thread setting.
    #[arg(long, default_value_t = 64, value_parser = super::count::<u32>(1, stackplay::limits::MAX_EPISODES))]
    episodes: u32,
    /// Objects to measure, comma-separated [default: the scene's themes].
    #[arg(long, value_delimiter = ',')]
    objects: Vec<String>,
    #[arg(long)]
    json: bool,
    /// Record every timed run (to measure what recording costs).
    #[command(flatten)]
    rerun: RerunArgs,
}

/// Measures attempts per second, headless, on one thread and on all, for each object.
pub fn bench_sim(args: BenchSimArgs) -> Result<()> {
    let scene = Scene::load(&scene_path(args.scene.as_deref()))?;
    let recorder = args.rerun.open("stackplay bench sim")?;
    let hooks = || stackplay::recording::hooks(recorder.as_ref(), RecContext::Run);
    let b = stackplay::bench::sim::bench_sim(&scene, &args.objects, args.episodes, &hooks)?;
    super::finish_recording(recorder)?;
    let (rows, all) = (&b.objects, b.threads_all);
    if args.json {
        println!("{}", serde_json::to_string(&b)?);
    } else {
        println!("headless attempts per second (centred policy, sigma 5; all = {all} threads)");
        println!(
            "{:<12} {:>12} {:>12} {:>14}",
            "object", "1 thread", "all", "steps/attempt"
        );
        for (name, r) in rows {
            println!(
                "{:<12} {:>12.0} {:>12.0} {:>14.1}",
                name, r.attempts_per_s_1, r.attempts_per_s_all, r.physics_steps_per_attempt
            );
        }
    }
    Ok(())
}
