//! The stackplay command line: a driver of the library, with no experiment logic of its own.

mod cli;

use clap::{Parser, Subcommand};

/// stackplay: detect novel object classes through interaction (Krishnaswamy & Ghaffari, CogSci 2021).
#[derive(Debug, Parser)]
#[command(name = "stackplay", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a scripted policy on one object and record every attempt.
    Run(cli::sim::RunArgs),
    /// List the objects a scene can use.
    Objects(cli::sim::ObjectsArgs),
    /// Benchmarks (not tests): `bench sim`.
    #[command(subcommand)]
    Bench(Bench),
}

#[derive(Debug, Subcommand)]
enum Bench {
    /// Attempts per second, headless, on one thread and on all.
    Sim(cli::sim::BenchSimArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(a) => cli::sim::run(a),
        Command::Objects(a) => cli::sim::objects(a),
        Command::Bench(Bench::Sim(a)) => cli::sim::bench_sim(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
