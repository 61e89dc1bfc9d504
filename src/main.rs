//! The stackplay command line: a driver of the library, with no experiment logic of its own.

mod cli;

use clap::{Parser, Subcommand};

/// stackplay: detect novel object classes through interaction (Krishnaswamy & Ghaffari, CogSci 2022).
#[derive(Debug, Parser)]
#[command(name = "stackplay", version, about)]
struct Cli {
    /// Without a command: the workbench window (`stackplay gui`).
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Open the workbench window (the default without a command).
    Gui(cli::gui::GuiArgs),
    /// Run a scripted policy on one object and record every attempt.
    Run(cli::sim::RunArgs),
    /// List the objects a scene can use.
    Objects(cli::sim::ObjectsArgs),
    /// Train a policy for a scene preset (TD3 or DDPG).
    Train(cli::learn::TrainArgs),
    /// Let a trained policy play with objects and write the logs as a dataset.
    Eval(cli::learn::EvalArgs),
    /// How a trained policy does on one object.
    PolicyCheck(cli::learn::PolicyCheckArgs),
    /// Import original VoxSim CSV files into a dataset.
    ImportVoxsim(cli::dataset::ImportVoxsimArgs),
    /// Export a dataset in the original VoxSim layout.
    ExportVoxsim(cli::dataset::ExportVoxsimArgs),
    /// Pairwise canonical correlations between the objects of a dataset.
    Cca(cli::dataset::CcaArgs),
    /// Train the classifier and judge every object: one experiment, or `--suite paper`.
    Novelty(cli::novelty::NoveltyArgs),
    /// The classifier meets candidates one at a time and learns each class it finds (the
    /// paper's future work): per order, each verdict and what the classifier kept.
    Curriculum(cli::curriculum::CurriculumArgs),
    /// How each object behaves, and how far that is from a reference dataset's behaviour.
    Fingerprint(cli::dataset::FingerprintArgs),
    /// The whole study: train, evaluate, CCA, experiments A-H, a report with the paper's
    /// tables and figures beside ours.
    Paper(cli::paper::PaperArgs),
    /// A study over crossed factors (seeds, scenes, thresholds, ...) as independent units,
    /// run here (`local`) or as Slurm job arrays (`slurm`), merged into one report.
    #[command(subcommand)]
    Sweep(cli::sweep::SweepCommand),
    /// Benchmarks (not tests): `bench sim`, `bench cnn`, `bench td3`.
    #[command(subcommand)]
    Bench(Bench),
}

#[derive(Debug, Subcommand)]
enum Bench {
    /// Attempts per second, headless, on one thread and on all.
    Sim(cli::sim::BenchSimArgs),
    /// Seconds to train one experiment-A classifier, on one thread and on all.
    Cnn(cli::novelty::BenchCnnArgs),
    /// TD3 gradient updates per second and a 2000-step training's wall time.
    Td3(cli::td3::BenchTd3Args),
}

fn main() -> std::process::ExitCode {
    if std::env::var_os("CANDLE_NUM_THREADS").is_none() {
        // SAFETY: first statement of main, before any thread exists, so no concurrent
        // reader of the environment. candle's element-wise barrier pool reads this once;
        // one thread avoids its spin-waiting (see .cargo/config.toml).
        unsafe { std::env::set_var("CANDLE_NUM_THREADS", "1") };
    }
    let cli = Cli::parse();
    let command = cli
        .command
        .unwrap_or_else(|| Command::Gui(cli::gui::GuiArgs::default()));
    let result = match command {
        Command::Gui(a) => match cli::gui::gui(a) {
            Ok(code) => return code,
            Err(e) => Err(e),
        },
        Command::Run(a) => cli::sim::run(a),
        Command::Objects(a) => cli::sim::objects(a),
        Command::Train(a) => cli::learn::train(a),
        Command::Eval(a) => cli::learn::eval(a),
        Command::PolicyCheck(a) => cli::learn::policy_check(a),
        Command::ImportVoxsim(a) => cli::dataset::run_import_voxsim(&a),
        Command::ExportVoxsim(a) => cli::dataset::run_export_voxsim(&a),
        Command::Cca(a) => cli::dataset::run_cca(&a),
        Command::Novelty(a) => cli::novelty::run_novelty(&a),
        Command::Curriculum(a) => cli::curriculum::run(&a),
        Command::Fingerprint(a) => cli::dataset::run_fingerprint(&a),
        Command::Paper(a) => cli::paper::paper(a),
        Command::Sweep(c) => cli::sweep::sweep(c),
        Command::Bench(Bench::Cnn(a)) => cli::novelty::run_bench_cnn(&a),
        Command::Bench(Bench::Sim(a)) => cli::sim::bench_sim(a),
        Command::Bench(Bench::Td3(a)) => cli::td3::run_bench_td3(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => report(&e),
    }
}

/// Prints the error on one line; a run stopped by Ctrl-C or SIGTERM exits 130 or 143 (as
/// shells expect), any other failure 1.
fn report(e: &anyhow::Error) -> std::process::ExitCode {
    if let Some(i) = e.downcast_ref::<cli::Interrupted>() {
        eprintln!("{i}");
        return std::process::ExitCode::from(cli::Interrupted::code());
    }
    eprintln!("error: {}", cli::message(e));
    match stackplay::observe::StopSignal::received() {
        Some(_) => std::process::ExitCode::from(cli::Interrupted::code()),
        None => std::process::ExitCode::FAILURE,
    }
}
